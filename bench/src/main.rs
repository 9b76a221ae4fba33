//! `detour-bench`: Detour's latency benchmarks, each beside its baseline. See `detour-bench --help`.

use std::path::PathBuf;
use std::process::ExitCode;

use clap::{Parser, Subcommand};
use detour_bench::ipc_latency::{Transport, Wait};
use detour_bench::{Plan, Stage};
use detour_interface::exit::ExitCode as Exit;

/// Latency benchmarks: compute, IPC, loop timing, end to end, cost; each with its baseline.
#[derive(Debug, Parser)]
#[command(version, about, args_conflicts_with_subcommands = true)]
struct Cli {
    #[command(subcommand)]
    internal: Option<Internal>,
    /// A quick run (under a minute) that proves the harness; figures are not stable.
    #[arg(long)]
    short: bool,
    /// Print the raw results as JSON on stdout instead of the table.
    #[arg(long)]
    json: bool,
    /// Directory for bench.json and the SVG distributions.
    #[arg(long, default_value = "bench-output")]
    out: PathBuf,
    /// Run only these stages (comma-separated; default all).
    #[arg(long, value_delimiter = ',')]
    only: Vec<Stage>,
}

#[derive(Debug, Subcommand)]
enum Internal {
    /// (Internal) the receiving process of the IPC latency benchmark.
    #[command(hide = true)]
    Peer {
        #[arg(long, value_enum)]
        transport: Transport,
        #[arg(long, value_enum)]
        wait: Wait,
        #[arg(long)]
        count: usize,
        #[arg(long)]
        namespace: String,
        #[arg(long)]
        socket: PathBuf,
    },
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    // The benchmark runs the daemon's loop in-process: its logs would drown the table.
    let _log = detour_rt::process::init_logging("warn");
    let shutdown = match detour_rt::process::shutdown_on_signals() {
        Ok(flag) => flag,
        Err(e) => return fail(Exit::Software, &e.to_string()),
    };
    if let Some(Internal::Peer { transport, wait, count, namespace, socket }) = cli.internal {
        let ipc = detour_interface::ipc::IpcConfig::default();
        detour_bench::ipc_latency::peer(transport, wait, count, &ipc, &namespace, &socket);
        return ExitCode::SUCCESS;
    }
    let stages = if cli.only.is_empty() { Stage::ALL.to_vec() } else { cli.only };
    let Some(results) = detour_bench::run(Plan::new(cli.short, stages), &shutdown) else {
        return fail(Exit::Interrupted, "interrupted; no results written");
    };
    let written = match detour_bench::write_outputs(&results, &cli.out) {
        Ok(w) => w,
        Err(e) => return fail(Exit::Software, &e.to_string()),
    };
    if cli.json {
        println!("{}", serde_json::to_string(&results).expect("results serialise"));
    } else {
        print!("{}", detour_bench::table(&results));
        for path in written {
            println!("wrote {}", path.display());
        }
    }
    ExitCode::SUCCESS
}

fn fail(code: Exit, message: &str) -> ExitCode {
    eprintln!("detour-bench: {message}");
    code.into()
}
