//! Demo 4.1 in one command: start `detourd` on a fresh namespace, run the no-obstacle scenario
//! with the configured strategy, the obstacle scenario with both strategies (a daemon per
//! strategy) and the person scenario (a walker crossing the way) with the configured one, draw
//! every path, stop and reap the daemons.
//!
//! The handout strategy's obstacle run reproduces the lab: it is reported with its real
//! outcome, and the demo's success does not depend on it. The free and the guarded obstacle run
//! must reach their goal; the person run must have no contact at fault.

use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::sync::atomic::AtomicBool;

use detour_control::config::DaemonConfig;
use detour_core::avoidance::Strategy;
use detour_interface::exit::ExitCode;
use detour_link::sandbox::Sandbox;
use detour_rt::child::Reaped;

use crate::live::{DriverPorts, LiveError, run_live};
use crate::plot::plot_run;
use crate::record::Recorder;
use crate::scenario::Scenario;
use crate::simulation::{Outcome, Report};

/// The scenarios of the demo, shipped inside the binary (the same files as `scenarios/`): Demo
/// 4.1 without and with its obstacle, and with a person crossing its path.
pub const DEMO_SCENARIOS: [(&str, &str); 3] = [
    ("lab-demo-free", include_str!("../../scenarios/lab-demo-free.toml")),
    ("lab-demo-obstacle", include_str!("../../scenarios/lab-demo-obstacle.toml")),
    ("lab-demo-person", include_str!("../../scenarios/lab-demo-person.toml")),
];

/// What a demo run must do for the demo to pass.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Requirement {
    /// Reach the goal box untouched.
    Reach,
    /// Never drive into a moving obstacle (being struck is allowed).
    NoContactAtFault,
    /// Nothing: reported, not required.
    Nothing,
}

