//! The command line of `detourctl`, in the library so that the packaging generates its manual
//! pages and shell completions from the same definition (`packaging/`).

use std::path::PathBuf;

use clap::{Parser, Subcommand};

/// Operator CLI for detourd.
#[derive(Debug, Parser)]
#[command(name = "detourctl", version, about)]
pub struct Cli {
    /// Robot namespace of the daemon (default: `ipc.namespace` of --config, else "default").
    #[arg(long, short, global = true)]
    pub namespace: Option<String>,
    /// detourd's configuration file, for its `[ipc]` root path and prefix.
    #[arg(long, short, global = true)]
    pub config: Option<PathBuf>,
    /// Ask over the network instead: a detour-bridge's Zenoh endpoint, e.g. tcp/192.0.2.7:7447.
    #[arg(long, global = true, value_name = "ENDPOINT")]
    pub connect: Option<String>,
    /// With --connect: the robot's network name (`detourctl --connect … fleet` lists them).
    #[arg(long, global = true, requires = "connect")]
    pub robot: Option<String>,
    /// With --connect: a Zenoh configuration file (JSON5) for the link, e.g. the TLS client
    /// certificates and user/password of docs/zenoh-tls-client.example.json5.
    #[arg(long, global = true, requires = "connect", value_name = "FILE")]
    pub zenoh_config: Option<PathBuf>,
    #[command(subcommand)]
    pub command: Command,
}

#[derive(Debug, Subcommand)]
pub enum Command {
    /// Print the daemon's live status.
    Status {
        /// Print one JSON object instead of the table.
        #[arg(long)]
        json: bool,
    },
    /// Send the daemon a new goal, in metres of the base frame (finite, |x|, |y| ≤ 10000).
    Goal {
        #[arg(allow_hyphen_values = true)]
        x: f64,
        #[arg(allow_hyphen_values = true)]
        y: f64,
    },
    /// With --connect: every robot the bridges' network knows, with mode, goal distance, loop
    /// rate and deadline misses.
    Fleet {
        /// Print one JSON array instead of the table.
        #[arg(long)]
        json: bool,
    },
    /// Fit Eq. (4.15) to a measured IR table (CSV: V_raw,d in metres) and print the `[ir]` section.
    Calibrate {
        /// The table, e.g. shared/core/data/table_4_2.csv.
        table: PathBuf,
        /// Draw the data and both fitted curves as SVG.
        #[arg(long)]
        plot: Option<PathBuf>,
    },
}
