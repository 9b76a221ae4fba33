//! `detourd`'s configuration file (TOML): one serde struct per section, unknown keys rejected,
//! every field documented with its default, validated once at start-up.
//!
//! ```
//! let config = detour_control::config::DaemonConfig::parse("[loop]\nrate_hz = 200.0\n", "inline").unwrap();
//! assert_eq!(config.period_ns(), 5_000_000);
//! ```

use std::path::Path;

use detour_core::avoidance::AvoidanceConfig;
use detour_core::config::{ConfigError, CoreConfig, TextPosition, require_positive_at_most, require_within};
use detour_core::controller::ControllerConfig;
use detour_core::cycle::Controller;
use detour_core::ir_calibration::IrCalibration;
use detour_core::kinematics::RobotGeometry;
use serde::{Deserialize, Serialize};

use crate::monitor::OverrunPolicy;
use crate::phase::PhaseLockSettings;
use crate::realtime::RealtimeConfig;
use crate::wake::WakeSettings;
use detour_interface::ipc::IpcConfig;
use detour_interface::validation::check_goal_position;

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
    /// `[record]`: the black box: where the record of every cycle goes, and how much of it.
    pub record: RecordConfig,
}

/// `[loop]`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct LoopConfig {
    /// Control rate, Hz (default 100; 10 to 2000).
    pub rate_hz: f64,
    /// A cycle must publish its command within this time of its release, ms (default: the
    /// period; 0.1 to the period: one cycle alone takes tens of µs).
    pub deadline_ms: Option<f64>,
    /// Rate of the status message, Hz (default 10; 1 to `rate_hz`: `detourctl` waits 2 s for a
    /// status).
    pub status_rate_hz: f64,
    /// `"wake"` (default): wake on each IR sample (polled from `wake_early_us` before it is due
    /// until `wake_wait_us` after), with the phase-locked release half a period after the
    /// samples as the backstop; `"sensor"`: move the releases, by at most `phase_slew_percent`
    /// of the period per cycle, so that each comes `phase_lead_us` after the IR samples arrive,
    /// while a driver publishes at the loop's rate (no polling: for a SCHED_FIFO daemon that
    /// shares its CPU with the driver); `"off"`: releases keep the phase of start-up. "wake" is
    /// the default because it alone met p50 ≤ 100 µs at 100 Hz under SCHED_OTHER
    /// (docs/benchmarks.md §4).
    pub phase_lock: PhaseLockMode,
    /// How long after an IR sample's timestamp the locked release comes, µs (default 20; at
    /// most half the period). It must cover the driver's publish and the IPC hop.
    pub phase_lead_us: f64,
    /// The largest phase shift per cycle, percent of the period (default 1; 0 to 10). A driver
    /// whose rate is farther than this from the loop's is not followed.
    pub phase_slew_percent: f64,
    /// With `phase_lock = "wake"`: how long before a sample is due the loop starts polling for
    /// it, µs (default 30; it covers the timer's wake-up lateness and the driver's early
    /// samples). `wake_early_us + wake_wait_us` is at most half the period.
    pub wake_early_us: f64,
    /// With `phase_lock = "wake"`: how long after a sample is due the loop keeps polling for a
    /// late one before it sleeps to the backstop, µs (default 200; it covers the driver's
    /// jitter, and is CPU the loop spends when a sample is late or missing).
    pub wake_wait_us: f64,
    /// With `phase_lock = "wake"`: after that polling, how often the loop looks again for a
    /// sample still overdue until the backstop, asleep in between, µs (default 100; 0: sleep to
    /// the backstop; else 10 to half the period). It bounds what a sample later than the
    /// polling waits, at a wake-up per recheck while one is overdue.
    pub wake_recheck_us: f64,
}

impl Default for LoopConfig {
    fn default() -> Self {
        Self {
            rate_hz: 100.0,
            deadline_ms: None,
            status_rate_hz: 10.0,
            phase_lock: PhaseLockMode::Wake,
            phase_lead_us: 20.0,
            phase_slew_percent: 1.0,
            wake_early_us: 30.0,
            wake_wait_us: 200.0,
            wake_recheck_us: 100.0,
        }
    }
}