/// Why the demo could not run.
#[derive(Debug, thiserror::Error)]
pub enum DemoError {
    #[error(
        "cannot start the daemon {path}: {source} (build it with `cargo build --release`, or pass --daemon PATH)"
    )]
    Spawn { path: String, source: std::io::Error },
    #[error("cannot write into {path}: {source}")]
    Output { path: String, source: std::io::Error },
    #[error(transparent)]
    Config(#[from] detour_control::config::DaemonConfigError),
    #[error(transparent)]
    Plot(#[from] crate::plot::PlotError),
    #[error("{0}")]
    Live(#[from] LiveError),
    #[error("the daemon exited with {status} (its log is in {log})")]
    Daemon { status: std::process::ExitStatus, log: String },
}

impl DemoError {
    /// The exit code `detour-sim demo` ends with when this error stops it: a configuration the
    /// demo or its daemon refuses is 78, as for every binary.
    pub fn exit_code(&self) -> ExitCode {
        match self {
            DemoError::Spawn { .. } => ExitCode::Unavailable,
            DemoError::Config(_) => ExitCode::Config,
            DemoError::Live(e) => e.exit_code(),
            DemoError::Daemon { status, .. } if status.code() == Some(ExitCode::Config as i32) => {
                ExitCode::Config
            }
            DemoError::Output { .. } | DemoError::Plot(_) | DemoError::Daemon { .. } => ExitCode::Software,
        }
    }
}

/// One run of the demo: a scenario and the strategy that drives it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct DemoCase {
    /// Index into [`DEMO_SCENARIOS`].
    pub scenario: usize,
    pub strategy: Strategy,
    /// What the run must do for the demo to pass.
    pub requires: Requirement,
}

impl DemoCase {
    /// The name of its outputs: the scenario's, with the strategy for the obstacle runs.
    pub fn name(&self) -> String {
        let scenario = DEMO_SCENARIOS[self.scenario].0;
        if self.scenario == 1 { format!("{scenario}-{}", self.strategy.name()) } else { scenario.to_owned() }
    }

    /// Whether `report` meets the case's requirement.
    pub fn met_by(&self, report: &Report) -> bool {
        match self.requires {
            Requirement::Reach => report.outcome == Outcome::Reached,
            Requirement::NoContactAtFault => report.contacts_at_fault == 0,
            Requirement::Nothing => true,
        }
    }
}

/// The demo's runs in table order: the free scene with the configured strategy, then the
/// obstacle scene with the handout's (the lab's reproduction, reported whatever its outcome)
/// and with the guarded strategy, then the person scene with the configured strategy.
pub fn demo_cases(configured: Strategy) -> [DemoCase; 4] {
    [
        DemoCase { scenario: 0, strategy: configured, requires: Requirement::Reach },
        DemoCase { scenario: 1, strategy: Strategy::Handout, requires: Requirement::Nothing },
        DemoCase { scenario: 1, strategy: Strategy::Guarded, requires: Requirement::Reach },
        DemoCase { scenario: 2, strategy: configured, requires: Requirement::NoContactAtFault },
    ]
}

/// One finished demo run.
pub struct DemoRun {
    pub case: DemoCase,
    pub report: Report,
    pub plot: PathBuf,
    pub csv: PathBuf,
}

/// Whether the demo succeeded: every run met its requirement.
pub fn passed(runs: &[DemoRun]) -> bool {
    runs.iter().all(|r| r.case.met_by(&r.report))
}

/// Starts `detourd` on `namespace` in `sandbox` with the configuration file `config`, its log
/// into `log`.
fn spawn_daemon(
    daemon: &Path,
    sandbox: &Sandbox,
    namespace: &str,
    config: &Path,
    log: &Path,
) -> Result<Reaped, DemoError> {
    let log_file = std::fs::File::create(log)
        .map_err(|source| DemoError::Output { path: log.display().to_string(), source })?;
    let mut command = Command::new(daemon);
    command
        .arg("--namespace")
        .arg(namespace)
        .arg("--config")
        .arg(config)
        .stdin(Stdio::null())
        .stdout(Stdio::null())
        .stderr(log_file);
    sandbox.apply(&mut command);
    Reaped::spawn(&mut command)
        .map_err(|source| DemoError::Spawn { path: daemon.display().to_string(), source })
}

fn output_error(path: &Path) -> impl FnOnce(std::io::Error) -> DemoError {
    let path = path.display().to_string();
    move |source| DemoError::Output { path, source }
}

/// Runs Demo 4.1 and writes `<run>.svg` and `<run>.csv` for each run into `out_dir`, with
/// each daemon's configuration (`detourd-<strategy>.toml`: `config_path`'s, or the defaults,
/// with that strategy) and log (`detourd-<strategy>.log`). The daemons run in a sandbox of
/// their own (a private root path and prefix), so what they leave (their goal files, say)
/// goes with it however the demo ends.
pub fn run_demo(
    daemon: &Path,
    config_path: Option<&Path>,
    out_dir: &Path,
    shutdown: &AtomicBool,
) -> Result<Vec<DemoRun>, DemoError> {
    let config = match config_path {
        Some(p) => DaemonConfig::load(p)?,
        None => DaemonConfig::default(),
    };
    std::fs::create_dir_all(out_dir).map_err(output_error(out_dir))?;
    let cases = demo_cases(config.avoidance.strategy);
    let mut runs = Vec::new();
    let sandbox = Sandbox::new("demo");
    // One daemon per strategy, the configured one first.
    for strategy in [config.avoidance.strategy, other(config.avoidance.strategy)] {
        let mut config = config.clone();
        config.avoidance.strategy = strategy;
        let file = out_dir.join(format!("detourd-{}.toml", strategy.name()));
        std::fs::write(&file, config.to_toml()).map_err(output_error(&file))?;
        let log = out_dir.join(format!("detourd-{}.log", strategy.name()));
        let namespace = format!("demo-{}", strategy.name());
        let link = sandbox.attach(&namespace, "detour-sim").map_err(LiveError::from)?;
        let mut child = spawn_daemon(daemon, &sandbox, &namespace, &file, &log)?;
        let daemon_failed = |status| DemoError::Daemon { status, log: log.display().to_string() };
        let mut ports = DriverPorts::open(&link).map_err(LiveError::from)?;
        for case in cases.iter().filter(|c| c.strategy == strategy) {
            match run_case(*case, &config, &mut ports, out_dir, shutdown) {
                Ok(run) => runs.push(run),
                // A daemon that ended (a configuration it refused, say) says why in its log.
                Err(DemoError::Live(LiveError::NoDaemon { .. })) if let Ok(Some(status)) = child.exited() => {
                    return Err(daemon_failed(status));
                }
                Err(e) => return Err(e),
            }
        }
        drop(ports);
        drop(link);
        let status = child.stop().map_err(output_error(&log))?.status;
        if !status.success() {
            return Err(daemon_failed(status));
        }
    }
    runs.sort_by_key(|r| cases.iter().position(|c| *c == r.case));
    Ok(runs)
}

fn other(strategy: Strategy) -> Strategy {
    match strategy {
        Strategy::Guarded => Strategy::Handout,
        Strategy::Handout => Strategy::Guarded,
    }
}

/// One run against the daemon behind `ports`, with its plot and recording.
fn run_case(
    case: DemoCase,
    config: &DaemonConfig,
    ports: &mut DriverPorts,
    out_dir: &Path,
    shutdown: &AtomicBool,
) -> Result<DemoRun, DemoError> {
    let (scenario_name, text) = DEMO_SCENARIOS[case.scenario];
    let mut scenario = Scenario::parse(text, scenario_name).expect("the shipped demo scenarios are valid");
    scenario.name = case.name();
    let mut recorder = Recorder::new(config.avoidance.memory.max_age_s);
    let report = run_live(ports, &scenario, config, Some(&mut recorder), shutdown)?;
    let (plot, csv) =
        (out_dir.join(format!("{}.svg", case.name())), out_dir.join(format!("{}.csv", case.name())));
    plot_run(&plot, &scenario, &recorder, &report, &config.robot)?;
    let file = std::fs::File::create(&csv).map_err(output_error(&csv))?;
    recorder.write_csv(std::io::BufWriter::new(file)).map_err(output_error(&csv))?;
    Ok(DemoRun { case, report, plot, csv })
}

/// The demo's result table, one row per run, with the strategy and whether the run had to
/// reach its goal.
pub fn table(runs: &[DemoRun]) -> String {
    let mut out = format!(
        "{:<28} {:<9} {:<10} {:>14} {:>9} {:>8} {:>15} {:>18}\n",
        "run", "strategy", "outcome", "final error", "time", "path", "min clearance", "contacts"
    );
    for run in runs {
        let r = &run.report;
        let clearance = r.min_clearance_m.map_or("-".to_owned(), |c| format!("{:.1} mm", c * 1000.0));
        let outcome = match r.outcome {
            Outcome::Reached => "reached",
            Outcome::Collision => "COLLISION",
            Outcome::Timeout => "TIMEOUT",
        };
        let contacts = format!("{} struck, {} at fault", r.contacts_struck, r.contacts_at_fault);
        out += &format!(
            "{:<28} {:<9} {:<10} {:>11.1} mm {:>7.1} s {:>6.2} m {:>15} {:>18}{}\n",
            r.scenario,
            run.case.strategy.name(),
            outcome,
            r.final_error_m * 1000.0,
            r.time_s,
            r.path_length_m,
            clearance,
            contacts,
            match run.case.requires {
                Requirement::Reach => "",
                Requirement::NoContactAtFault => "   (required: no contact at fault)",
                Requirement::Nothing => "   (the lab's reproduction: reported, not required)",
            }
        );
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    fn run(case: DemoCase, outcome: Outcome) -> DemoRun {
        run_with(case, outcome, 0)
    }

    fn run_with(case: DemoCase, outcome: Outcome, contacts_at_fault: u32) -> DemoRun {
        let report = Report {
            scenario: case.name(),
            outcome,
            final_x: 0.7,
            final_y: 1.0,
            final_theta: 0.0,
            final_error_m: 0.002,
            true_final_x: 0.7,
            true_final_y: 1.0,
            true_final_error_m: 0.002,
            time_s: 7.0,
            collisions: contacts_at_fault,
            contacts_at_fault,
            contacts_struck: 0,
            contacts: Vec::new(),
            min_clearance_m: Some(0.04),
            path_length_m: 1.3,
            watchdog_stops_ms: Vec::new(),
        };
        DemoRun { case, report, plot: PathBuf::new(), csv: PathBuf::new() }
    }

    #[test]
    fn the_obstacle_scene_runs_with_both_strategies_beside_the_free_one() {
        let names: Vec<String> = demo_cases(Strategy::Guarded).iter().map(DemoCase::name).collect();
        assert_eq!(
            names,
            ["lab-demo-free", "lab-demo-obstacle-handout", "lab-demo-obstacle-guarded", "lab-demo-person"]
        );
        assert_eq!(demo_cases(Strategy::Handout)[0].strategy, Strategy::Handout);
    }

    #[test]
    fn the_demo_passes_whatever_the_handout_obstacle_run_does_and_fails_on_any_other_miss() {
        let [free, handout, guarded, person] = demo_cases(Strategy::Guarded);
        let all = |outcomes: [Outcome; 3]| {
            passed(&[
                run(free, outcomes[0]),
                run(handout, outcomes[1]),
                run(guarded, outcomes[2]),
                run(person, Outcome::Reached),
            ])
        };
        use Outcome::*;
        assert!(all([Reached, Reached, Reached]));
        assert!(all([Reached, Collision, Reached]));
        assert!(all([Reached, Timeout, Reached]));
        assert!(!all([Reached, Reached, Collision]));
        assert!(!all([Timeout, Reached, Reached]));
        // The person run passes on any outcome but a contact at fault.
        let with_person = |person_run: DemoRun| {
            passed(&[run(free, Reached), run(handout, Reached), run(guarded, Reached), person_run])
        };
        assert!(with_person(run(person, Timeout)));
        assert!(!with_person(run_with(person, Collision, 1)));
        let table = table(&[run(free, Reached), run(handout, Collision)]);
        assert!(table.contains("COLLISION") && table.contains("reported, not required"), "{table}");
    }
}
