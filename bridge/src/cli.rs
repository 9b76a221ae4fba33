//! The command line of `detour-bridge`, in the library so that the packaging generates its
//! manual page and shell completions from the same definition (`packaging/`).

use std::net::SocketAddr;
use std::path::PathBuf;

use clap::Parser;

/// Serves robots of this host on Zenoh (and optionally to Foxglove).
#[derive(Debug, Parser)]
#[command(name = "detour-bridge", version, about)]
pub struct Cli {
    /// The bridge's configuration file (TOML; every key in docs/detour-bridge.example.toml).
    #[arg(long, short)]
    pub config: Option<PathBuf>,
    /// Serve the live robot to Foxglove on this address (overrides `[foxglove] listen`).
    #[arg(long)]
    pub foxglove: Option<SocketAddr>,
    /// Validate the configuration and exit (0 if valid, 78 if not).
    #[arg(long)]
    pub check_config: bool,
}
