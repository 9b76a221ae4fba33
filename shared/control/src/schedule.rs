//! Absolute-time release schedule of the fixed-rate loop: release k is `start + k·period`, so
//! the loop never drifts. A cycle that overruns past later releases skips them (they are
//! counted as missed) and the loop resumes on its original phase, as ros2_control does.

/// The release times of a periodic loop.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ReleaseSchedule {
    start_ns: u64,
    period_ns: u64,
    index: u64,
}

impl ReleaseSchedule {
    pub fn new(start_ns: u64, period_ns: u64) -> Self {
        assert!(period_ns > 0, "a period of zero is rejected by config validation");
        Self { start_ns, period_ns, index: 0 }
    }

    /// The scheduled time of the current release.
    pub fn release_ns(&self) -> u64 {
        self.start_ns + self.index * self.period_ns
    }

    pub fn period_ns(&self) -> u64 {
        self.period_ns
    }

    /// Moves this and every later release by `by_ns` (negative is earlier): the phase lock's
    /// correction. The period stays the same.
    pub fn shift(&mut self, by_ns: i64) {
        self.start_ns = self.start_ns.saturating_add_signed(by_ns);
    }

    /// Moves to the next release that is still in the future at `now_ns` and returns how many
    /// releases were skipped because the loop was still busy when they came.
    pub fn advance(&mut self, now_ns: u64) -> u64 {
        self.index += 1;
        let next = self.release_ns();
        if now_ns < next {
            return 0;
        }
        let skipped = (now_ns - next) / self.period_ns + 1;
        self.index += skipped;
        skipped
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn releases_are_multiples_of_the_period_from_the_start() {
        let mut s = ReleaseSchedule::new(1_000, 10);
        assert_eq!(s.release_ns(), 1_000);
        assert_eq!(s.advance(1_003), 0);
        assert_eq!(s.release_ns(), 1_010);
        assert_eq!(s.advance(1_019), 0);
        assert_eq!(s.release_ns(), 1_020);
    }

    #[test]
    fn a_shift_moves_every_later_release_and_keeps_the_period() {
        let mut s = ReleaseSchedule::new(1_000, 10);
        s.advance(1_001);
        s.shift(-3);
        assert_eq!(s.release_ns(), 1_007);
        assert_eq!(s.advance(1_008), 0);
        assert_eq!(s.release_ns(), 1_017);
    }

    #[test]
    fn an_overrun_skips_the_passed_releases_and_keeps_the_phase() {
        let mut s = ReleaseSchedule::new(0, 10);
        // The cycle released at 0 finished at 35: releases 10, 20 and 30 have passed.
        assert_eq!(s.advance(35), 3);
        assert_eq!(s.release_ns(), 40);
        // Finishing exactly on a release counts it as passed.
        assert_eq!(s.advance(50), 1);
        assert_eq!(s.release_ns(), 60);
    }
}
