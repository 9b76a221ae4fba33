//! `detour-sim`: the simulated robot for `detourd`. See `detour-sim --help`.

use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::sync::atomic::AtomicBool;

use clap::{Parser, Subcommand};
use detour_control::config::DaemonConfig;
use detour_core::avoidance::Strategy;
use detour_interface::exit::ExitCode as Exit;
use detour_sim::demo::{passed, run_demo, table};
use detour_sim::play::Play;
use detour_sim::replay::{ReplayOptions, ReplayReport, replay};
use detour_sim::replay_trace::TraceFiles;
use detour_sim::simulation::Report;
use detour_sim::sweep::{Summary, SweepConfig, render, summary::Strategies, sweep_strategies};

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
    /// Replay a daemon's record (a segment, or the record directory) through the control loop
    /// and compare every command with the recorded one, bit for bit. Exits 0 when all are
    /// equal, 5 when one differs (the first divergent cycle is named with both commands), 6
    /// when all compared are equal but the record lacks items the daemon dropped.
    Replay {
        /// A segment (detour-*.mcap) or a directory of them, e.g. /var/lib/detour/record.
        record: PathBuf,
        /// Replay with this configuration instead of the recorded one (a what-if): where and
        /// how the commands would have differed.
        #[arg(long, short)]
        config: Option<PathBuf>,
        /// Compare only the cycles from this many seconds after the run's first.
        #[arg(long)]
        from: Option<f64>,
        /// Compare only the cycles up to this many seconds after the run's first.
        #[arg(long)]
        to: Option<f64>,
        /// Print the result as one JSON object on the last line of stdout.
        #[arg(long)]
        json: bool,
        /// Draw the replayed run as SVG: the recorded path coloured by the replayed modes, the
        /// goal, and where the IR beams met something (a record holds no obstacles).
        #[arg(long)]
        plot: Option<PathBuf>,
        /// Write the replayed run as MCAP with Foxglove schemas, as `run --mcap` does.
        #[arg(long)]
        mcap: Option<PathBuf>,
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
    // The sweep runs the daemon's loop in-process: its per-run logs would drown the table.
    // So does a replay's, once per recorded mode change.
    let quiet = matches!(cli.command, Command::Sweep { .. } | Command::Replay { .. });
    let _log = detour_rt::process::init_logging(if quiet { "warn" } else { "info" });
    let shutdown = match detour_rt::process::shutdown_on_signals() {
        Ok(flag) => flag,
        Err(e) => return fail(Exit::Software, &e.to_string()),
    };
    match cli.command {
        Command::Run { scenario, namespace, config, json, record, plot, mcap, in_process } => {
            let play = Play {
                scenario: &scenario,
                config: config.as_deref(),
                namespace,
                in_process,
                record: record.as_deref(),
                plot: plot.as_deref(),
                mcap: mcap.as_deref(),
            };
            match play.run(&shutdown) {
                Ok(report) => {
                    print_report(&report, json);
                    report.outcome.exit_code().into()
                }
                Err(e) => fail(e.exit_code(), &e.to_string()),
            }
        }
        Command::Sweep { runs, sweep, config, json, out, emit, strategy } => {
            let paths = SweepPaths { sweep: sweep.as_deref(), config: config.as_deref(), out: &out };
            run_sweep(runs, paths, json, emit, &strategy, &shutdown)
        }
        Command::Replay { record, config, from, to, json, plot, mcap } => {
            let files = TraceFiles { plot: plot.as_deref(), mcap: mcap.as_deref() };
            run_replay(&record, config.as_deref(), (from, to), files, json)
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

/// A run's report: one JSON object, or one line of text.
fn print_report(report: &Report, json: bool) {
    if json {
        println!("{}", serde_json::to_string(report).expect("reports serialise"));
    } else {
        println!(
            "{}: {:?} at ({:.4}, {:.4}), {:.1} mm from the goal after {:.1} s; min clearance {}{}{}",
            report.scenario,
            report.outcome,
            report.final_x,
            report.final_y,
            report.final_error_m * 1000.0,
            report.time_s,
            report.min_clearance_m.map_or("-".into(), |c| format!("{:.1} mm", c * 1000.0)),
            if report.true_final_error_m == report.final_error_m {
                String::new()
            } else {
                format!("; truly {:.1} mm from the goal", report.true_final_error_m * 1000.0)
            },
            if report.contacts_struck + report.contacts_at_fault > 0 {
                format!(
                    "; contacts: {} struck, {} at fault",
                    report.contacts_struck, report.contacts_at_fault
                )
            } else {
                String::new()
            },
        );
    }
}

/// A strategy name that `--strategy` does not know.
#[derive(Debug, thiserror::Error)]
#[error("unknown strategy {0:?}; use guarded or handout")]
struct UnknownStrategy(String);

fn parse_strategy(name: &str) -> Result<Strategy, UnknownStrategy> {
    [Strategy::Guarded, Strategy::Handout]
        .into_iter()
        .find(|s| s.name() == name)
        .ok_or_else(|| UnknownStrategy(name.to_owned()))
}

fn run_replay(
    record: &Path,
    config: Option<&Path>,
    (from_s, to_s): (Option<f64>, Option<f64>),
    files: TraceFiles<'_>,
    json: bool,
) -> ExitCode {
    let what_if = match config.map(DaemonConfig::load).transpose() {
        Ok(c) => c,
        Err(e) => return fail(Exit::Config, &e.to_string()),
    };
    let options = ReplayOptions { what_if: what_if.as_ref(), from_s, to_s, files };
    match replay(record, options) {
        Ok(report) if json => {
            println!("{}", serde_json::to_string(&report).expect("reports serialise"));
            replay_exit(&report)
        }
        Ok(report) => {
            print!("{}", report.render());
            replay_exit(&report)
        }
        Err(e) => fail(e.exit_code(), &e.to_string()),
    }
}

fn replay_exit(report: &ReplayReport) -> ExitCode {
    match (report.equal, report.incomplete) {
        (false, _) => Exit::Diverged.into(),
        (true, true) => Exit::Incomplete.into(),
        (true, false) => ExitCode::SUCCESS,
    }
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
    stop: &AtomicBool,
) -> ExitCode {
    let SweepPaths { sweep: sweep_path, config: config_path, out } = paths;
    let mut config = match sweep_path.map_or_else(|| Ok(SweepConfig::default()), SweepConfig::load) {
        Ok(c) => c,
        Err(e) => return fail(Exit::Config, &e.to_string()),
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
    let summaries = match sweep_strategies(&config, &daemon, &strategies, out, json, stop) {
        Ok(s) => s,
        Err(e) => return fail(e.exit_code(), &e.to_string()),
    };
    print_summaries(&summaries, json, out);
    ExitCode::SUCCESS
}

/// The sweep's summaries: one JSON object, or the table and where the outputs are.
fn print_summaries(summaries: &[Summary], json: bool, out: &Path) {
    if json {
        let line = match summaries {
            [one] => serde_json::to_string(one),
            all => serde_json::to_string(&Strategies { strategies: all }),
        };
        println!("{}", line.expect("summaries serialise"));
    } else {
        print!("{}", render(summaries));
        println!(
            "wrote sweep-runs.csv, success-vs-size.svg, success-vs-noise.svg, failures/ into {}",
            if summaries.len() == 1 {
                out.display().to_string()
            } else {
                format!("{}/<strategy>", out.display())
            }
        );
    }
}

fn fail(code: Exit, message: &str) -> ExitCode {
    eprintln!("detour-sim: {message}");
    code.into()
}
