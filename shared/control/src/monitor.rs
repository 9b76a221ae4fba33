//! Deadline monitoring: per cycle the release lateness (wake-up − scheduled release), the
//! execution time (wake-up → command published) and completion against the deadline. The
//! histograms are allocated once, at start-up; recording never allocates.
//!
//! The monitor reports and decides, as copper-rs's monitors do: the loop records each cycle,
//! and [`OverrunPolicy`] turns runs of consecutive misses into a [`Decision`] — hold the robot
//! at zero in mode `overrun`, or stop the daemon with its own exit code so that systemd
//! restarts it.

use detour_core::config::ConfigError;
use detour_interface::messages::DurationStats;
use hdrhistogram::Histogram;
use serde::{Deserialize, Serialize};

/// Durations up to 10 s are resolved to 3 significant digits; longer ones saturate.
const HISTOGRAM_MAX_NS: u64 = 10_000_000_000;

/// The quantiles [`DurationHistogram::stats`] reports.
const QUANTILES: [f64; 3] = [0.5, 0.99, 0.999];

/// One duration's distribution.
#[derive(Debug, Clone)]
pub struct DurationHistogram {
    histogram: Histogram<u64>,
    sum_ns: u128,
    /// p50, p99 and p99.9, followed as values are recorded.
    cursors: [QuantileCursor; QUANTILES.len()],
}

impl Default for DurationHistogram {
    fn default() -> Self {
        Self {
            histogram: Histogram::new_with_bounds(1, HISTOGRAM_MAX_NS, 3).expect("constant bounds are valid"),
            sum_ns: 0,
            cursors: QUANTILES.map(QuantileCursor::new),
        }
    }
}

impl DurationHistogram {
    pub fn record(&mut self, ns: u64) {
        let clamped = ns.clamp(1, HISTOGRAM_MAX_NS);
        self.histogram.saturating_record(clamped);
        self.sum_ns += u128::from(ns);
        for cursor in &mut self.cursors {
            cursor.recorded(clamped);
        }
    }

    pub fn count(&self) -> u64 {
        self.histogram.len()
    }

    /// Exactly the figures of `Histogram::value_at_quantile`, which scans the histogram's
    /// counters (tens of thousands) from the first each time: at the status rate that scan was
    /// most of the loop's own cost when idle. The cursors move only as far as the quantiles did.
    pub fn stats(&mut self) -> DurationStats {
        let n = self.histogram.len();
        if n == 0 {
            return DurationStats::default();
        }
        let [p50_ns, p99_ns, p999_ns] = self.cursors.each_mut().map(|c| c.value(&self.histogram));
        DurationStats {
            min_ns: self.histogram.min(),
            mean_ns: (self.sum_ns / u128::from(n)) as u64,
            p50_ns,
            p99_ns,
            p999_ns,
            max_ns: self.histogram.max(),
        }
    }
}

/// Where one quantile of a histogram lies: the bucket starting at `start`, with `below` values
/// recorded in the buckets under it. Recording a value updates `below`; reading the quantile
/// walks from the bucket to the one that now holds it.
#[derive(Debug, Clone, Copy)]
struct QuantileCursor {
    quantile: f64,
    start: u64,
    below: u64,
}

impl QuantileCursor {
    fn new(quantile: f64) -> Self {
        Self { quantile, start: 0, below: 0 }
    }

    /// `ns` was recorded (clamped to the histogram's range).
    fn recorded(&mut self, ns: u64) {
        if ns < self.start {
            self.below += 1;
        }
    }

