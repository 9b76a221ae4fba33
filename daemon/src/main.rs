//! `detourd`: the Detour control daemon. See `detourd --help`.

use std::path::PathBuf;
use std::process::ExitCode as ProcessExit;

use clap::{Parser, Subcommand};
use detourd::app::{self, ExitCode};
use detourd::config::DaemonConfig;

/// Real-time obstacle-avoidance control daemon for a 3WD omnidirectional robot.
#[derive(Debug, Parser)]
#[command(version, about)]
struct Cli {
    /// Configuration file (TOML). Without one, the built-in defaults (Demo 4.1) apply.
    #[arg(long, short)]
    config: Option<PathBuf>,
    /// Robot namespace: the channels are detour/<NAMESPACE>/… (overrides ipc.namespace).
    #[arg(long, short)]
    namespace: Option<String>,
    /// Validate the configuration and exit (0 when valid, 78 when not).
    #[arg(long)]
    check_config: bool,
    /// Print the effective configuration as TOML and exit.
    #[arg(long)]
    print_config: bool,
    #[command(subcommand)]
    command: Option<Command>,
}

#[derive(Debug, Subcommand)]
enum Command {
    /// Fit Eq. (4.15) to a measured IR table (CSV: V_raw,d in metres) and print the [ir] section.
    Calibrate {
        /// The table, e.g. shared/data/table_4_2.csv.
        table: PathBuf,
        /// Draw the data and both fitted curves as SVG.
        #[arg(long)]
        plot: Option<PathBuf>,
    },
}

/// EX_DATAERR: the calibration table is unusable.
const EXIT_DATA: u8 = 65;

fn calibrate(table: &std::path::Path, plot: Option<&std::path::Path>) -> ProcessExit {
    use detourd::calibrate::{fit_file, plot as draw, render};
    let result = fit_file(table).and_then(|(points, report)| {
        print!("{}", render(&points, &report));
        plot.map_or(Ok(()), |path| {
            draw(path, &points, &report).map(|()| eprintln!("plot written to {}", path.display()))
        })
    });
    match result {
        Ok(()) => ProcessExit::SUCCESS,
        Err(e) => {
            eprintln!("detourd calibrate: {e}");
            ProcessExit::from(EXIT_DATA)
        }
    }
}

fn main() -> ProcessExit {
    let cli = Cli::parse();
    if let Some(Command::Calibrate { table, plot }) = &cli.command {
        return calibrate(table, plot.as_deref());
    }
    let _log = app::init_logging("info");
    let config = match cli.config.as_deref().map_or_else(|| Ok(DaemonConfig::default()), DaemonConfig::load) {
        Ok(config) => config,
        Err(e) => {
            eprintln!("detourd: {e}");
            return ExitCode::Config.into();
        }
    };
    let namespace =
        cli.namespace.or_else(|| config.ipc.namespace.clone()).unwrap_or_else(|| "default".into());
    if let Err(reason) = detourd::ipc::validate_namespace(&namespace) {
        eprintln!("detourd: invalid `--namespace`: {reason}");
        return ExitCode::Config.into();
    }
    if cli.check_config {
        println!("configuration is valid");
        return ExitCode::Ok.into();
    }
    if cli.print_config {
        print!("{}", config.to_toml());
        return ExitCode::Ok.into();
    }
    let result = app::shutdown_on_signals()
        .map_err(app::RunError::from)
        .and_then(|shutdown| app::run(&config, &namespace, &shutdown));
    match result {
        Ok(()) => ExitCode::Ok.into(),
        Err(e) => {
            tracing::error!("{e}");
            e.exit_code().into()
        }
    }
}
