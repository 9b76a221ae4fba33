//! `detourd`'s configuration file (TOML): one serde struct per section, unknown keys rejected,
//! every field documented with its default, validated once at start-up.
//!
//! ```
//! let config = detour_control::config::DaemonConfig::parse("[loop]\nrate_hz = 200.0\n", "inline").unwrap();
//! assert_eq!(config.period_ns(), 5_000_000);
//! ```

use std::path::Path;

use detour_core::avoidance::AvoidanceConfig;
use detour_core::config::{ConfigError, CoreConfig};
use detour_core::controller::ControllerConfig;
use detour_core::cycle::Controller;
use detour_core::ir_calibration::IrCalibration;
use detour_core::kinematics::RobotGeometry;
use serde::{Deserialize, Serialize};

use crate::monitor::OverrunPolicy;
use crate::realtime::RealtimeConfig;
use detour_interface::ipc::IpcConfig;

/// The whole file.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct DaemonConfig {
    /// `[loop]`: rate and deadline of the control loop.
    #[serde(rename = "loop")]
    pub control_loop: LoopConfig,
    /// `[inputs]`: freshness and plausibility limits for driver samples.
    pub inputs: InputConfig,
    /// `[goal]`: an optional goal to pursue from start-up (the goal channel overrides it).
    pub goal: Option<GoalConfig>,
    /// `[ipc]`: iceoryx2 namespace, root path and prefix.
    pub ipc: IpcConfig,
    /// `[realtime]`: scheduling policy, CPU affinity, memory locking.
    pub realtime: RealtimeConfig,
    /// `[monitor]`: what sustained deadline misses lead to.
    pub monitor: OverrunPolicy,
    /// `[controller]`: k_rho, k_alpha, k_beta (Eq. 4.12–4.13) and the goal tolerance.
    pub controller: ControllerConfig,
    /// `[avoidance]`: d_min, d_free (Eq. 4.4–4.5).
    pub avoidance: AvoidanceConfig,
    /// `[robot]`: wheel and sensor geometry, wheel-speed limit.
    pub robot: RobotGeometry,
    /// `[ir]`: the Eq. (4.15) calibration (see `detourd calibrate`).
    pub ir: IrCalibration,
}

/// `[loop]`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct LoopConfig {
    /// Control rate, Hz (default 100; 10 to 2000).
    pub rate_hz: f64,
    /// A cycle must publish its command within this time of its release, ms (default: the
    /// period; at most the period).
    pub deadline_ms: Option<f64>,
    /// Rate of the status message, Hz (default 10; at most `rate_hz`).
    pub status_rate_hz: f64,
}

impl Default for LoopConfig {
    fn default() -> Self {
        Self { rate_hz: 100.0, deadline_ms: None, status_rate_hz: 10.0 }
    }
}

/// `[inputs]`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct InputConfig {
    /// The robot stops when the newest IR sample is older than this, ms (default 50).
    pub ir_timeout_ms: f64,
    /// The robot stops when the newest pose sample is older than this, ms (default 50).
    pub pose_timeout_ms: f64,
    /// Samples stamped further than this into the future are rejected, ms (default 1).
    pub future_tolerance_ms: f64,
}

impl Default for InputConfig {
    fn default() -> Self {
        Self { ir_timeout_ms: 50.0, pose_timeout_ms: 50.0, future_tolerance_ms: 1.0 }
    }
}

/// `[goal]`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GoalConfig {
    /// Metres, base frame.
    pub x: f64,
    pub y: f64,
}

/// Why the configuration cannot be used. Every variant exits with code 78 (EX_CONFIG).
#[derive(Debug, thiserror::Error)]
pub enum DaemonConfigError {
    #[error("cannot read config file {path}: {source}")]
    Read { path: String, source: std::io::Error },
    #[error("config {origin}: `{key}`: {message}")]
    Parse { origin: String, key: String, message: String },
    #[error("config {origin}: {source}")]
    Invalid { origin: String, source: ConfigError },
}

impl DaemonConfigError {
    /// The dotted key at fault, when one is known.
    pub fn key(&self) -> Option<&str> {
        match self {
            DaemonConfigError::Read { .. } => None,
            DaemonConfigError::Parse { key, .. } => Some(key),
            DaemonConfigError::Invalid { source, .. } => Some(&source.key),
        }
    }
}

impl DaemonConfig {
    pub fn load(path: &Path) -> Result<Self, DaemonConfigError> {
        let shown = path.display().to_string();
        let text = std::fs::read_to_string(path)
            .map_err(|source| DaemonConfigError::Read { path: shown.clone(), source })?;
        Self::parse(&text, &shown)
    }

    /// Parses and validates TOML text; `origin` names it in error messages.
    pub fn parse(text: &str, origin: &str) -> Result<Self, DaemonConfigError> {
        let config: DaemonConfig = toml::from_str(text).map_err(|e| DaemonConfigError::Parse {
            origin: origin.to_owned(),
            key: e.span().map(|span| key_at(text, span.start)).unwrap_or_else(|| "(file)".into()),
            message: e.message().to_owned(),
        })?;
        config
            .validate()
            .map_err(|source| DaemonConfigError::Invalid { origin: origin.to_owned(), source })?;
        Ok(config)
    }

    /// The effective configuration as TOML (`--print-config`).
    pub fn to_toml(&self) -> String {
        toml::to_string(self).expect("the configuration always serialises")
    }

    pub fn core(&self) -> CoreConfig {
        CoreConfig { controller: self.controller, avoidance: self.avoidance, robot: self.robot, ir: self.ir }
    }

    /// The validated control core.
    pub fn controller(&self) -> Result<Controller, ConfigError> {
        Controller::new(self.core())
    }

