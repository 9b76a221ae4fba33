//! `detourctl`: status and goal of a running detourd. See `detourctl --help`.

use std::process::ExitCode;

use clap::{Parser, Subcommand};
use detourd::config::DaemonConfig;
use detourd::ctl::{CtlError, read_status, render, set_goal, to_json};
use detourd::ipc::Link;

/// Operator CLI for detourd.
#[derive(Debug, Parser)]
#[command(version, about)]
struct Cli {
    /// Robot namespace of the daemon (default: `ipc.namespace` of --config, else "default").
    #[arg(long, short, global = true)]
    namespace: Option<String>,
    /// detourd's configuration file, for its `[ipc]` root path and prefix.
    #[arg(long, short, global = true)]
    config: Option<std::path::PathBuf>,
    #[command(subcommand)]
    command: Command,
}

#[derive(Debug, Subcommand)]
enum Command {
    /// Print the daemon's live status.
    Status {
        /// Print one JSON object instead of the table.
        #[arg(long)]
        json: bool,
    },
    /// Send the daemon a new goal, in metres of the base frame.
    Goal {
        #[arg(allow_hyphen_values = true)]
        x: f64,
        #[arg(allow_hyphen_values = true)]
        y: f64,
    },
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    let ipc = match cli.config.as_deref().map(DaemonConfig::load).transpose() {
        Ok(config) => config.map(|c| c.ipc).unwrap_or_default(),
        Err(e) => {
            eprintln!("detourctl: {e}");
            return ExitCode::from(78);
        }
    };
    let namespace = cli.namespace.or_else(|| ipc.namespace.clone()).unwrap_or_else(|| "default".into());
    if let Err(reason) = detourd::ipc::validate_namespace(&namespace) {
        eprintln!("detourctl: invalid `--namespace`: {reason}");
        return ExitCode::from(64);
    }
    let result =
        Link::attach(&ipc, &namespace, "detourctl").map_err(CtlError::from).and_then(|link| {
            match cli.command {
                Command::Status { json } => read_status(&link).map(|s| {
                    if json {
                        println!("{}", to_json(&namespace, &s));
                    } else {
                        print!("{}", render(&namespace, &s));
                    }
                }),
                Command::Goal { x, y } => set_goal(&link, x, y).map(|_| println!("goal set to ({x}, {y})")),
            }
        });
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("detourctl: {e}");
            ExitCode::from(match e {
                CtlError::Ipc(_) => 70,
                CtlError::NoDaemon(_) | CtlError::GoalNotTaken(_) => 69,
            })
        }
    }
}
