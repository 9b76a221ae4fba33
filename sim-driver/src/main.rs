//! `detour-sim`: the simulated robot for `detourd`. See `detour-sim --help`.

use std::path::{Path, PathBuf};
use std::process::ExitCode;

use clap::{Parser, Subcommand};
use detour_control::config::DaemonConfig;
use detour_core::avoidance::Strategy;
use detour_interface::exit::ExitCode as Exit;
use detour_interface::ipc::Link;
use detour_sim::demo::{passed, run_demo, table};
use detour_sim::live::{DriverPorts, LiveError, run_live};
use detour_sim::plot::plot_run;
use detour_sim::record::Recorder;
use detour_sim::scenario::Scenario;
use detour_sim::simulation::{Outcome, run_in_process};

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
        /// Robot namespace of the daemon to drive with (default: `ipc.namespace` of --config,
        /// else "default").
        #[arg(long, short)]
        namespace: Option<String>,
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
        /// Write the run as MCAP with Foxglove schemas (open it in Foxglove).
        #[arg(long)]
        mcap: Option<PathBuf>,
        /// Run against the control core in this process, faster than real time, without IPC
        /// (the same `step` and loop rate as the daemon; what `sweep` does for each run).
        #[arg(long)]
        in_process: bool,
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
        /// Run only these stages (comma-separated; default all).
        #[arg(long, value_delimiter = ',')]
        only: Vec<detour_sim::bench::Stage>,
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
    /// Many randomised scenarios in-process, faster than real time, over all cores.
    Sweep {
        /// Number of runs (overrides the sweep file's `runs`).
        #[arg(long)]
        runs: Option<usize>,
        /// Sweep file (TOML) with the ranges to draw from; see docs/robustness.md.
        #[arg(long)]
        sweep: Option<PathBuf>,
        /// detourd's configuration file: the controller and loop rate under test.
        #[arg(long, short)]
        config: Option<PathBuf>,
        /// Print the summary as one JSON object on the last line.
        #[arg(long)]
        json: bool,
        /// Directory for sweep-runs.csv, the success-rate plots and the failed scenarios.
        #[arg(long, default_value = "sweep-output")]
        out: PathBuf,
        /// Print the scenario file of one run seed and exit (replay it with `detour-sim run`).
        #[arg(long)]
        emit: Option<u64>,
        /// Avoidance strategies to run on the very same scenarios, side by side, e.g.
        /// `handout,guarded` (default: the configuration's `avoidance.strategy`).
        #[arg(long, value_delimiter = ',', value_parser = parse_strategy)]
        strategy: Vec<Strategy>,
    },
    /// Demo 4.1: start detourd, run the free scenario, and the obstacle scenario with both
    /// strategies; draw every path. Exits 0 when every run but the handout's obstacle run
    /// (the lab's reproduction, reported whatever its outcome) reached its goal.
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
    // The benchmark and the sweep run the daemon's loop in-process: its per-run logs would drown
    // their tables.
    let quiet =
        matches!(cli.command, Command::Bench { .. } | Command::BenchPeer { .. } | Command::Sweep { .. });
    let _log = detour_rt::process::init_logging(if quiet { "warn" } else { "info" });
    let shutdown = match detour_rt::process::shutdown_on_signals() {
        Ok(flag) => flag,
        Err(e) => return fail(Exit::Software, &e.to_string()),
    };
    match cli.command {
        Command::Run { scenario, namespace, config, json, record, plot, mcap, in_process } => {
            let outputs =
                Outputs { json, record: record.as_deref(), plot: plot.as_deref(), mcap: mcap.as_deref() };
            run(&scenario, namespace, in_process, config.as_deref(), &outputs, &shutdown)
        }
        Command::Bench { short, json, out, only } => {
            use detour_sim::bench::Stage;
            let stages = if only.is_empty() {
                vec![Stage::Compute, Stage::Ipc, Stage::Loop, Stage::E2e, Stage::Cost]
            } else {
                only
            };
            let Some(results) =
                detour_sim::bench::run(detour_sim::bench::Plan::new(short, stages), &shutdown)
            else {
                return fail(Exit::Interrupted, "interrupted; no results written");
            };
            let written = match detour_sim::bench::write_outputs(&results, &out) {
                Ok(w) => w,
                Err(e) => return fail(Exit::Software, &e),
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
            let ipc = detour_interface::ipc::IpcConfig::default();
            detour_sim::bench::ipc_latency::peer(transport, wait, count, &ipc, &namespace, &socket);
            ExitCode::SUCCESS
        }
        Command::Sweep { runs, sweep, config, json, out, emit, strategy } => {
            let paths = SweepPaths { sweep: sweep.as_deref(), config: config.as_deref(), out: &out };
            run_sweep(runs, paths, json, emit, &strategy, &shutdown)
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
                    if passed(&runs) { ExitCode::SUCCESS } else { ExitCode::FAILURE }
                }
                Err(e) => fail(e.exit_code(), &e.to_string()),
            }
        }
    }
}