    pub fn period_ns(&self) -> u64 {
        (1e9 / self.control_loop.rate_hz).round() as u64
    }

    pub fn deadline_ns(&self) -> u64 {
        self.control_loop.deadline_ms.map_or(self.period_ns(), |ms| (ms * 1e6).round() as u64)
    }

    /// Every how many cycles a status message goes out.
    pub fn status_every(&self) -> u64 {
        (self.control_loop.rate_hz / self.control_loop.status_rate_hz).round().max(1.0) as u64
    }

    fn validate(&self) -> Result<(), ConfigError> {
        let l = &self.control_loop;
        if !(10.0..=2000.0).contains(&l.rate_hz) {
            return Err(ConfigError::new(
                "loop.rate_hz",
                format!("must be between 10 and 2000 Hz, got {}", l.rate_hz),
            ));
        }
        if let Some(deadline) = l.deadline_ms {
            let period_ms = 1e3 / l.rate_hz;
            if !(deadline > 0.0 && deadline <= period_ms) {
                return Err(ConfigError::new(
                    "loop.deadline_ms",
                    format!("must be positive and at most the period ({period_ms} ms), got {deadline}"),
                ));
            }
        }
        if !(l.status_rate_hz > 0.0 && l.status_rate_hz <= l.rate_hz) {
            return Err(ConfigError::new(
                "loop.status_rate_hz",
                format!(
                    "must be positive and at most loop.rate_hz ({}), got {}",
                    l.rate_hz, l.status_rate_hz
                ),
            ));
        }
        let i = &self.inputs;
        for (key, value) in
            [("inputs.ir_timeout_ms", i.ir_timeout_ms), ("inputs.pose_timeout_ms", i.pose_timeout_ms)]
        {
            if !(value > 0.0 && value.is_finite()) {
                return Err(ConfigError::new(
                    key,
                    format!("must be a positive number of milliseconds, got {value}"),
                ));
            }
        }
        if !(i.future_tolerance_ms >= 0.0 && i.future_tolerance_ms.is_finite()) {
            return Err(ConfigError::new(
                "inputs.future_tolerance_ms",
                "must be zero or a positive number of ms",
            ));
        }
        if let Some(g) = self.goal
            && !(g.x.is_finite() && g.y.is_finite())
        {
            return Err(ConfigError::new("goal", "x and y must be finite numbers of metres"));
        }
        self.ipc.validate()?;
        self.realtime.validate()?;
        self.monitor.validate()?;
        self.controller().map(|_| ())
    }
}

/// The dotted key (`table.key`) of the line holding byte `offset` of a TOML text (also used by
/// `detour-bridge` for its own file).
pub fn key_at(text: &str, offset: usize) -> String {
    let before = &text[..offset.min(text.len())];
    let line_start = before.rfind('\n').map_or(0, |i| i + 1);
    let line = text[line_start..].lines().next().unwrap_or("").trim();
    let table = before[..line_start]
        .lines()
        .rev()
        .map(str::trim)
        .find(|l| l.starts_with('['))
        .map(|l| l.trim_matches(|c| c == '[' || c == ']').trim().to_owned());
    if line.starts_with('[') {
        return line.trim_matches(|c| c == '[' || c == ']').trim().to_owned();
    }
    let key = line.split('=').next().unwrap_or("").trim();
    match (table, key.is_empty()) {
        (Some(t), false) => format!("{t}.{key}"),
        (Some(t), true) => t,
        (None, false) => key.to_owned(),
        (None, true) => "(file)".to_owned(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn key_of(text: &str) -> String {
        DaemonConfig::parse(text, "test").unwrap_err().key().unwrap_or("").to_owned()
    }

    #[test]
    fn an_empty_file_is_the_demo_configuration() {
        let c = DaemonConfig::parse("", "empty").unwrap();
        assert_eq!(c.period_ns(), 10_000_000);
        assert_eq!(c.deadline_ns(), 10_000_000);
        assert_eq!((c.controller.k_rho, c.controller.k_beta), (1.0, -1.0));
    }

    #[test]
    fn each_bad_value_names_its_key() {
        assert_eq!(key_of("[loop]\nrate_hz = 0.0\n"), "loop.rate_hz");
        assert_eq!(key_of("[loop]\nrate_hz = -5.0\n"), "loop.rate_hz");
        assert_eq!(key_of("[loop]\nrate_hz = 100.0\ndeadline_ms = 20.0\n"), "loop.deadline_ms");
        assert_eq!(key_of("[controller]\nk_alpha = 1.0\n"), "controller.k_alpha");
        assert_eq!(key_of("[controller]\nk_gamma = 1.0\n"), "controller.k_gamma");
        assert_eq!(key_of("[loop]\nrate_hz = \"fast\"\n"), "loop.rate_hz");
        assert_eq!(key_of("[inputs]\nir_timeout_ms = 0.0\n"), "inputs.ir_timeout_ms");
        assert_eq!(key_of("[avoidance]\nd_min_m = 0.2\n"), "avoidance.d_free_m");
        assert_eq!(key_of("[[loop]]\n"), "loop");
    }

    #[test]
    fn malformed_toml_is_a_parse_error_with_a_location() {
        let err = DaemonConfig::parse("[loop\nrate_hz = 1", "test").unwrap_err();
        assert!(matches!(err, DaemonConfigError::Parse { .. }), "{err}");
    }

    #[test]
    fn the_printed_config_parses_back_to_the_same_values() {
        let c = DaemonConfig::parse("[goal]\nx = 0.7\ny = 1.0\n[loop]\ndeadline_ms = 5.0\n", "t").unwrap();
        assert_eq!(DaemonConfig::parse(&c.to_toml(), "printed").unwrap(), c);
    }
}
