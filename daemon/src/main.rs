//! `detourd`: the Detour control daemon. See `detourd --help`.

use std::path::PathBuf;
use std::process::ExitCode as ProcessExit;

use clap::Parser;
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
}

fn main() -> ProcessExit {
    let cli = Cli::parse();
    let _log = app::init_logging();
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
