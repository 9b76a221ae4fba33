//! Deadline monitoring: per cycle the release lateness (wake-up − scheduled release), the
//! execution time (wake-up → command published) and completion against the deadline. The
//! histograms are allocated once, at start-up; recording never allocates.

use detour_core::messages::DurationStats;
use hdrhistogram::Histogram;

/// Durations up to 10 s are resolved to 3 significant digits; longer ones saturate.
const HISTOGRAM_MAX_NS: u64 = 10_000_000_000;

/// One duration's distribution.
#[derive(Debug, Clone)]
pub struct DurationHistogram {
    histogram: Histogram<u64>,
    sum_ns: u128,
}

impl Default for DurationHistogram {
    fn default() -> Self {
        Self {
            histogram: Histogram::new_with_bounds(1, HISTOGRAM_MAX_NS, 3).expect("constant bounds are valid"),
            sum_ns: 0,
        }
    }
}

impl DurationHistogram {
    pub fn record(&mut self, ns: u64) {
        self.histogram.saturating_record(ns.clamp(1, HISTOGRAM_MAX_NS));
        self.sum_ns += u128::from(ns);
    }

    pub fn count(&self) -> u64 {
        self.histogram.len()
    }

    pub fn quantile_ns(&self, q: f64) -> u64 {
        self.histogram.value_at_quantile(q)
    }

    pub fn stats(&self) -> DurationStats {
        let n = self.histogram.len();
        if n == 0 {
            return DurationStats::default();
        }
        DurationStats {
            min_ns: self.histogram.min(),
            mean_ns: (self.sum_ns / u128::from(n)) as u64,
            p50_ns: self.quantile_ns(0.5),
            p99_ns: self.quantile_ns(0.99),
            p999_ns: self.quantile_ns(0.999),
            max_ns: self.histogram.max(),
        }
    }
}

/// What the monitor concluded about one cycle.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Verdict {
    OnTime,
    /// The cycle missed its deadline; `warn` is set at most once a second while misses go on,
    /// with the number of misses since the previous warning.
    Missed {
        warn: Option<u64>,
    },
}

/// Tracks timing of every cycle against the deadline.
#[derive(Debug, Clone)]
pub struct DeadlineMonitor {
    deadline_ns: u64,
    pub lateness: DurationHistogram,
    pub execution: DurationHistogram,
    pub cycles: u64,
    pub deadline_misses: u64,
    pub missed_releases: u64,
    last_warning_ns: Option<u64>,
    misses_since_warning: u64,
}

const WARNING_INTERVAL_NS: u64 = 1_000_000_000;

impl DeadlineMonitor {
    pub fn new(deadline_ns: u64) -> Self {
        Self {
            deadline_ns,
            lateness: DurationHistogram::default(),
            execution: DurationHistogram::default(),
            cycles: 0,
            deadline_misses: 0,
            missed_releases: 0,
            last_warning_ns: None,
            misses_since_warning: 0,
        }
    }

    /// Records one cycle: released at `release_ns`, woke at `wake_ns`, done at `done_ns`,
    /// after which `skipped` releases had already passed.
    pub fn record(&mut self, release_ns: u64, wake_ns: u64, done_ns: u64, skipped: u64) -> Verdict {
        self.cycles += 1;
        self.missed_releases += skipped;
        self.lateness.record(wake_ns.saturating_sub(release_ns));
        self.execution.record(done_ns.saturating_sub(wake_ns));
        if done_ns.saturating_sub(release_ns) <= self.deadline_ns {
            return Verdict::OnTime;
        }
        self.deadline_misses += 1;
        self.misses_since_warning += 1;
        let due = self.last_warning_ns.is_none_or(|last| done_ns.saturating_sub(last) >= WARNING_INTERVAL_NS);
        if !due {
            return Verdict::Missed { warn: None };
        }
        self.last_warning_ns = Some(done_ns);
        Verdict::Missed { warn: Some(std::mem::take(&mut self.misses_since_warning)) }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn lateness_and_execution_are_measured_from_release_and_wake_up() {
        let mut m = DeadlineMonitor::new(10_000);
        assert_eq!(m.record(1_000, 1_200, 1_700, 0), Verdict::OnTime);
        assert_eq!(m.lateness.stats().max_ns, 200);
        assert_eq!(m.execution.stats().max_ns, 500);
    }

    #[test]
    fn misses_are_counted_and_warned_about_at_most_once_a_second() {
        let mut m = DeadlineMonitor::new(1_000);
        let ms = 1_000_000;
        assert_eq!(m.record(0, 0, 2_000, 0), Verdict::Missed { warn: Some(1) });
        for k in 1..10 {
            assert_eq!(m.record(k * ms, k * ms, k * ms + 5_000, 0), Verdict::Missed { warn: None });
        }
        assert_eq!(
            m.record(1_000 * ms, 1_000 * ms, 1_000 * ms + 5_000, 2),
            Verdict::Missed { warn: Some(10) }
        );
        assert_eq!((m.deadline_misses, m.missed_releases, m.cycles), (11, 2, 11));
    }

    #[test]
    fn stats_summarise_the_distribution() {
        let mut h = DurationHistogram::default();
        for v in 1..=1000 {
            h.record(v * 1000);
        }
        let s = h.stats();
        assert_eq!(s.min_ns, 1000);
        assert!((s.p50_ns as i64 - 500_000).abs() < 1_000, "{s:?}");
        assert_eq!(s.mean_ns, 500_500);
        assert!(s.p999_ns >= 998_000 && s.max_ns >= 999_000);
    }
}
