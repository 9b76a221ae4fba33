//! `detour-sim`: the simulated robot for `detourd`. See `detour-sim --help`.

use std::path::{Path, PathBuf};
use std::process::ExitCode;

use clap::{Parser, Subcommand};
use detour_sim::demo::{run_demo, table};
use detour_sim::live::{DriverPorts, LiveError, run_live};
use detour_sim::plot::plot_run;
use detour_sim::record::Recorder;
use detour_sim::scenario::Scenario;
use detour_sim::simulation::Outcome;
use detourd::config::DaemonConfig;
use detourd::ipc::Link;

/// Exit codes besides the outcomes' (0 reached, 3 collision, 4 timeout).
const EXIT_NO_DAEMON: u8 = 69;
const EXIT_SOFTWARE: u8 = 70;
const EXIT_CONFIG: u8 = 78;
const EXIT_INTERRUPTED: u8 = 130;

/// Simulated 3WD robot with six IR sensors, driven by detourd over iceoryx2.
#[derive(Debug, Parser)]
#[command(version, about)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Debug, Subcommand)]
enum Command {
    /// Play one scenario against a running detourd.
    Run {
        /// Scenario file (TOML), e.g. scenarios/lab-demo-obstacle.toml.
        scenario: PathBuf,
        /// Robot namespace of the daemon to drive with.
        #[arg(long, short, default_value = "default")]
        namespace: String,
        /// detourd's configuration file, for the robot geometry and IR calibration.
        #[arg(long, short)]
        config: Option<PathBuf>,
        /// Print the result as one JSON object on the last line of stdout.
        #[arg(long)]
        json: bool,
        /// Write the recorded path as CSV.
        #[arg(long)]
        record: Option<PathBuf>,
        /// Draw the recorded path as SVG.
        #[arg(long)]
        plot: Option<PathBuf>,
    },
    /// Latency benchmarks: compute, IPC, loop timing, end to end, cost; each with its baseline.
    Bench {
        /// A quick run (under a minute) that proves the harness; figures are not stable.
        #[arg(long)]
        short: bool,
        /// Print the raw results as JSON on stdout instead of the table.
        #[arg(long)]
        json: bool,
        /// Directory for bench.json and the SVG distributions.
        #[arg(long, default_value = "bench-output")]
        out: PathBuf,
    },
    /// (Internal) the receiving process of the IPC latency benchmark.
    #[command(hide = true)]
    BenchPeer {
        #[arg(long, value_enum)]
        transport: detour_sim::bench::ipc_latency::Transport,
        #[arg(long, value_enum)]
        wait: detour_sim::bench::ipc_latency::Wait,
        #[arg(long)]
        count: usize,
        #[arg(long)]
        namespace: String,
        #[arg(long)]
        socket: PathBuf,
    },
    /// Demo 4.1: start detourd, run both demo scenarios, draw both paths.
    Demo {
        /// Directory for the SVG plots, CSV recordings and the daemon's log.
        #[arg(long, default_value = ".")]
        out: PathBuf,
        /// The detourd binary (default: next to this one).
        #[arg(long)]
        daemon: Option<PathBuf>,
        /// Configuration file for the daemon.
        #[arg(long, short)]
        config: Option<PathBuf>,
    },
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    // The benchmark runs the daemon's loop in-process: its per-run logs would drown the table.
    let quiet = matches!(cli.command, Command::Bench { .. } | Command::BenchPeer { .. });
    let _log = detourd::app::init_logging(if quiet { "warn" } else { "info" });
    let shutdown = match detourd::app::shutdown_on_signals() {
        Ok(flag) => flag,
        Err(e) => return fail(EXIT_SOFTWARE, &e.to_string()),
    };
    match cli.command {
        Command::Run { scenario, namespace, config, json, record, plot } => {
            run(&scenario, &namespace, config.as_deref(), json, record.as_deref(), plot.as_deref(), &shutdown)
        }
        Command::Bench { short, json, out } => {
            let results = detour_sim::bench::run(detour_sim::bench::Plan::new(short));
            let written = match detour_sim::bench::write_outputs(&results, &out) {
                Ok(w) => w,
                Err(e) => return fail(EXIT_SOFTWARE, &e),
            };
            if json {
                println!("{}", serde_json::to_string(&results).expect("results serialise"));
            } else {
                print!("{}", detour_sim::bench::table(&results));
                for path in written {
                    println!("wrote {}", path.display());
                }
            }
            ExitCode::SUCCESS
        }
        Command::BenchPeer { transport, wait, count, namespace, socket } => {
            let ipc = detourd::ipc::IpcConfig::default();
            detour_sim::bench::ipc_latency::peer(transport, wait, count, &ipc, &namespace, &socket);
            ExitCode::SUCCESS
        }
        Command::Demo { out, daemon, config } => {
            let daemon = daemon.unwrap_or_else(|| {
                std::env::current_exe()
                    .map(|p| p.with_file_name("detourd"))
                    .unwrap_or_else(|_| "detourd".into())
            });
            match run_demo(&daemon, config.as_deref(), &out, &shutdown) {
                Ok(runs) => {
                    print!("{}", table(&runs));
                    for run in &runs {
                        println!("{}: {} and {}", run.report.scenario, run.plot.display(), run.csv.display());
                    }
                    let all_reached = runs.iter().all(|r| r.report.outcome == Outcome::Reached);
                    if all_reached { ExitCode::SUCCESS } else { ExitCode::FAILURE }
                }
                Err(e) => fail(EXIT_SOFTWARE, &e.to_string()),
            }
        }
    }
}