/// `[loop] phase_lock`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum PhaseLockMode {
    /// Releases follow the IR samples' phase.
    Sensor,
    /// Each cycle runs when its IR sample arrives; the phase-locked release is the backstop.
    Wake,
    /// Releases keep the phase they started with.
    Off,
}

/// `[inputs]`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct InputConfig {
    /// The robot stops when the newest IR sample is older than this, ms (default 50; 5 to
    /// 1000: below, a driver at the nominal 100 Hz is stale between its samples; above, the
    /// robot drives on a dead driver's data for over a second).
    pub ir_timeout_ms: f64,
    /// The robot stops when the newest pose sample is older than this, ms (default 50; 5 to
    /// 1000).
    pub pose_timeout_ms: f64,
    /// Samples stamped further than this into the future are rejected, ms (default 1; 0 to
    /// 1000).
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
    /// Metres, base frame; |x|, |y| ≤ 10 000 (the goal channel's limit).
    pub x: f64,
    pub y: f64,
}

/// `[record]`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RecordConfig {
    /// Record every sample, cycle, status and event (default true).
    pub enabled: bool,
    /// The directory of the segments (default `/var/lib/detour/record`, under the unit's
    /// `StateDirectory=`); `DETOUR_RECORD_DIR` overrides it. Created when missing.
    pub directory: String,
    /// The segments together stay below this size, MiB (default 1024; 1 to 1 000 000): the
    /// oldest go first.
    pub max_total_mib: f64,
    /// A segment ends after this long, s (default 600; 1 to 86 400), or at a fifth of
    /// `max_total_mib`, whichever comes first.
    pub segment_s: f64,
}

impl Default for RecordConfig {
    fn default() -> Self {
        Self {
            enabled: true,
            directory: "/var/lib/detour/record".into(),
            max_total_mib: 1024.0,
            segment_s: 600.0,
        }
    }
}

impl RecordConfig {
    /// The directory in force: `DETOUR_RECORD_DIR` if set, else `directory`.
    pub fn resolved_directory(&self) -> std::path::PathBuf {
        std::env::var_os(detour_interface::ipc::RECORD_DIR_ENV)
            .map_or_else(|| self.directory.clone().into(), Into::into)
    }

    fn validate(&self) -> Result<(), ConfigError> {
        if self.directory.is_empty() {
            return Err(ConfigError::new("record.directory", "must name a directory"));
        }
        require_within("record.max_total_mib", self.max_total_mib, 1.0..=1e6, "MiB")?;
        require_within("record.segment_s", self.segment_s, 1.0..=86_400.0, "s")
    }
}

/// The largest configuration file read, bytes: a real one is a few KiB, and `--config
/// /dev/zero` must be an error, not a read until memory runs out.
pub const MAX_CONFIG_BYTES: u64 = 1024 * 1024;

/// Why the configuration cannot be used. Every variant exits with code 78 (EX_CONFIG).
#[derive(Debug, thiserror::Error)]
pub enum DaemonConfigError {
    #[error("cannot read config file {path}: {source}")]
    Read { path: String, source: std::io::Error },
    #[error("config file {path} is larger than {MAX_CONFIG_BYTES} bytes: not a configuration file")]
    TooLarge { path: String },
    #[error("config file {path} is not UTF-8 text (byte {valid_up_to}): not a configuration file")]
    NotText { path: String, valid_up_to: usize },
    #[error("config {origin}, line {line}, column {column}: `{key}`: {message}")]
    Parse { origin: String, line: usize, column: usize, key: String, message: String },
    #[error("config {origin}: {source}")]
    Invalid { origin: String, source: ConfigError },
}

impl DaemonConfigError {
    /// The dotted key at fault, when one is known.
    pub fn key(&self) -> Option<&str> {
        match self {
            DaemonConfigError::Read { .. }
            | DaemonConfigError::TooLarge { .. }
            | DaemonConfigError::NotText { .. } => None,
            DaemonConfigError::Parse { key, .. } => Some(key),
            DaemonConfigError::Invalid { source, .. } => Some(&source.key),
        }
    }
}

