//! The loop figure's built-in baseline when `cyclictest` is not installed: a bare
//! `clock_nanosleep(TIMER_ABSTIME)` loop at the same interval and scheduling policy, measuring
//! what cyclictest measures (wake-up minus scheduled release) and nothing else. It is what the
//! kernel gives any thread on this machine, so the daemon loop's figure above it is the cost
//! of the loop itself.

use detour_rt::{SchedulingPolicy, monotonic_now_ns, set_scheduling, sleep_until_ns};

use super::loop_timing::Policy;
use super::stats::Distribution;

/// The baseline's name in the output.
pub const NAME: &str = "bare clock_nanosleep loop (built-in; cyclictest not installed)";

/// Release lateness of `cycles` absolute sleeps at `rate_hz`, on a fresh thread at `policy`
/// with timer slack 1 ns (as the daemon loop runs).
pub fn measure(rate_hz: f64, cycles: u64, policy: Policy) -> Distribution {
    let period_ns = (1e9 / rate_hz).round() as u64;
    std::thread::spawn(move || {
        let sched = match policy {
            Policy::Normal => SchedulingPolicy::Normal,
            Policy::Fifo(p) => SchedulingPolicy::Fifo(p),
        };
        let _ = set_scheduling(sched);
        let _ = detour_rt::set_timer_slack_ns(1);
        let mut release = monotonic_now_ns() + period_ns;
        let mut lateness = Vec::with_capacity(cycles as usize);
        for _ in 0..cycles {
            let _ = sleep_until_ns(release);
            lateness.push(monotonic_now_ns().saturating_sub(release) as f64);
            release += period_ns;
        }
        Distribution::from_samples(lateness)
    })
    .join()
    .expect("the baseline thread finishes")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_built_in_baseline_measures_one_lateness_per_cycle() {
        let d = measure(1000.0, 20, Policy::Normal);
        assert_eq!(d.count, 20);
        assert!(d.min_ns >= 0.0 && d.max_ns >= d.min_ns);
    }
}
