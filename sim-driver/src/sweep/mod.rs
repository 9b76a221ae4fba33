//! `detour-sim sweep`: many randomised scenarios, in-process and faster than real time, with
//! the daemon's own loop (`ControlLoop::cycle`) at its rate against the same physics and sensor
//! model as `detour-sim run`. Every run is reproducible from its seed: `--emit SEED` writes the
//! scenario file that `detour-sim run` plays through the real daemon.
//!
//! - [`config`]: the sweep file and the scenario of each run seed;
//! - [`summary`]: outcome rates and distributions, as JSON and as a table;
//! - [`output`]: the per-run CSV, the failed runs' scenarios and the success-rate plots.

pub mod config;
pub mod output;
pub mod summary;

use std::path::Path;
use std::sync::Mutex;
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
use std::time::Instant;

use detour_control::config::DaemonConfig;
use detour_core::avoidance::Strategy;
use detour_interface::exit::ExitCode;

pub use config::{Range, SHAPES, SweepConfig, SweepFileError, obstacle_size_m};
pub use summary::{Percentiles, Summary, render};

use crate::in_process::run_in_process;
use crate::scenario::Scenario;
use crate::simulation::{Outcome, Report};

/// Why a sweep stopped without results.
#[derive(Debug, thiserror::Error)]
pub enum SweepError {
    #[error("strategy {strategy}: {source}; fix the configuration given with --config")]
    Config { strategy: &'static str, source: detour_core::config::ConfigError },
    #[error("interrupted after {runs} runs; no results written")]
    Interrupted { runs: usize },
    #[error(transparent)]
    Output(#[from] output::OutputError),
}

impl SweepError {
    /// The exit code `detour-sim sweep` ends with when this error stops it.
    pub fn exit_code(&self) -> ExitCode {
        match self {
            SweepError::Config { .. } => ExitCode::Config,
            SweepError::Interrupted { .. } => ExitCode::Interrupted,
            SweepError::Output(_) => ExitCode::Software,
        }
    }
}

/// One finished run.
#[derive(Debug, Clone)]
pub struct Run {
    pub seed: u64,
    pub scenario: Scenario,
    pub report: Report,
    /// Time to the goal of the same start and goal without the obstacles, seconds (`None` if
    /// that run did not reach it either).
    pub free_time_s: Option<f64>,
}

impl Run {
    /// Time to goal over the time without obstacles (reached runs only).
    pub fn time_ratio(&self) -> Option<f64> {
        (self.report.outcome == Outcome::Reached).then_some(())?;
        self.free_time_s.map(|free| self.report.time_s / free)
    }

    /// Path length over the straight line from start to goal (reached runs only).
    pub fn path_ratio(&self) -> Option<f64> {
        let straight = (self.scenario.goal.x - self.scenario.start.x)
            .hypot(self.scenario.goal.y - self.scenario.start.y);
        (self.report.outcome == Outcome::Reached && straight > 0.0)
            .then(|| self.report.path_length_m / straight)
    }
}

/// Runs `config.runs` scenarios on `threads` threads, each through the loop `daemon`
/// configures; stops taking new runs once `stop` is set.
pub fn sweep(
    config: &SweepConfig,
    daemon: &DaemonConfig,
    threads: usize,
    progress: &indicatif::ProgressBar,
    stop: &AtomicBool,
) -> Vec<Run> {
    let next = AtomicUsize::new(0);
    let results = Mutex::new(Vec::with_capacity(config.runs));
    std::thread::scope(|scope| {
        for _ in 0..threads.max(1) {
            scope.spawn(|| {
                loop {
                    let index = next.fetch_add(1, Ordering::Relaxed);
                    if index >= config.runs || stop.load(Ordering::Relaxed) {
                        break;
                    }
                    let seed = config.run_seed(index);
                    let scenario = config.scenario(seed);
                    let run = |s: &Scenario| run_in_process(s, daemon, None).expect("validated geometry");
                    let report = run(&scenario);
                    let free = run(&Scenario { obstacles: Vec::new(), ..scenario.clone() });
                    let free_time_s = (free.outcome == Outcome::Reached).then_some(free.time_s);
                    results.lock().expect("no thread panics holding it").push(Run {
                        seed,
                        scenario,
                        report,
                        free_time_s,
                    });
                    progress.inc(1);
                }
            });
        }
    });
    let mut runs = results.into_inner().expect("threads joined");
    runs.sort_by_key(|r| r.seed);
    runs
}

/// Sweeps `config` with each of `strategies` on the very same scenarios, over every core, and
/// writes each one's outputs ([`output::write`]): into `out` for one strategy, into
/// `out/<strategy>` for several. Draws a progress bar unless `quiet`.
pub fn sweep_strategies(
    config: &SweepConfig,
    daemon: &DaemonConfig,
    strategies: &[Strategy],
    out: &Path,
    quiet: bool,
    stop: &AtomicBool,
) -> Result<Vec<Summary>, SweepError> {
    let threads = std::thread::available_parallelism().map_or(1, |n| n.get());
    let mut summaries = Vec::new();
    for &strategy in strategies {
        let mut loop_config = daemon.clone();
        loop_config.avoidance.strategy = strategy;
        loop_config
            .controller()
            .map_err(|source| SweepError::Config { strategy: strategy.name(), source })?;
        let dir = if strategies.len() == 1 { out.to_path_buf() } else { out.join(strategy.name()) };
        let progress = indicatif::ProgressBar::new(config.runs as u64);
        if quiet {
            progress.set_draw_target(indicatif::ProgressDrawTarget::hidden());
        }
        let started = Instant::now();
        let results = sweep(config, &loop_config, threads, &progress, stop);
        if stop.load(Ordering::Relaxed) {
            return Err(SweepError::Interrupted { runs: results.len() });
        }
        let seconds = started.elapsed().as_secs_f64();
        progress.finish_and_clear();
        let failures_dir = output::write(&results, &dir)?;
        summaries.push(Summary::of(strategy.name(), &results, seconds, threads, Some(&failures_dir)));
    }
    Ok(summaries)
}