impl DaemonConfig {
    /// Reads (at most [`MAX_CONFIG_BYTES`]), parses and validates a file.
    pub fn load(path: &Path) -> Result<Self, DaemonConfigError> {
        use std::io::Read;
        let shown = path.display().to_string();
        let read_error = |source| DaemonConfigError::Read { path: shown.clone(), source };
        let mut bytes = Vec::new();
        std::fs::File::open(path)
            .and_then(|file| file.take(MAX_CONFIG_BYTES + 1).read_to_end(&mut bytes))
            .map_err(read_error)?;
        if bytes.len() as u64 > MAX_CONFIG_BYTES {
            return Err(DaemonConfigError::TooLarge { path: shown });
        }
        let text = String::from_utf8(bytes).map_err(|e| DaemonConfigError::NotText {
            path: shown.clone(),
            valid_up_to: e.utf8_error().valid_up_to(),
        })?;
        Self::parse(&text, &shown)
    }

    /// Parses and validates TOML text; `origin` names it in error messages.
    pub fn parse(text: &str, origin: &str) -> Result<Self, DaemonConfigError> {
        let config: DaemonConfig = toml::from_str(text).map_err(|e| {
            let TextPosition { line, column, key } = TextPosition::of(text, e.span().map(|span| span.start));
            DaemonConfigError::Parse {
                origin: origin.to_owned(),
                line,
                column,
                key,
                message: e.message().to_owned(),
            }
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

    /// The core's sections, with the guarded strategy's cycle period taken from `[loop]`: the
    /// strategy integrates over the period the loop actually runs at.
    pub fn core(&self) -> CoreConfig {
        let mut avoidance = self.avoidance;
        avoidance.guarded.cycle_period_s = self.period_ns() as f64 * 1e-9;
        CoreConfig { controller: self.controller, avoidance, robot: self.robot, ir: self.ir }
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

    /// The phase lock's settings, or `None` when `[loop] phase_lock = "off"`. With `"wake"`
    /// the locked release is the backstop, half a period after the samples: as far as it can
    /// be from both neighbours, so a late sample is still waited for and a missing one is
    /// replaced by a cycle on the old one, while the rate stays the loop's.
    pub fn phase_lock(&self) -> Option<PhaseLockSettings> {
        let l = &self.control_loop;
        let lead_ns = match l.phase_lock {
            PhaseLockMode::Off => return None,
            PhaseLockMode::Sensor => (l.phase_lead_us * 1e3).round() as u64,
            PhaseLockMode::Wake => self.period_ns() / 2,
        };
        Some(PhaseLockSettings {
            period_ns: self.period_ns(),
            lead_ns,
            max_slew_ns: (self.period_ns() as f64 * l.phase_slew_percent / 100.0).round() as u64,
        })
    }

    /// The wake-on-sample settings, or `None` unless `[loop] phase_lock = "wake"`.
    pub fn wake(&self) -> Option<WakeSettings> {
        let l = &self.control_loop;
        (l.phase_lock == PhaseLockMode::Wake).then(|| WakeSettings {
            early_ns: (l.wake_early_us * 1e3).round() as u64,
            wait_ns: (l.wake_wait_us * 1e3).round() as u64,
            recheck_ns: (l.wake_recheck_us * 1e3).round() as u64,
            period_ns: self.period_ns(),
        })
    }

    /// Every how many cycles a status message goes out.
    pub fn status_every(&self) -> u64 {
        (self.control_loop.rate_hz / self.control_loop.status_rate_hz).round().max(1.0) as u64
    }

    fn validate(&self) -> Result<(), ConfigError> {
        self.control_loop.validate()?;
        self.inputs.validate()?;
        if let Some(goal) = self.goal {
            goal.validate()?;
        }
        self.ipc.validate()?;
        self.realtime.validate(self.deadline_ns())?;
        self.monitor.validate()?;
        self.record.validate()?;
        self.controller().map(|_| ())
    }
}

impl LoopConfig {
    fn validate(&self) -> Result<(), ConfigError> {
        require_within("loop.rate_hz", self.rate_hz, 10.0..=2000.0, "Hz")?;
        let period_ms = 1e3 / self.rate_hz;
        if let Some(deadline) = self.deadline_ms {
            require_within("loop.deadline_ms", deadline, 0.1..=period_ms, "ms")
                .map_err(|e| e.because("at most the period"))?;
        }
        require_within("loop.status_rate_hz", self.status_rate_hz, 1.0..=self.rate_hz, "Hz")
            .map_err(|e| e.because("detourctl waits 2 s for a status, and at most loop.rate_hz"))?;
        let half_period_us = 5e5 / self.rate_hz;
        let half_period = |e: ConfigError| e.because("half the period");
        for (key, value) in [
            ("loop.phase_lead_us", self.phase_lead_us),
            ("loop.wake_early_us", self.wake_early_us),
            ("loop.wake_wait_us", self.wake_wait_us),
        ] {
            require_within(key, value, 0.0..=half_period_us, "µs").map_err(half_period)?;
        }
        require_positive_at_most("loop.phase_slew_percent", self.phase_slew_percent, 10.0)
            .map_err(|e| e.because("% of the period per cycle"))?;
        if self.wake_recheck_us != 0.0 {
            require_within("loop.wake_recheck_us", self.wake_recheck_us, 10.0..=half_period_us, "µs")
                .map_err(|e| e.because("or 0: sleep to the backstop; at most half the period"))?;
        }
        if self.wake_early_us + self.wake_wait_us > half_period_us {
            return Err(ConfigError::new(
                "loop.wake_wait_us",
                format!(
                    "loop.wake_early_us + loop.wake_wait_us must be at most half the period ({half_period_us} µs): the backstop comes half a period after each sample; got {} + {}",
                    self.wake_early_us, self.wake_wait_us
                ),
            ));
        }
        Ok(())
    }
}

impl InputConfig {
    fn validate(&self) -> Result<(), ConfigError> {
        require_within("inputs.ir_timeout_ms", self.ir_timeout_ms, 5.0..=1000.0, "ms")?;
        require_within("inputs.pose_timeout_ms", self.pose_timeout_ms, 5.0..=1000.0, "ms")?;
        require_within("inputs.future_tolerance_ms", self.future_tolerance_ms, 0.0..=1000.0, "ms")
    }
}

impl GoalConfig {
    /// Within the goal channel's limits, so the configured goal is one the channel could carry.
    fn validate(&self) -> Result<(), ConfigError> {
        check_goal_position(self.x, self.y).map_err(|reason| {
            let key = if check_goal_position(self.x, 0.0).is_err() { "goal.x" } else { "goal.y" };
            ConfigError::new(key, reason.to_string())
        })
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
        let wake = c.wake().unwrap();
        assert_eq!((wake.early_ns, wake.wait_ns, wake.recheck_ns), (30_000, 200_000, 100_000));
        assert_eq!((c.controller.k_rho, c.controller.k_beta), (1.0, -1.0));
    }

    #[test]
    fn wake_on_sample_puts_the_backstop_half_a_period_after_the_samples() {
        let c = DaemonConfig::parse("[loop]\nrate_hz = 1000.0\nphase_lock = \"wake\"\n", "wake").unwrap();
        assert_eq!(c.phase_lock().unwrap().lead_ns, 500_000);
        assert!(c.wake().is_some());
        let sensor = DaemonConfig::parse("[loop]\nphase_lock = \"sensor\"\n", "sensor").unwrap();
        let lock = sensor.phase_lock().unwrap();
        assert_eq!((lock.lead_ns, lock.max_slew_ns), (20_000, 100_000));
        assert_eq!(sensor.wake(), None, "the phase lock alone has no polling");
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
        assert_eq!(key_of("[loop]\nphase_lead_us = 6000.0\n"), "loop.phase_lead_us");
        assert_eq!(key_of("[loop]\nphase_lead_us = -1.0\n"), "loop.phase_lead_us");
        assert_eq!(key_of("[loop]\nphase_slew_percent = 0.0\n"), "loop.phase_slew_percent");
        assert_eq!(key_of("[loop]\nphase_slew_percent = 50.0\n"), "loop.phase_slew_percent");
        assert_eq!(key_of("[loop]\nphase_lock = \"maybe\"\n"), "loop.phase_lock");
        assert_eq!(key_of("[loop]\nwake_early_us = -1.0\n"), "loop.wake_early_us");
        assert_eq!(key_of("[loop]\nwake_wait_us = inf\n"), "loop.wake_wait_us");
        assert_eq!(key_of("[loop]\nwake_recheck_us = 1.0\n"), "loop.wake_recheck_us");
        assert_eq!(key_of("[loop]\nrate_hz = 1000.0\nwake_recheck_us = 600.0\n"), "loop.wake_recheck_us");
        assert_eq!(key_of("[loop]\nwake_recheck_us = nan\n"), "loop.wake_recheck_us");
        assert_eq!(
            key_of("[loop]\nrate_hz = 2000.0\nwake_early_us = 100.0\nwake_wait_us = 200.0\n"),
            "loop.wake_wait_us"
        );
    }

    #[test]
    fn malformed_toml_is_a_parse_error_with_a_location() {
        let err = DaemonConfig::parse("[loop\nrate_hz = 1", "test").unwrap_err();
        assert!(matches!(err, DaemonConfigError::Parse { .. }), "{err}");
        let err = DaemonConfig::parse("[loop]\nrate_hz = 100.0\nstatus_rate_hz = = 3\n", "t").unwrap_err();
        assert!(err.to_string().contains("line 3, column 18"), "{err}");
    }

    #[test]
    fn every_value_out_of_its_range_names_its_key() {
        let cases = [
            ("[goal]\nx = 1e300\ny = 0.0\n", "goal.x"),
            ("[goal]\nx = 0.0\ny = -2e4\n", "goal.y"),
            ("[controller]\nk_rho = 1e300\n", "controller.k_rho"),
            ("[controller]\nk_alpha = 1e300\n", "controller.k_alpha"),
            ("[robot]\nmax_wheel_speed_rad_s = 1e300\n", "robot.max_wheel_speed_rad_s"),
            ("[robot]\nwheel_angles_rad = [1e300, 0.0, 1.0]\n", "robot.wheel_angles_rad"),
            ("[ir]\nc1 = 1e300\n", "ir.c1"),
            ("[avoidance]\ntemporary_goal_reached_m = 1e300\n", "avoidance.temporary_goal_reached_m"),
            ("[inputs]\nir_timeout_ms = 1e300\n", "inputs.ir_timeout_ms"),
            ("[inputs]\npose_timeout_ms = 1e-300\n", "inputs.pose_timeout_ms"),
            ("[inputs]\nfuture_tolerance_ms = 1e300\n", "inputs.future_tolerance_ms"),
            ("[loop]\nstatus_rate_hz = 1e-300\n", "loop.status_rate_hz"),
            ("[loop]\ndeadline_ms = 1e-12\n", "loop.deadline_ms"),
            ("[realtime]\ntimer_slack_ns = 18446744073709551615\n", "realtime.timer_slack_ns"),
            ("[realtime]\ntimer_slack_ns = 0\n", "realtime.timer_slack_ns"),
            ("[realtime]\nprefault_stack_kib = 100000000\n", "realtime.prefault_stack_kib"),
            ("[realtime]\ncpu_affinity = [1023]\n", "realtime.cpu_affinity"),
            ("[record]\nmax_total_mib = 0.5\n", "record.max_total_mib"),
            ("[record]\nsegment_s = nan\n", "record.segment_s"),
            ("[record]\ndirectory = \"\"\n", "record.directory"),
        ];
        for (text, key) in cases {
            assert_eq!(key_of(text), key, "{text}");
        }
        let long_root = format!("[ipc]\nroot_path = \"/{}\"\n", "r".repeat(5000));
        assert_eq!(key_of(&long_root), "ipc.root_path");
        let long_prefix = format!("[ipc]\nprefix = \"{}\"\n", "p".repeat(300));
        assert_eq!(key_of(&long_prefix), "ipc.prefix");
    }

    #[test]
    fn the_printed_config_parses_back_to_the_same_values() {
        let c = DaemonConfig::parse("[goal]\nx = 0.7\ny = 1.0\n[loop]\ndeadline_ms = 5.0\n", "t").unwrap();
        assert_eq!(DaemonConfig::parse(&c.to_toml(), "printed").unwrap(), c);
    }
}