    /// The highest value of the first bucket whose values and those below reach the quantile
    /// of all values recorded (at least one), as `Histogram::value_at_quantile` defines it.
    /// `histogram` holds at least one value.
    fn value(&mut self, histogram: &Histogram<u64>) -> u64 {
        let target = ((self.quantile * histogram.len() as f64).ceil() as u64).max(1);
        // Bounded by the histogram's ends, so that the loop never spins whatever the counts say.
        while self.below >= target && self.start > 0 {
            self.start = histogram.lowest_equivalent(self.start - 1);
            self.below = self.below.saturating_sub(histogram.count_at(self.start));
        }
        while self.start <= histogram.max() && self.below + histogram.count_at(self.start) < target {
            self.below += histogram.count_at(self.start);
            self.start = histogram.next_non_equivalent(self.start);
        }
        histogram.highest_equivalent(self.start)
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

/// `[monitor]`: what sustained deadline misses lead to.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct OverrunPolicy {
    /// After this many consecutive deadline misses the robot is held at zero in mode
    /// `overrun`: commands that come late are commands for a robot that has moved on
    /// (default 5; 0 = never hold).
    pub hold_after_misses: u32,
    /// A hold ends after this many consecutive cycles on time (default 20).
    pub resume_after_on_time: u32,
    /// After this many consecutive deadline misses the daemon stops, after a final zero
    /// command, with exit code 75 so that systemd's `Restart=on-failure` starts it afresh
    /// (default 500, 5 s at 100 Hz; 0 = never exit).
    pub exit_after_misses: u32,
}

impl Default for OverrunPolicy {
    fn default() -> Self {
        Self { hold_after_misses: 5, resume_after_on_time: 20, exit_after_misses: 500 }
    }
}

impl OverrunPolicy {
    pub fn validate(&self) -> Result<(), ConfigError> {
        if self.resume_after_on_time == 0 {
            return Err(ConfigError::new(
                "monitor.resume_after_on_time",
                "must be at least 1: a hold ends only after cycles on time",
            ));
        }
        if self.exit_after_misses != 0
            && self.hold_after_misses != 0
            && self.exit_after_misses < self.hold_after_misses
        {
            return Err(ConfigError::new(
                "monitor.exit_after_misses",
                format!(
                    "must be 0 (never) or at least monitor.hold_after_misses ({}): the robot is held before the daemon gives up",
                    self.hold_after_misses
                ),
            ));
        }
        Ok(())
    }
}

/// What the loop must do after a cycle, by the [`OverrunPolicy`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Decision {
    /// Drive as the controller says.
    Drive,
    /// Hold the robot at zero in mode `overrun` until cycles are on time again.
    Hold,
    /// Stop the loop: the overruns have lasted too long.
    Exit,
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
    policy: OverrunPolicy,
    consecutive_misses: u32,
    consecutive_on_time: u32,
    decision: Decision,
}

const WARNING_INTERVAL_NS: u64 = 1_000_000_000;

impl DeadlineMonitor {
    pub fn new(deadline_ns: u64, policy: OverrunPolicy) -> Self {
        Self {
            deadline_ns,
            lateness: DurationHistogram::default(),
            execution: DurationHistogram::default(),
            cycles: 0,
            deadline_misses: 0,
            missed_releases: 0,
            last_warning_ns: None,
            misses_since_warning: 0,
            policy,
            consecutive_misses: 0,
            consecutive_on_time: 0,
            decision: Decision::Drive,
        }
    }

    /// What the policy decided after the last recorded cycle.
    pub fn decision(&self) -> Decision {
        self.decision
    }

    fn decide(&mut self, on_time: bool) {
        let p = &self.policy;
        if on_time {
            self.consecutive_misses = 0;
            self.consecutive_on_time = self.consecutive_on_time.saturating_add(1);
            if self.decision == Decision::Hold && self.consecutive_on_time >= p.resume_after_on_time {
                self.decision = Decision::Drive;
            }
            return;
        }
        self.consecutive_on_time = 0;
        self.consecutive_misses = self.consecutive_misses.saturating_add(1);
        let reached = |limit: u32| limit != 0 && self.consecutive_misses >= limit;
        if reached(p.exit_after_misses) {
            self.decision = Decision::Exit;
        } else if reached(p.hold_after_misses) {
            self.decision = Decision::Hold;
        }
    }

