//! `[realtime]`: the real-time settings of the loop thread, applied once at start-up.
//!
//! A setting that cannot be applied (typically: no privilege) is one clear warning and the
//! daemon goes on, unless `strict = true` makes it a start-up error (exit code 77).

use serde::{Deserialize, Serialize};

use detour_core::config::ConfigError;

use detour_rt::{self as rt, SchedulingPolicy};

/// The scheduling policy names of the config file.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Policy {
    /// SCHED_OTHER (default).
    #[default]
    Normal,
    /// SCHED_FIFO at `priority`.
    Fifo,
}

/// `[realtime]`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RealtimeConfig {
    /// `"normal"` or `"fifo"` (default `"normal"`).
    pub policy: Policy,
    /// SCHED_FIFO priority, 1–99 (default 80; used with `policy = "fifo"`).
    pub priority: u8,
    /// CPUs to pin the loop thread to (default: none, any CPU).
    pub cpu_affinity: Vec<usize>,
    /// mlockall(MCL_CURRENT | MCL_FUTURE) (default false).
    pub lock_memory: bool,
    /// Stack to pre-fault before the loop starts, KiB (default 256; 0 disables).
    pub prefault_stack_kib: usize,
    /// Timer slack of the loop thread, ns (default 1: wake-ups as close to the release as the
    /// kernel allows; the kernel's own default is 50 000).
    pub timer_slack_ns: u64,
    /// Make any setting that cannot be applied a start-up error, exit code 77 (default false).
    pub strict: bool,
}

impl Default for RealtimeConfig {
    fn default() -> Self {
        Self {
            policy: Policy::Normal,
            priority: 80,
            cpu_affinity: Vec::new(),
            lock_memory: false,
            prefault_stack_kib: 256,
            timer_slack_ns: 1,
            strict: false,
        }
    }
}

/// A real-time setting that could not be applied.
#[derive(Debug, thiserror::Error)]
#[error(
    "cannot apply realtime.{setting}: {source}; grant the privilege (e.g. LimitRTPRIO / LimitMEMLOCK in the systemd unit, or CAP_SYS_NICE / CAP_IPC_LOCK) or remove the setting"
)]
pub struct RealtimeError {
    pub setting: &'static str,
    pub source: std::io::Error,
}

impl RealtimeConfig {
    pub fn validate(&self) -> Result<(), ConfigError> {
        if self.policy == Policy::Fifo && !(1..=99).contains(&self.priority) {
            return Err(ConfigError::new(
                "realtime.priority",
                format!("must be 1–99 for SCHED_FIFO, got {}", self.priority),
            ));
        }
        let cpus = std::thread::available_parallelism().map_or(1, |n| n.get());
        if let Some(cpu) = self.cpu_affinity.iter().find(|&&c| c >= cpus) {
            return Err(ConfigError::new(
                "realtime.cpu_affinity",
                format!("CPU {cpu} does not exist; this machine has CPUs 0–{}", cpus - 1),
            ));
        }
        Ok(())
    }

    /// Applies every setting to the calling thread. Failures are warnings, or with `strict`
    /// the first failure is returned.
    pub fn apply(&self) -> Result<(), RealtimeError> {
        let policy = match self.policy {
            Policy::Normal => SchedulingPolicy::Normal,
            Policy::Fifo => SchedulingPolicy::Fifo(self.priority),
        };
        let mut results: Vec<(&'static str, std::io::Result<()>)> = vec![
            ("policy", rt::set_scheduling(policy)),
            ("timer_slack_ns", rt::set_timer_slack_ns(self.timer_slack_ns)),
        ];
        if !self.cpu_affinity.is_empty() {
            results.push(("cpu_affinity", rt::set_cpu_affinity(&self.cpu_affinity)));
        }
        if self.lock_memory {
            results.push(("lock_memory", rt::lock_all_memory()));
        }
        rt::prefault_stack(self.prefault_stack_kib * 1024);
        for (setting, result) in results {
            match result {
                Ok(()) => tracing::debug!(setting, "realtime setting applied"),
                Err(source) => {
                    let error = RealtimeError { setting, source };
                    if self.strict {
                        return Err(error);
                    }
                    tracing::warn!("{error}; continuing without it (set realtime.strict = true to refuse)");
                }
            }
        }
        Ok(())
    }
}