/// What `run` writes besides its exit code.
struct Outputs<'a> {
    json: bool,
    record: Option<&'a Path>,
    plot: Option<&'a Path>,
    mcap: Option<&'a Path>,
}

/// Plays a scenario against the daemon on `namespace`, or in this process.
fn run(
    scenario_path: &Path,
    namespace: Option<String>,
    in_process: bool,
    config_path: Option<&Path>,
    outputs: &Outputs,
    shutdown: &std::sync::atomic::AtomicBool,
) -> ExitCode {
    let scenario = match Scenario::load(scenario_path) {
        Ok(s) => s,
        Err(e) => return fail(Exit::Config, &e.to_string()),
    };
    let config = match config_path.map_or_else(|| Ok(DaemonConfig::default()), DaemonConfig::load) {
        Ok(c) => c,
        Err(e) => return fail(Exit::Config, &e.to_string()),
    };
    let namespace = namespace.or_else(|| config.ipc.namespace.clone()).unwrap_or_else(|| "default".into());
    let mut recorder = Recorder::new(config.avoidance.memory.max_age_s);
    let result = match (!in_process).then_some(namespace.as_str()) {
        Some(namespace) => Link::attach(&config.ipc, namespace, "detour-sim")
            .and_then(|link| DriverPorts::open(&link).map(|ports| (link, ports)))
            .map_err(LiveError::from)
            .and_then(|(_link, mut ports)| {
                run_live(&mut ports, &scenario, &config, Some(&mut recorder), shutdown)
            }),
        None => run_in_process(&scenario, &config, Some(&mut recorder)).map_err(LiveError::from),
    };
    let report = match result {
        Ok(r) => r,
        Err(e) => return fail(e.exit_code(), &e.to_string()),
    };
    if let Some(path) = outputs.record {
        let written =
            std::fs::File::create(path).and_then(|f| recorder.write_csv(std::io::BufWriter::new(f)));
        if let Err(e) = written {
            return fail(Exit::Software, &format!("cannot write {}: {e}", path.display()));
        }
    }
    if let Some(path) = outputs.plot
        && let Err(e) = plot_run(path, &scenario, &recorder, &report, &config.robot)
    {
        return fail(Exit::Software, &e);
    }
    if let Some(path) = outputs.mcap
        && let Err(e) = detour_sim::mcap_export::write(path, &scenario, &recorder, &config.robot)
    {
        return fail(Exit::Software, &e);
    }
    if outputs.json {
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
    report.outcome.exit_code().into()
}

fn parse_strategy(name: &str) -> Result<Strategy, String> {
    [Strategy::Guarded, Strategy::Handout]
        .into_iter()
        .find(|s| s.name() == name)
        .ok_or_else(|| format!("unknown strategy {name:?} (guarded, handout)"))
}

/// The files a sweep reads and the directory it writes.
struct SweepPaths<'a> {
    sweep: Option<&'a Path>,
    config: Option<&'a Path>,
    out: &'a Path,
}

