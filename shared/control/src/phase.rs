//! Phase lock of the fixed-rate loop to the IR sample stream: pure, no clock inside.
//!
//! A sample published just after a release waits almost a whole period for the next one, so
//! an unsynchronised loop adds half a period of latency on average. [`PhaseLock`] estimates,
//! from the CLOCK_MONOTONIC timestamps the driver puts on its IR samples, at which phase of
//! the loop's period they arrive, and asks the schedule to move its releases, by at most a
//! bounded slew per cycle, so that each release comes `lead` after the expected arrival. The
//! period itself never changes: only the phase moves, and only while a driver publishes at
//! the loop's own rate. With no samples, or samples at another rate, every correction is zero
//! and the loop runs free on whatever phase it has.

/// Settings of the lock, in nanoseconds.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct PhaseLockSettings {
    /// The loop's period.
    pub period_ns: u64,
    /// How long after a sample's timestamp the release should come: it covers the driver's
    /// publish and the IPC hop, so that the sample is there when the loop wakes.
    pub lead_ns: u64,
    /// The largest phase shift per cycle. It also bounds how far off the loop's rate a driver
    /// may be and still be followed: a driver farther off drifts faster than the lock can slew.
    pub max_slew_ns: u64,
}

/// Consecutive sample intervals over which the driver's rate is verified before the loop
/// follows it: enough to average the driver's wake-up jitter down to a fraction of the slew.
pub const RATE_CHECK_SAMPLES: u64 = 32;

/// At most one in this many of a rate check's periods may go without a sample.
const MAX_SKIP_DIVISOR: u64 = 8;

/// The share of the phase error corrected each cycle (within the slew bound): smooths the
/// driver's jitter so that the releases follow its mean phase, not each sample.
const GAIN_DIVISOR: i64 = 4;

/// Whether the loop currently follows the sample stream.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum LockState {
    /// No usable stream: releases stay where they are.
    Free,
    /// Samples arrive at about the loop's rate; their mean rate is being checked.
    Verifying,
    /// The releases follow the samples' phase.
    Locked,
}

/// The phase estimator. Feed it once per cycle with [`PhaseLock::observe`].
#[derive(Debug, Clone, Copy)]
pub struct PhaseLock {
    settings: PhaseLockSettings,
    state: LockState,
    /// The newest sample timestamp seen.
    last_ns: Option<u64>,
    /// Start of the current rate check and the intervals counted since.
    check_start_ns: u64,
    check_intervals: u64,
    /// Intervals of two periods in the current check: a few are skips, many are another rate.
    check_skips: u64,
}

impl PhaseLock {
    pub fn new(settings: PhaseLockSettings) -> Self {
        assert!(settings.period_ns > 0, "a period of zero is rejected by config validation");
        Self {
            settings,
            state: LockState::Free,
            last_ns: None,
            check_start_ns: 0,
            check_intervals: 0,
            check_skips: 0,
        }
    }

    pub fn state(&self) -> LockState {
        self.state
    }

    /// One cycle: `release_ns` is the release this cycle was scheduled at, `newest_ns` the
    /// timestamp of the newest accepted IR sample (the same one again when none arrived).
    /// Returns the shift to apply to the following releases: negative is earlier, and its
    /// magnitude is at most `max_slew_ns`; zero unless locked.
    pub fn observe(&mut self, release_ns: u64, newest_ns: Option<u64>) -> i64 {
        let period = self.settings.period_ns;
        let Some(sample_ns) = newest_ns.filter(|t| Some(*t) != self.last_ns) else {
            // No new sample: after two silent periods the stream is gone.
            let silent = self.last_ns.is_some_and(|t| release_ns.saturating_sub(t) > 2 * period);
            if silent && self.state != LockState::Free {
                tracing::info!("IR samples stopped: the loop runs free on its current phase");
                self.state = LockState::Free;
            }
            return 0;
        };
        if !self.track_rate(sample_ns) || self.state != LockState::Locked {
            return 0;
        }
        let target = sample_ns as i128 + i128::from(self.settings.lead_ns);
        let error = wrap(release_ns as i128 - target, period);
        let slew = self.settings.max_slew_ns as i64;
        (-error / GAIN_DIVISOR).clamp(-slew, slew)
    }

