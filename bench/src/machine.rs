//! What the benchmark ran on.

use serde::Serialize;

#[derive(Debug, Clone, Serialize)]
pub struct Machine {
    pub cpu_model: String,
    pub cores: usize,
    pub kernel: String,
    pub preempt_rt: bool,
    /// Whether this process may use SCHED_FIFO.
    pub sched_fifo_permitted: bool,
    pub cyclictest: Option<String>,
    /// The 1-minute load average when the run started (a shared host's figures depend on it).
    pub load_average_1min: Option<f64>,
}

/// The 1-minute load average (`/proc/loadavg`).
pub fn load_average() -> Option<f64> {
    std::fs::read_to_string("/proc/loadavg").ok()?.split_whitespace().next()?.parse().ok()
}

impl Machine {
    pub fn probe() -> Self {
        let cpuinfo = std::fs::read_to_string("/proc/cpuinfo").unwrap_or_default();
        let cpu_model = cpuinfo
            .lines()
            .find(|l| l.starts_with("model name"))
            .and_then(|l| l.split(':').nth(1))
            .map_or_else(|| "unknown".to_owned(), |m| m.trim().to_owned());
        let version = std::fs::read_to_string("/proc/version").unwrap_or_default();
        let kernel = version.split_whitespace().nth(2).unwrap_or("unknown").to_owned();
        let preempt_rt = std::fs::read_to_string("/sys/kernel/realtime").is_ok_and(|s| s.trim() == "1")
            || version.contains("PREEMPT_RT");
        Self {
            cpu_model,
            cores: std::thread::available_parallelism().map_or(1, |n| n.get()),
            kernel,
            preempt_rt,
            sched_fifo_permitted: fifo_permitted(),
            cyclictest: which("cyclictest"),
            load_average_1min: load_average(),
        }
    }

    pub fn describe(&self) -> String {
        format!(
            "{} ({} cores), Linux {}{}, SCHED_FIFO {}, cyclictest {}",
            self.cpu_model,
            self.cores,
            self.kernel,
            if self.preempt_rt { " PREEMPT_RT" } else { " (not PREEMPT_RT)" },
            if self.sched_fifo_permitted { "permitted" } else { "not permitted" },
            self.cyclictest.as_deref().unwrap_or("not installed"),
        )
    }
}

/// Tries SCHED_FIFO on a short-lived thread.
fn fifo_permitted() -> bool {
    use detour_rt::{SchedulingPolicy, set_scheduling};
    std::thread::spawn(|| set_scheduling(SchedulingPolicy::Fifo(1)).is_ok()).join().unwrap_or(false)
}

fn which(program: &str) -> Option<String> {
    std::env::var_os("PATH")?
        .to_str()?
        .split(':')
        .map(|dir| std::path::Path::new(dir).join(program))
        .find(|p| p.is_file())
        .map(|p| p.display().to_string())
}
