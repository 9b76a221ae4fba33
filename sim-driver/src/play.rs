//! `detour-sim run`: one scenario, against a running `detourd` or the daemon's loop in this
//! process, with the recorded path written as CSV, SVG and MCAP when asked.

use std::path::{Path, PathBuf};
use std::sync::atomic::AtomicBool;

use detour_control::config::{DaemonConfig, DaemonConfigError};
use detour_interface::exit::ExitCode;
use detour_link::Link;

use crate::in_process::run_in_process;
use crate::live::{DriverPorts, LiveError, run_live};
use crate::mcap_export::McapError;
use crate::plot::{PlotError, plot_run};
use crate::record::Recorder;
use crate::scenario::{Scenario, ScenarioError};
use crate::simulation::Report;

/// Where a run is played and what it writes besides its report.
#[derive(Debug, Clone)]
pub struct Play<'a> {
    pub scenario: &'a Path,
    /// detourd's configuration file (default: the defaults).
    pub config: Option<&'a Path>,
    /// The daemon's namespace (default: `ipc.namespace` of the configuration, else "default").
    pub namespace: Option<String>,
    /// Against the daemon's loop in this process, instead of a running `detourd`.
    pub in_process: bool,
    pub record: Option<&'a Path>,
    pub plot: Option<&'a Path>,
    pub mcap: Option<&'a Path>,
}

/// Why a run could not be played or its outputs written.
#[derive(Debug, thiserror::Error)]
pub enum PlayError {
    #[error(transparent)]
    Scenario(#[from] ScenarioError),
    #[error(transparent)]
    Config(#[from] DaemonConfigError),
    #[error(transparent)]
    Live(#[from] LiveError),
    #[error("cannot write {path}: {source}; check that its directory exists and is writable")]
    Record { path: PathBuf, source: std::io::Error },
    #[error(transparent)]
    Plot(#[from] PlotError),
    #[error(transparent)]
    Mcap(#[from] McapError),
}

impl PlayError {
    /// The exit code `detour-sim run` ends with when this error stops it.
    pub fn exit_code(&self) -> ExitCode {
        match self {
            PlayError::Scenario(_) | PlayError::Config(_) => ExitCode::Config,
            PlayError::Live(e) => e.exit_code(),
            PlayError::Record { .. } | PlayError::Plot(_) | PlayError::Mcap(_) => ExitCode::Software,
        }
    }
}

impl Play<'_> {
    /// Plays the scenario until its outcome and writes the outputs asked for.
    pub fn run(&self, shutdown: &AtomicBool) -> Result<Report, PlayError> {
        let scenario = Scenario::load(self.scenario)?;
        let config = self.config.map_or_else(|| Ok(DaemonConfig::default()), DaemonConfig::load)?;
        let mut recorder = Recorder::new(config.avoidance.memory.max_age_s);
        let report = if self.in_process {
            run_in_process(&scenario, &config, Some(&mut recorder)).map_err(LiveError::from)?
        } else {
            let namespace = self
                .namespace
                .clone()
                .or_else(|| config.ipc.namespace.clone())
                .unwrap_or_else(|| "default".into());
            let link = Link::attach(&config.ipc, &namespace, "detour-sim").map_err(LiveError::from)?;
            let mut ports = DriverPorts::open(&link).map_err(LiveError::from)?;
            run_live(&mut ports, &scenario, &config, Some(&mut recorder), shutdown)?
        };
        if let Some(path) = self.record {
            let written =
                std::fs::File::create(path).and_then(|f| recorder.write_csv(std::io::BufWriter::new(f)));
            written.map_err(|source| PlayError::Record { path: path.to_path_buf(), source })?;
        }
        if let Some(path) = self.plot {
            plot_run(path, &scenario, &recorder, &report, &config.robot)?;
        }
        if let Some(path) = self.mcap {
            crate::mcap_export::write(path, &scenario, &recorder, &config.robot)?;
        }
        Ok(report)
    }
}
