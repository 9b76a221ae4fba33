//! Demo 4.1 in one command: start `detourd` on a fresh namespace, run the no-obstacle and the
//! obstacle scenario against it, draw both paths, stop and reap the daemon.

use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::sync::atomic::AtomicBool;

use detour_control::config::DaemonConfig;
use detour_interface::ipc::Link;

use crate::child::DaemonChild;
use crate::live::{DriverPorts, LiveError, run_live};
use crate::plot::plot_run;
use crate::record::Recorder;
use crate::scenario::Scenario;
use crate::simulation::{Outcome, Report};

/// The two scenarios of Demo 4.1, shipped inside the binary (the same files as `scenarios/`).
pub const DEMO_SCENARIOS: [(&str, &str); 2] = [
    ("lab-demo-free", include_str!("../../scenarios/lab-demo-free.toml")),
    ("lab-demo-obstacle", include_str!("../../scenarios/lab-demo-obstacle.toml")),
];

/// Why the demo could not run.
#[derive(Debug, thiserror::Error)]
pub enum DemoError {
    #[error(
        "cannot start the daemon {path}: {source} (build it with `cargo build --release`, or pass --daemon PATH)"
    )]
    Spawn { path: String, source: std::io::Error },
    #[error("cannot write into {path}: {source}")]
    Output { path: String, source: std::io::Error },
    #[error("{0}")]
    Config(String),
    #[error("{0}")]
    Plot(String),
    #[error("{0}")]
    Live(#[from] LiveError),
    #[error("the daemon exited with {status} (its log is in {log})")]
    Daemon { status: std::process::ExitStatus, log: String },
}

/// One finished demo run.
pub struct DemoRun {
    pub report: Report,
    pub plot: PathBuf,
    pub csv: PathBuf,
}

/// Starts `detourd` on `namespace`, its log into `log`.
fn spawn_daemon(
    daemon: &Path,
    namespace: &str,
    config: Option<&Path>,
    log: &Path,
) -> Result<DaemonChild, DemoError> {
    let log_file = std::fs::File::create(log)
        .map_err(|source| DemoError::Output { path: log.display().to_string(), source })?;
    let mut command = Command::new(daemon);
    command.arg("--namespace").arg(namespace).stdin(Stdio::null()).stdout(Stdio::null()).stderr(log_file);
    if let Some(config) = config {
        command.arg("--config").arg(config);
    }
    DaemonChild::spawn(&mut command)
        .map_err(|source| DemoError::Spawn { path: daemon.display().to_string(), source })
}

/// Runs Demo 4.1 and writes `<scenario>.svg` and `<scenario>.csv` into `out_dir`.
pub fn run_demo(
    daemon: &Path,
    config_path: Option<&Path>,
    out_dir: &Path,
    shutdown: &AtomicBool,
) -> Result<Vec<DemoRun>, DemoError> {
    let output_error = |path: &Path| {
        let path = path.display().to_string();
        move |source| DemoError::Output { path, source }
    };
    std::fs::create_dir_all(out_dir).map_err(output_error(out_dir))?;
    let config = match config_path {
        Some(p) => DaemonConfig::load(p).map_err(|e| DemoError::Config(e.to_string()))?,
        None => DaemonConfig::default(),
    };
    let namespace = format!("demo-{}", std::process::id());
    let log = out_dir.join("detourd.log");
    let mut daemon = spawn_daemon(daemon, &namespace, config_path, &log)?;
    let link = Link::attach(&config.ipc, &namespace, "detour-sim").map_err(LiveError::from)?;
    let mut ports = DriverPorts::open(&link).map_err(LiveError::from)?;
    let mut runs = Vec::new();
    for (name, text) in DEMO_SCENARIOS {
        let scenario = Scenario::parse(text, name).expect("the shipped demo scenarios are valid");
        let mut recorder = Recorder::default();
        let report =
            run_live(&mut ports, &scenario, config.robot, &config.ir, Some(&mut recorder), shutdown)?;
        let (plot, csv) = (out_dir.join(format!("{name}.svg")), out_dir.join(format!("{name}.csv")));
        plot_run(&plot, &scenario, &recorder.rows, &report, &config.robot).map_err(DemoError::Plot)?;
        let file = std::fs::File::create(&csv).map_err(output_error(&csv))?;
        recorder.write_csv(std::io::BufWriter::new(file)).map_err(output_error(&csv))?;
        runs.push(DemoRun { report, plot, csv });
    }
    drop(ports);
    drop(link);
    let status = daemon.stop().map_err(output_error(&log))?;
    if !status.success() {
        return Err(DemoError::Daemon { status, log: log.display().to_string() });
    }
    Ok(runs)
}

/// The demo's result table.
pub fn table(runs: &[DemoRun]) -> String {
    let mut out = format!(
        "{:<20} {:<10} {:>14} {:>9} {:>15}\n",
        "scenario", "outcome", "final error", "time", "min clearance"
    );
    for run in runs {
        let r = &run.report;
        let clearance = r.min_clearance_m.map_or("-".to_owned(), |c| format!("{:.1} mm", c * 1000.0));
        let outcome = match r.outcome {
            Outcome::Reached => "reached",
            Outcome::Collision => "COLLISION",
            Outcome::Timeout => "TIMEOUT",
        };
        out += &format!(
            "{:<20} {:<10} {:>11.1} mm {:>7.1} s {:>15}\n",
            r.scenario,
            outcome,
            r.final_error_m * 1000.0,
            r.time_s,
            clearance
        );
    }
    out
}
