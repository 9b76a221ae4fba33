//! `detourd`: the Detour control daemon. See `detourd --help`.

use std::process::ExitCode as ProcessExit;

use clap::Parser;
use detour_control::config::DaemonConfig;
use detour_control::control_loop::LoopEnd;
use detour_interface::exit::ExitCode;
use detourd::app;
use detourd::cli::Cli;

fn main() -> ProcessExit {
    let cli = Cli::parse();
    let _log = detour_rt::process::init_logging("info");
    let config = match cli.config.as_deref().map_or_else(|| Ok(DaemonConfig::default()), DaemonConfig::load) {
        Ok(config) => config,
        Err(e) => {
            eprintln!("detourd: {e}");
            return ExitCode::Config.into();
        }
    };
    // DETOUR_IPC_ROOT and DETOUR_IPC_PREFIX override `[ipc]`: held to the same limits.
    if let Err(e) = config.ipc.resolved() {
        eprintln!("detourd: {e}");
        return ExitCode::Config.into();
    }
    let namespace =
        cli.namespace.or_else(|| config.ipc.namespace.clone()).unwrap_or_else(|| "default".into());
    if let Err(reason) = detour_interface::ipc::validate_namespace(&namespace) {
        eprintln!("detourd: invalid `--namespace`: {reason}");
        return ExitCode::Usage.into();
    }
    if cli.check_config {
        println!("configuration is valid");
        return ExitCode::Ok.into();
    }
    if cli.print_config {
        print!("{}", config.to_toml());
        return ExitCode::Ok.into();
    }
    let result = detour_rt::process::shutdown_on_signals()
        .map_err(app::RunError::from)
        .and_then(|shutdown| app::run(&config, &namespace, &shutdown));
    match result {
        Ok(LoopEnd::Shutdown) => ExitCode::Ok.into(),
        Ok(LoopEnd::Overrun) => ExitCode::Overrun.into(),
        Err(e) => {
            tracing::error!("{e}");
            e.exit_code().into()
        }
    }
}
