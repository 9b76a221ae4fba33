//! `detourctl`: the operator's CLI. A running detourd's status, a new goal, and the fit of
//! Eq. (4.15) to a measured IR table. See `detourctl --help`. With `--connect ENDPOINT` the
//! same requests go over Zenoh to a `detour-bridge` (`remote`), and `fleet` lists the robots.

mod calibrate;
mod remote;
mod status;

use std::path::Path;
use std::process::ExitCode as ProcessExit;

use clap::Parser;
use detour_control::config::DaemonConfig;
use detour_interface::exit::ExitCode;
use detour_link::Link;
use detourctl::cli::{Cli, Command};

use crate::status::{CtlError, permission_problem, read_status, render, set_goal, to_json};

fn main() -> ProcessExit {
    let cli = Cli::parse();
    if let Some(endpoint) = &cli.connect {
        let network = remote::Network { endpoint, zenoh_config: cli.zenoh_config.as_deref() };
        return over_network(&network, cli.robot.as_deref(), &cli.command).into();
    }
    let (config, namespace) = (cli.config.as_deref(), cli.namespace);
    match cli.command {
        Command::Calibrate { table, plot } => run_calibrate(&table, plot.as_deref()),
        Command::Status { json } => with_daemon(config, namespace, |link| {
            let status = read_status(link)?;
            match json {
                true => println!("{}", to_json(link.namespace(), &status)),
                false => print!("{}", render(link.namespace(), &status)),
            }
            Ok(())
        }),
        Command::Goal { x, y } => match detour_interface::validation::check_goal_position(x, y) {
            Err(reason) => {
                eprintln!("detourctl: invalid goal ({x}, {y}): {reason}; nothing was sent");
                ExitCode::Usage
            }
            Ok(()) => with_daemon(config, namespace, |link| {
                set_goal(link, x, y)?;
                println!("goal set to ({x}, {y})");
                Ok(())
            }),
        },
        Command::Fleet { .. } => {
            eprintln!("detourctl: `fleet` asks the network: give the bridge's endpoint with --connect");
            ExitCode::Usage
        }
    }
    .into()
}

/// `--connect ENDPOINT`: `status` and `goal` of `--robot`, or `fleet`, through Zenoh.
fn over_network(network: &remote::Network, robot: Option<&str>, command: &Command) -> ExitCode {
    let robot_named = || {
        robot.ok_or("with --connect, `status` and `goal` need --robot NAME (`detourctl --connect … fleet` lists them)")
    };
    let result = match command {
        Command::Calibrate { .. } => Err("`calibrate` runs locally; drop --connect"),
        Command::Fleet { json } => Ok(network.connect().and_then(|session| {
            let entries = remote::fleet(&session)?;
            match json {
                true => println!("{}", remote::fleet_json(&entries)),
                false => print!("{}", remote::render_fleet(&entries)),
            }
            Ok(())
        })),
        Command::Status { json } => robot_named().map(|robot| {
            network.connect().and_then(|session| {
                let found = remote::read_status(&session, robot)?;
                match json {
                    true => println!("{}", to_json(&found.namespace, &found.status)),
                    false => print!("{}", render(&found.namespace, &found.status)),
                }
                Ok(())
            })
        }),
        Command::Goal { x, y } => robot_named().map(|robot| {
            network.connect().and_then(|session| {
                remote::set_goal(&session, robot, *x, *y)?;
                println!("goal set to ({x}, {y})");
                Ok(())
            })
        }),
    };
    match result {
        Ok(Ok(())) => ExitCode::Ok,
        Ok(Err(e)) => {
            eprintln!("detourctl: {e}");
            e.exit_code()
        }
        Err(usage) => {
            eprintln!("detourctl: {usage}");
            ExitCode::Usage
        }
    }
}

/// Attaches to the daemon's namespace (from `--namespace`, else `[ipc] namespace` of
/// `--config`, else "default") and runs `request` there.
fn with_daemon(
    config: Option<&Path>,
    namespace: Option<String>,
    request: impl FnOnce(&Link) -> Result<(), CtlError>,
) -> ExitCode {
    let ipc = match config.map(DaemonConfig::load).transpose() {
        Ok(config) => config.map(|c| c.ipc).unwrap_or_default(),
        Err(e) => {
            eprintln!("detourctl: {e}");
            return ExitCode::Config;
        }
    };
    let namespace = namespace.or_else(|| ipc.namespace.clone()).unwrap_or_else(|| "default".into());
    if let Err(reason) = detour_interface::ipc::validate_namespace(&namespace) {
        eprintln!("detourctl: invalid `--namespace`: {reason}");
        return ExitCode::Usage;
    }
    let (root, prefix) = match ipc.resolved() {
        Ok(resolved) => resolved,
        Err(e) => {
            eprintln!("detourctl: {e}");
            return ExitCode::Config;
        }
    };
    let not_permitted = |e: CtlError| match (&e, permission_problem(&root, &prefix)) {
        (CtlError::Ipc(_), Some(reason)) => CtlError::NotPermitted { namespace: namespace.clone(), reason },
        _ => e,
    };
    let result =
        Link::attach(&ipc, &namespace, "detourctl").map_err(CtlError::from).and_then(|l| request(&l));
    match result.map_err(not_permitted) {
        Ok(()) => ExitCode::Ok,
        Err(e) => {
            eprintln!("detourctl: {e}");
            e.exit_code()
        }
    }
}

/// `calibrate`: both fits with their residuals, the `[ir]` section, optionally the plot.
fn run_calibrate(table: &Path, plot: Option<&Path>) -> ExitCode {
    let result = calibrate::fit_file(table).and_then(|(points, report)| {
        print!("{}", calibrate::render(&points, &report));
        plot.map_or(Ok(()), |path| {
            calibrate::plot(path, &points, &report).map(|()| eprintln!("plot written to {}", path.display()))
        })
    });
    match result {
        Ok(()) => ExitCode::Ok,
        Err(e) => {
            eprintln!("detourctl calibrate: {e}");
            ExitCode::Data
        }
    }
}
