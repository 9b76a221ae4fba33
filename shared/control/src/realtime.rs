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
    /// CPUs to pin the loop thread to (default: none, any CPU). Each id must be usable by the
    /// process: in its affinity mask, or isolated by the kernel (`isolcpus=`).
    pub cpu_affinity: Vec<usize>,
    /// mlockall(MCL_CURRENT | MCL_FUTURE) (default false).
    pub lock_memory: bool,
    /// Stack to pre-fault before the loop starts, KiB (default 256; 0 disables; at most
    /// 65 536 and at most half the stack limit, `ulimit -s`: the loop runs on the main thread,
    /// whose stack cannot grow past that limit, and the frames below the loop need the rest).
    pub prefault_stack_kib: usize,
    /// Timer slack of the loop thread, ns (default 1: wake-ups as close to the release as the
    /// kernel allows; the kernel's own default is 50 000). 1 to 1 000 000 and below the
    /// deadline: the kernel may wake the loop this late every cycle.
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

/// `prefault_stack_kib` against [`PREFAULT_STACK_MAX_KIB`] and half the stack limit (bytes;
/// `None`: unlimited). Touching the whole limit would overflow the stack before the loop runs.
fn check_prefault(kib: usize, stack_limit_bytes: Option<u64>) -> Result<(), ConfigError> {
    let half_limit_kib = stack_limit_bytes.map_or(usize::MAX, |b| (b / 1024 / 2) as usize);
    let max = PREFAULT_STACK_MAX_KIB.min(half_limit_kib);
    if kib > max {
        let limit = stack_limit_bytes.map_or("unlimited".to_owned(), |b| format!("{} KiB", b / 1024));
        return Err(ConfigError::new(
            "realtime.prefault_stack_kib",
            format!(
                "must be at most {max} KiB (64 MiB, and half the stack limit `ulimit -s` = {limit}: the loop runs on the main thread), got {kib}; lower it or raise the limit (LimitSTACK= in the unit)"
            ),
        ));
    }
    Ok(())
}

/// Each requested CPU id must be one of `usable` ([`rt::usable_cpus`]).
fn check_cpu_affinity(requested: &[usize], usable: &[usize]) -> Result<(), ConfigError> {
    match requested.iter().find(|c| !usable.contains(c)) {
        Some(cpu) => {
            let list: Vec<String> = usable.iter().map(usize::to_string).collect();
            Err(ConfigError::new(
                "realtime.cpu_affinity",
                format!("CPU {cpu} is not usable by this process; usable CPU ids: {}", list.join(", ")),
            ))
        }
        None => Ok(()),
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

/// The largest `timer_slack_ns` accepted: 1 ms, a tenth of the default period.
pub const TIMER_SLACK_MAX_NS: u64 = 1_000_000;
/// The largest `prefault_stack_kib` accepted whatever the stack limit: 64 MiB.
pub const PREFAULT_STACK_MAX_KIB: usize = 64 * 1024;

impl RealtimeConfig {
    /// Checks every setting; `deadline_ns` is the loop's deadline, which the timer slack must
    /// stay below. The stack limit and the usable CPUs are those of the calling process.
    pub fn validate(&self, deadline_ns: u64) -> Result<(), ConfigError> {
        if self.policy == Policy::Fifo && !(1..=99).contains(&self.priority) {
            return Err(ConfigError::new(
                "realtime.priority",
                format!("must be 1–99 for SCHED_FIFO, got {}", self.priority),
            ));
        }
        let slack_max = TIMER_SLACK_MAX_NS.min(deadline_ns.saturating_sub(1));
        if !(1..=slack_max).contains(&self.timer_slack_ns) {
            return Err(ConfigError::new(
                "realtime.timer_slack_ns",
                format!(
                    "must be 1 to {slack_max} ns (at most 1 ms and below the deadline), got {}",
                    self.timer_slack_ns
                ),
            ));
        }
        let stack_limit = rt::stack_limit_bytes().ok().flatten();
        check_prefault(self.prefault_stack_kib, stack_limit)?;
        if !self.cpu_affinity.is_empty() {
            let usable = rt::usable_cpus().map_err(|e| {
                ConfigError::new("realtime.cpu_affinity", format!("cannot read the usable CPUs: {e}"))
            })?;
            check_cpu_affinity(&self.cpu_affinity, &usable)?;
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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn cpu_affinity_is_checked_against_usable_ids_not_a_count() {
        // A 4-core board with CPU 3 isolated for the loop and CPU 2 taken away by a cgroup.
        let usable = [0, 1, 3];
        assert!(check_cpu_affinity(&[3], &usable).is_ok());
        let err = check_cpu_affinity(&[2], &usable).unwrap_err();
        assert_eq!(err.key, "realtime.cpu_affinity");
        assert!(err.reason.contains("0, 1, 3"), "{}", err.reason);
    }

    #[test]
    fn prefaulting_the_whole_stack_limit_is_refused() {
        let eight_mib = Some(8 * 1024 * 1024);
        assert!(check_prefault(256, eight_mib).is_ok());
        assert!(check_prefault(4096, eight_mib).is_ok());
        assert_eq!(check_prefault(8192, eight_mib).unwrap_err().key, "realtime.prefault_stack_kib");
        assert!(check_prefault(PREFAULT_STACK_MAX_KIB + 1, None).is_err());
    }
}