    /// Records one cycle: released at `release_ns`, woke at `wake_ns`, done at `done_ns`,
    /// after which `skipped` releases had already passed.
    pub fn record(&mut self, release_ns: u64, wake_ns: u64, done_ns: u64, skipped: u64) -> Verdict {
        self.cycles += 1;
        self.missed_releases += skipped;
        self.lateness.record(wake_ns.saturating_sub(release_ns));
        self.execution.record(done_ns.saturating_sub(wake_ns));
        let on_time = done_ns.saturating_sub(release_ns) <= self.deadline_ns;
        self.decide(on_time);
        if on_time {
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
    use proptest::prelude::*;

    use super::*;

    proptest! {
        /// Whatever is recorded, and however often the figures are read in between, they are
        /// those of a scan of the whole histogram.
        #[test]
        fn the_quantiles_are_those_of_a_full_scan(
            batches in prop::collection::vec(prop::collection::vec(0u64..20_000_000_000, 0..40), 1..30),
            scale in 0u32..30,
        ) {
            let mut h = DurationHistogram::default();
            for batch in batches {
                for ns in batch {
                    h.record(ns >> scale);
                }
                let stats = h.stats();
                if h.count() == 0 {
                    prop_assert_eq!(stats, DurationStats::default());
                    continue;
                }
                let scan = QUANTILES.map(|q| h.histogram.value_at_quantile(q));
                prop_assert_eq!([stats.p50_ns, stats.p99_ns, stats.p999_ns], scan);
            }
        }
    }

    #[test]
    fn lateness_and_execution_are_measured_from_release_and_wake_up() {
        let mut m = DeadlineMonitor::new(10_000, OverrunPolicy::default());
        assert_eq!(m.record(1_000, 1_200, 1_700, 0), Verdict::OnTime);
        assert_eq!(m.lateness.stats().max_ns, 200);
        assert_eq!(m.execution.stats().max_ns, 500);
    }

    #[test]
    fn misses_are_counted_and_warned_about_at_most_once_a_second() {
        let mut m = DeadlineMonitor::new(
            1_000,
            OverrunPolicy { hold_after_misses: 0, exit_after_misses: 0, ..Default::default() },
        );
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

    /// Records a cycle that took `busy_ns` from its release, `k` periods of 1 ms into the run.
    fn cycle(m: &mut DeadlineMonitor, k: u64, busy_ns: u64) -> Decision {
        let release = k * 1_000_000;
        m.record(release, release, release + busy_ns, 0);
        m.decision()
    }

    #[test]
    fn consecutive_misses_hold_the_robot_and_cycles_on_time_release_it() {
        let policy = OverrunPolicy { hold_after_misses: 3, resume_after_on_time: 2, exit_after_misses: 0 };
        let mut m = DeadlineMonitor::new(500_000, policy);
        let late = 800_000;
        // Two misses, one on time, two misses: never three in a row.
        let decisions: Vec<_> =
            [late, late, 1, late, late].iter().zip(0..).map(|(&b, k)| cycle(&mut m, k, b)).collect();
        assert!(decisions.iter().all(|d| *d == Decision::Drive), "{decisions:?}");
        assert_eq!(cycle(&mut m, 5, late), Decision::Hold, "the third miss in a row holds");
        assert_eq!(cycle(&mut m, 6, 1), Decision::Hold, "one cycle on time is not enough");
        assert_eq!(cycle(&mut m, 7, 1), Decision::Drive);
    }

    #[test]
    fn overruns_that_last_stop_the_loop() {
        let policy = OverrunPolicy { hold_after_misses: 2, resume_after_on_time: 1, exit_after_misses: 4 };
        let mut m = DeadlineMonitor::new(500_000, policy);
        let decisions: Vec<_> = (0..4).map(|k| cycle(&mut m, k, 2_000_000)).collect();
        assert_eq!(decisions, [Decision::Drive, Decision::Hold, Decision::Hold, Decision::Exit]);
    }

    #[test]
    fn the_policy_must_hold_before_it_exits() {
        let bad = OverrunPolicy { hold_after_misses: 10, exit_after_misses: 5, ..Default::default() };
        assert_eq!(bad.validate().unwrap_err().key, "monitor.exit_after_misses");
        let never = OverrunPolicy { resume_after_on_time: 0, ..Default::default() };
        assert_eq!(never.validate().unwrap_err().key, "monitor.resume_after_on_time");
        assert!(OverrunPolicy::default().validate().is_ok());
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