fn run_sweep(
    runs: Option<usize>,
    paths: SweepPaths<'_>,
    json: bool,
    emit: Option<u64>,
    strategies: &[Strategy],
    stop: &std::sync::atomic::AtomicBool,
) -> ExitCode {
    let SweepPaths { sweep: sweep_path, config: config_path, out } = paths;
    use detour_sim::sweep::{SweepConfig, render, summary, sweep};
    let mut config = match sweep_path.map_or_else(|| Ok(SweepConfig::default()), SweepConfig::load) {
        Ok(c) => c,
        Err(e) => return fail(Exit::Config, &e),
    };
    if let Some(seed) = emit {
        print!("{}", config.scenario(seed).to_toml());
        return ExitCode::SUCCESS;
    }
    config.runs = runs.unwrap_or(config.runs);
    let daemon = match config_path.map_or_else(|| Ok(DaemonConfig::default()), DaemonConfig::load) {
        Ok(c) => c,
        Err(e) => return fail(Exit::Config, &e.to_string()),
    };
    let strategies =
        if strategies.is_empty() { vec![daemon.avoidance.strategy] } else { strategies.to_vec() };
    let threads = std::thread::available_parallelism().map_or(1, |n| n.get());
    let mut summaries = Vec::new();
    for &strategy in &strategies {
        let mut loop_config = daemon.clone();
        loop_config.avoidance.strategy = strategy;
        if let Err(e) = loop_config.controller() {
            return fail(Exit::Config, &e.to_string());
        }
        // One strategy writes into `out`, several each into their own subdirectory.
        let dir = if strategies.len() == 1 { out.to_path_buf() } else { out.join(strategy.name()) };
        let progress = indicatif::ProgressBar::new(config.runs as u64);
        if json {
            progress.set_draw_target(indicatif::ProgressDrawTarget::hidden());
        }
        let started = std::time::Instant::now();
        let results = sweep(&config, &loop_config, threads, &progress, stop);
        if stop.load(std::sync::atomic::Ordering::Relaxed) {
            return fail(
                Exit::Interrupted,
                &format!("interrupted after {} runs; no results written", results.len()),
            );
        }
        let seconds = started.elapsed().as_secs_f64();
        progress.finish_and_clear();
        match write_sweep_outputs(&results, &dir) {
            Ok(failures_dir) => {
                summaries.push(summary(strategy.name(), &results, seconds, threads, Some(&failures_dir)))
            }
            Err(e) => return fail(Exit::Software, &e),
        }
    }
    if json {
        match summaries.as_slice() {
            [one] => println!("{one}"),
            all => println!("{}", serde_json::json!({ "strategies": all })),
        }
    } else {
        print!("{}", render(&summaries));
        println!(
            "wrote sweep-runs.csv, success-vs-size.svg, success-vs-noise.svg, failures/ into {}",
            if strategies.len() == 1 {
                out.display().to_string()
            } else {
                format!("{}/<strategy>", out.display())
            }
        );
    }
    ExitCode::SUCCESS
}

/// Writes one strategy's per-run CSV, success-rate plots and failed scenarios into `dir`;
/// returns the directory of the failed scenarios.
fn write_sweep_outputs(results: &[detour_sim::sweep::Run], dir: &Path) -> Result<PathBuf, String> {
    use detour_sim::sweep::{obstacle_size_m, write_csv, write_failures};
    let failures_dir = dir.join("failures");
    std::fs::create_dir_all(dir)
        .and_then(|()| write_csv(results, &dir.join("sweep-runs.csv")))
        .and_then(|()| write_failures(results, &failures_dir))
        .map_err(|e| format!("cannot write into {}: {e}", dir.display()))?;
    let bins = |edges: &[f64], value: &dyn Fn(&detour_sim::sweep::Run) -> f64, unit: &str| {
        edges
            .windows(2)
            .map(|w| {
                let inside: Vec<_> = results.iter().filter(|r| (w[0]..w[1]).contains(&value(r))).collect();
                let reached = inside.iter().filter(|r| r.report.outcome == Outcome::Reached).count();
                (format!("{}–{}{unit}", w[0], w[1]), inside.len(), reached)
            })
            .collect::<Vec<_>>()
    };
    let largest =
        |r: &detour_sim::sweep::Run| r.scenario.obstacles.iter().map(obstacle_size_m).fold(0.0, f64::max);
    let by_size = bins(&[0.0, 0.1, 0.2, 0.3, 0.4, 10.0], &largest, " m");
    let by_noise = bins(&[0.0, 2.0, 4.0, 6.0, 8.0, 10.001], &|r| r.scenario.sensors.noise_raw, "");
    let plots = [
        (
            "success-vs-size.svg",
            "Success rate against the largest obstacle",
            "largest obstacle size",
            &by_size,
        ),
        (
            "success-vs-noise.svg",
            "Success rate against IR noise",
            "IR noise (raw counts, std dev)",
            &by_noise,
        ),
    ];
    for (file, title, label, data) in plots {
        detour_sim::plot::success_rate(&dir.join(file), title, label, data)?;
    }
    Ok(failures_dir)
}

fn fail(code: Exit, message: &str) -> ExitCode {
    eprintln!("detour-sim: {message}");
    code.into()
}