    /// Checks the interval to the previous sample and, every [`RATE_CHECK_SAMPLES`] periods,
    /// the mean interval: each must be within a quarter period of one period, or of two (the
    /// loop sees a sample skipped when its release crosses a sample's arrival, and a driver
    /// may drop one), the mean within the slew bound of the period. An implausible interval
    /// (a driver preempted, restarted, or at another rate) starts the check again without
    /// releasing a lock: only the mean decides that. Returns whether the interval was plausible.
    fn track_rate(&mut self, sample_ns: u64) -> bool {
        let period = self.settings.period_ns;
        let previous = self.last_ns.replace(sample_ns);
        let interval = previous.map(|p| sample_ns.saturating_sub(p));
        let periods = interval.map_or(0, |i| (i + period / 2) / period);
        let plausible = interval
            .is_some_and(|i| (1..=2).contains(&periods) && i.abs_diff(periods * period) <= period / 4);
        if self.state == LockState::Free {
            self.state = LockState::Verifying;
        }
        if !plausible {
            self.restart_check(sample_ns);
            return false;
        }
        self.check_intervals += periods;
        self.check_skips += periods - 1;
        if self.check_intervals < RATE_CHECK_SAMPLES {
            return true;
        }
        let span = sample_ns - self.check_start_ns;
        let mean_error = span.abs_diff(period * self.check_intervals) / self.check_intervals;
        let matches = mean_error <= self.settings.max_slew_ns
            && self.check_skips <= RATE_CHECK_SAMPLES / MAX_SKIP_DIVISOR;
        match (matches, self.state) {
            (true, LockState::Verifying) => {
                tracing::info!(lead_us = self.settings.lead_ns / 1000, "phase locked to the IR samples");
                self.state = LockState::Locked;
            }
            (false, LockState::Locked | LockState::Verifying) => {
                if self.state == LockState::Locked {
                    tracing::info!(
                        mean_error_ns = mean_error,
                        "IR samples no longer at the loop's rate: phase lock released"
                    );
                }
                self.state = LockState::Verifying;
            }
            _ => {}
        }
        self.restart_check(sample_ns);
        true
    }

    fn restart_check(&mut self, sample_ns: u64) {
        (self.check_start_ns, self.check_intervals, self.check_skips) = (sample_ns, 0, 0);
    }
}

/// `value` modulo `period`, in [−period/2, period/2).
fn wrap(value: i128, period: u64) -> i64 {
    let p = i128::from(period);
    ((value + p / 2).rem_euclid(p) - p / 2) as i64
}

#[cfg(test)]
mod tests {
    use super::*;

    const P: u64 = 10_000_000;

    fn lock() -> PhaseLock {
        PhaseLock::new(PhaseLockSettings { period_ns: P, lead_ns: 50_000, max_slew_ns: 100_000 })
    }

    /// Feeds `cycles` cycles of samples stamped `phase` into each period (releases at
    /// `start + k·P`, shifted as the lock asks) and returns the final release offset from the
    /// sample phase, with the next release and the last sample.
    fn follow(lock: &mut PhaseLock, start: u64, phase: u64, interval: u64, cycles: u64) -> (u64, u64, i64) {
        let mut release = start;
        let mut sample = start - P + phase;
        for _ in 0..cycles {
            while sample + interval <= release {
                sample += interval;
            }
            let shift = lock.observe(release, Some(sample));
            release = (release as i64 + P as i64 + shift) as u64;
        }
        (release, sample, wrap(release as i128 - (sample as i128), P))
    }

    #[test]
    fn the_error_wraps_to_the_nearest_release() {
        assert_eq!(wrap(1, P), 1);
        assert_eq!(wrap(P as i128 - 1, P), -1);
        assert_eq!(wrap(-(P as i128) - 3, P), -3);
        assert_eq!(wrap(P as i128 / 2, P), -(P as i64) / 2);
    }

    #[test]
    fn samples_at_the_loop_rate_lock_the_release_a_lead_after_them() {
        let mut l = lock();
        let (_, _, offset) = follow(&mut l, 1_000 * P, 3_000_000, P, 200);
        assert_eq!(l.state(), LockState::Locked);
        assert!((offset - 50_000).abs() <= 4, "release {offset} ns after the sample");
    }

    #[test]
    fn no_shift_is_larger_than_the_slew() {
        let mut l = lock();
        let mut release = 1_000 * P;
        for k in 0..100 {
            let shift = l.observe(release, Some(release - P / 2 + k));
            assert!(shift.unsigned_abs() <= 100_000);
            release += P;
        }
    }

    #[test]
    fn a_driver_at_another_rate_is_never_followed() {
        // (A driver at a multiple of the loop's rate shows the loop one sample per period, at
        // the loop's rate: following it is right, and not tested here.)
        for interval in [2 * P, P + P / 50, P - P / 50, P + P / 2] {
            let mut l = lock();
            let mut release = 1_000 * P;
            let mut sample = release - P;
            for _ in 0..500 {
                while sample + interval <= release {
                    sample += interval;
                }
                assert_eq!(l.observe(release, Some(sample)), 0, "interval {interval}");
                release += P;
            }
            assert_ne!(l.state(), LockState::Locked, "interval {interval}");
        }
    }

    #[test]
    fn silence_releases_the_lock_and_new_samples_verify_again() {
        let mut l = lock();
        let (_, sample, _) = follow(&mut l, 1_000 * P, 1_000_000, P, 100);
        assert_eq!(l.state(), LockState::Locked);
        assert_eq!(l.observe(sample + P, Some(sample)), 0);
        assert_eq!(l.observe(sample + 2 * P, Some(sample)), 0);
        assert_eq!(l.state(), LockState::Locked, "two periods without a sample are tolerated");
        l.observe(sample + 2 * P + 1, Some(sample));
        assert_eq!(l.state(), LockState::Free);
        let (_, _, offset) = follow(&mut l, sample + 10 * P, 7_000_000, P, 200);
        assert_eq!(l.state(), LockState::Locked);
        assert!((offset - 50_000).abs() <= 4, "{offset}");
    }
}
