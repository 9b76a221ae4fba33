//! The command line of `detourd`, in the library so that the packaging generates its manual
//! page and shell completions from the same definition (`packaging/`).

use std::path::PathBuf;

use clap::Parser;

/// Real-time obstacle-avoidance control daemon for a 3WD omnidirectional robot.
#[derive(Debug, Parser)]
#[command(name = "detourd", version, about)]
pub struct Cli {
    /// Configuration file (TOML). Without one, the built-in defaults (Demo 4.1) apply.
    #[arg(long, short)]
    pub config: Option<PathBuf>,
    /// Robot namespace: the channels are detour/NAMESPACE/… (overrides ipc.namespace).
    #[arg(long, short)]
    pub namespace: Option<String>,
    /// Validate the configuration and exit (0 when valid, 78 when not).
    #[arg(long)]
    pub check_config: bool,
    /// Print the effective configuration as TOML and exit.
    #[arg(long)]
    pub print_config: bool,
}