fn run(
    scenario_path: &Path,
    namespace: &str,
    config_path: Option<&Path>,
    json: bool,
    record: Option<&Path>,
    plot: Option<&Path>,
    shutdown: &std::sync::atomic::AtomicBool,
) -> ExitCode {
    let scenario = match Scenario::load(scenario_path) {
        Ok(s) => s,
        Err(e) => return fail(EXIT_CONFIG, &e.to_string()),
    };
    let config = match config_path.map_or_else(|| Ok(DaemonConfig::default()), DaemonConfig::load) {
        Ok(c) => c,
        Err(e) => return fail(EXIT_CONFIG, &e.to_string()),
    };
    let result = Link::attach(&config.ipc, namespace, "detour-sim")
        .and_then(|link| DriverPorts::open(&link).map(|ports| (link, ports)))
        .map_err(LiveError::from)
        .and_then(|(_link, mut ports)| {
            let mut recorder = Recorder::default();
            let report =
                run_live(&mut ports, &scenario, config.robot, &config.ir, Some(&mut recorder), shutdown)?;
            Ok((report, recorder))
        });
    let (report, recorder) = match result {
        Ok(r) => r,
        Err(LiveError::NoDaemon { namespace }) => {
            return fail(EXIT_NO_DAEMON, &LiveError::NoDaemon { namespace }.to_string());
        }
        Err(LiveError::Interrupted) => return fail(EXIT_INTERRUPTED, "interrupted"),
        Err(e) => return fail(EXIT_SOFTWARE, &e.to_string()),
    };
    if let Some(path) = record {
        let written =
            std::fs::File::create(path).and_then(|f| recorder.write_csv(std::io::BufWriter::new(f)));
        if let Err(e) = written {
            return fail(EXIT_SOFTWARE, &format!("cannot write {}: {e}", path.display()));
        }
    }
    if let Some(path) = plot
        && let Err(e) = plot_run(path, &scenario, &recorder.rows, &report)
    {
        return fail(EXIT_SOFTWARE, &e);
    }
    if json {
        println!("{}", serde_json::to_string(&report).expect("reports serialise"));
    } else {
        println!(
            "{}: {:?} at ({:.4}, {:.4}), {:.1} mm from the goal after {:.1} s; min clearance {}",
            report.scenario,
            report.outcome,
            report.final_x,
            report.final_y,
            report.final_error_m * 1000.0,
            report.time_s,
            report.min_clearance_m.map_or("-".into(), |c| format!("{:.1} mm", c * 1000.0)),
        );
    }
    ExitCode::from(report.outcome.exit_code() as u8)
}

fn fail(code: u8, message: &str) -> ExitCode {
    eprintln!("detour-sim: {message}");
    ExitCode::from(code)
}
