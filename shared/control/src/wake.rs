//! Wake-on-sample (`[loop] phase_lock = "wake"`): when each cycle of the loop waits, pure, no
//! clock inside.
//!
//! The phase lock alone releases the loop a fixed lead after the expected sample: a sample
//! later than the lead (the driver's jitter) waits a whole period for the next release. Here
//! the loop sleeps until shortly before the sample is due, polls for it, and runs its cycle the
//! moment it is there. The fixed-rate, phase-locked release is kept as the backstop: each
//! period of the schedule (a *slot*, ending at its release) runs exactly one cycle, on the
//! sample if it came in time, else at the release on the previous one. So the rate never
//! exceeds the loop's (a driver at twice the rate is served once per period), a missing or
//! stopped driver still gets a cycle every period (and the stale-input fail-safe), and the
//! deadline monitor still sees every cycle.
//!
//! A sample later than the spin (a driver the host stalled) is not left for the backstop, half
//! a period away: until the backstop the loop looks again every `wake_recheck_us`, asleep in
//! between, so such a sample waits about a recheck (plus the timer's wake-up) and the CPU is
//! spent only while one is overdue.
//!
//! A driver that notifies the IR channel's event after each sample is not polled for: the
//! loop sleeps from the slot's opening until the notification or the backstop, whichever comes
//! first, in one call ([`Ports::wait_ir_until_ns`]: `ppoll` on the event's socket, whose
//! timeout is kept to the nanosecond; the event's own timed wait, a socket's `SO_RCVTIMEO`, is
//! rounded up to the kernel's tick, and iceoryx2's WaitSet to milliseconds). For a driver that
//! does not notify the wait is a bounded spin on the subscriber after an absolute
//! `clock_nanosleep`.
//!
//! [`Ports::wait_ir_until_ns`]: crate::ports::Ports::wait_ir_until_ns

/// The `[loop] wake_*` settings, in nanoseconds.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct WakeSettings {
    /// How long before the expected sample the polling starts.
    pub early_ns: u64,
    /// How long after the expected sample the polling goes on.
    pub wait_ns: u64,
    /// After the polling, how often the loop looks again until the backstop (0: never).
    pub recheck_ns: u64,
    /// The loop's period.
    pub period_ns: u64,
}

/// How one slot waits for its cycle.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct WakePlan {
    /// Sleep until then, then poll for a new IR sample.
    pub poll_from_ns: u64,
    /// Stop polling then (at most the backstop), then look again every recheck until the
    /// backstop.
    pub poll_until_ns: u64,
    /// Samples stamped from then on are this slot's: after the midpoint between the one due
    /// and the one before. An earlier one is a late sample of the slot before, which does not
    /// end the polling: taken at once, it would leave the sample due now for the next slot.
    pub this_slot_from_ns: u64,
    /// The slot's fixed-rate release: its cycle runs then at the latest.
    pub backstop_ns: u64,
    /// See [`WakeSettings::recheck_ns`].
    pub recheck_ns: u64,
}

/// Consecutive samples off the expected phase by more than the wait after which the estimate
/// takes the new phase (a driver restarted on another phase): fewer are the driver's outliers.
const REPHASE_AFTER: u32 = 4;

/// The share of a sample's deviation from its expected instant taken into the estimate, when
/// it came early and when late: the estimate follows the earliest of the recent samples, so
/// polling starts in time for an on-time one, and the wait covers the late ones.
const EARLY_GAIN_DIVISOR: i64 = 2;
const LATE_GAIN_DIVISOR: i64 = 32;

/// When the driver's samples are due: the early edge of their phase, from their timestamps. A
/// sample off it by more than the wait (an outlier: a driver preempted, a late sensor read)
/// does not move it, so the sample after is still expected on time; a few in a row move it to
/// the new phase.
#[derive(Debug, Clone, Copy)]
pub struct DueEstimator {
    period_ns: u64,
    wait_ns: u64,
    /// The timestamp the newest sample seen was expected at.
    expected_ns: Option<u64>,
    newest_ns: Option<u64>,
    outliers: u32,
}

impl DueEstimator {
    pub fn new(settings: WakeSettings) -> Self {
        Self {
            period_ns: settings.period_ns,
            wait_ns: settings.wait_ns,
            expected_ns: None,
            newest_ns: None,
            outliers: 0,
        }
    }

    /// One cycle: the timestamp of the newest accepted IR sample (the same again when none came).
    pub fn observe(&mut self, newest_ns: Option<u64>) {
        let Some(t) = newest_ns.filter(|t| Some(*t) != self.newest_ns) else { return };
        self.newest_ns = Some(t);
        let Some(mean) = self.expected_ns else {
            self.expected_ns = Some(t);
            return;
        };
        let periods = (t.saturating_sub(mean) + self.period_ns / 2) / self.period_ns;
        let predicted = mean + periods * self.period_ns;
        let deviation = t as i64 - predicted as i64;
        if deviation.unsigned_abs() <= self.wait_ns {
            self.outliers = 0;
            let gain = if deviation < 0 { EARLY_GAIN_DIVISOR } else { LATE_GAIN_DIVISOR };
            self.expected_ns = Some(predicted.saturating_add_signed(deviation / gain));
            return;
        }
        self.outliers += 1;
        self.expected_ns = Some(if self.outliers >= REPHASE_AFTER { t } else { predicted });
        if self.outliers >= REPHASE_AFTER {
            self.outliers = 0;
        }
    }

    /// The first instant on the samples' phase, after the newest, that is not more than the
    /// wait before `opened_ns` (a sample missed or long overdue is not waited for).
    pub fn due_ns(&self, opened_ns: u64) -> Option<u64> {
        let mean = self.expected_ns?;
        let first = mean + self.period_ns;
        let behind = opened_ns.saturating_sub(self.wait_ns).saturating_sub(first);
        Some(first + behind.div_ceil(self.period_ns) * self.period_ns)
    }
}

impl WakePlan {
    /// The plan of the slot that opened at `opened_ns` (the previous cycle's end) and ends at
    /// `backstop_ns`, for a sample due at `due_ns` (`None` when the loop is not locked to a
    /// driver: then it only sleeps to the backstop, a fixed-rate loop). The polling window is
    /// clipped to the slot, so a cycle never runs before its slot has opened or after its
    /// release; a sample overdue before the slot opened is looked for once, at once.
    pub fn new(settings: WakeSettings, opened_ns: u64, backstop_ns: u64, due_ns: Option<u64>) -> Self {
        let Some(due) = due_ns else {
            return Self {
                poll_from_ns: backstop_ns,
                poll_until_ns: backstop_ns,
                this_slot_from_ns: 0,
                backstop_ns,
                recheck_ns: 0,
            };
        };
        let opened = opened_ns.min(backstop_ns);
        let poll_from_ns = due.saturating_sub(settings.early_ns).clamp(opened, backstop_ns);
        let poll_until_ns = due.saturating_add(settings.wait_ns).clamp(poll_from_ns, backstop_ns);
        let this_slot_from_ns = due.saturating_sub(settings.period_ns / 2);
        Self { poll_from_ns, poll_until_ns, this_slot_from_ns, backstop_ns, recheck_ns: settings.recheck_ns }
    }

    /// Whether a sample stamped `sample_ns` is the one this slot waits for.
    pub fn is_this_slots(&self, sample_ns: u64) -> bool {
        sample_ns >= self.this_slot_from_ns
    }

    /// Whether this slot polls for a sample at all.
    pub fn polls(&self) -> bool {
        self.poll_from_ns < self.backstop_ns
    }

    /// After a look at `looked_ns` that found no sample (the polling's end, then each
    /// recheck's wake-up), when to look again: a recheck later, if that is before the backstop
    /// (which runs the cycle anyway).
    pub fn recheck_after(&self, looked_ns: u64) -> Option<u64> {
        let next = looked_ns.saturating_add(self.recheck_ns);
        (self.recheck_ns > 0 && next < self.backstop_ns).then_some(next)
    }

    /// The release the deadline monitor measures a cycle woken at `wake_ns` by the sample
    /// stamped `sample_ns` against: when the sample became due — its timestamp, but not before
    /// the polling began (a sample already waiting was due then) nor after the wake-up (a
    /// timestamp from the future).
    pub fn release_of_sample(&self, sample_ns: u64, wake_ns: u64) -> u64 {
        sample_ns.clamp(self.poll_from_ns, wake_ns.max(self.poll_from_ns))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const SETTINGS: WakeSettings =
        WakeSettings { early_ns: 30, wait_ns: 200, recheck_ns: 1_000, period_ns: 10_000 };

    #[test]
    fn a_slot_polls_around_the_expected_sample() {
        let plan = WakePlan::new(SETTINGS, 0, 10_000, Some(5_000));
        assert_eq!((plan.poll_from_ns, plan.poll_until_ns, plan.backstop_ns), (4_970, 5_200, 10_000));
        assert!(plan.polls());
    }

    #[test]
    fn after_the_polling_the_slot_looks_again_every_recheck_until_its_backstop() {
        let plan = WakePlan::new(SETTINGS, 0, 10_000, Some(5_000));
        assert_eq!(plan.recheck_after(5_200), Some(6_200));
        assert_eq!(plan.recheck_after(8_999), Some(9_999));
        assert_eq!(plan.recheck_after(9_000), None, "the backstop runs the cycle then anyway");
        let never = WakePlan::new(WakeSettings { recheck_ns: 0, ..SETTINGS }, 0, 10_000, Some(5_000));
        assert_eq!(never.recheck_after(5_200), None);
        assert_eq!(WakePlan::new(SETTINGS, 0, 10_000, None).recheck_after(0), None, "not locked: no polling");
    }

    #[test]
    fn a_late_sample_of_the_slot_before_is_not_this_slots() {
        // Due at 15 000, the one before at 5 000: from the midpoint, 10 000, samples are this slot's.
        let plan = WakePlan::new(SETTINGS, 10_000, 20_000, Some(15_000));
        assert!(!plan.is_this_slots(9_999), "5 µs late for the slot before");
        assert!(plan.is_this_slots(10_000) && plan.is_this_slots(14_990) && plan.is_this_slots(15_150));
    }

    #[test]
    fn without_an_expected_sample_the_slot_sleeps_to_its_backstop() {
        let plan = WakePlan::new(SETTINGS, 0, 10_000, None);
        assert_eq!((plan.poll_from_ns, plan.poll_until_ns), (10_000, 10_000));
        assert!(!plan.polls());
    }

    #[test]
    fn the_polling_never_leaves_the_slot() {
        // Due before the slot opened (an overdue sample): one look at the opening, no spin.
        assert_eq!(WakePlan::new(SETTINGS, 6_000, 10_000, Some(5_000)).poll_from_ns, 6_000);
        assert_eq!(WakePlan::new(SETTINGS, 6_000, 10_000, Some(5_000)).poll_until_ns, 6_000);
        // Due at the end of the slot: polling stops at the backstop.
        let late = WakePlan::new(SETTINGS, 0, 10_000, Some(9_900));
        assert_eq!((late.poll_from_ns, late.poll_until_ns), (9_870, 10_000));
        // Due after the slot: the next slot will poll for it.
        assert!(!WakePlan::new(SETTINGS, 0, 10_000, Some(12_000)).polls());
        // A previous cycle that ran past this release: the slot is over when it opens.
        assert!(!WakePlan::new(SETTINGS, 11_000, 10_000, Some(5_000)).polls());
    }

    #[test]
    fn an_outlier_does_not_move_the_expected_phase_and_a_new_phase_does() {
        let mut due = DueEstimator::new(SETTINGS);
        assert_eq!(due.due_ns(0), None);
        due.observe(Some(100_000));
        assert_eq!(due.due_ns(100_001), Some(110_000));
        due.observe(Some(112_000)); // 2 µs late: beyond the 200 ns wait, an outlier
        assert_eq!(due.due_ns(112_001), Some(120_000), "the next is expected on time");
        due.observe(Some(120_160)); // late within the wait: 1/32 of it is taken
        assert_eq!(due.due_ns(120_161), Some(130_005));
        due.observe(Some(129_905)); // early: half of it
        assert_eq!(due.due_ns(129_906), Some(139_955));
        for k in 1..=4 {
            due.observe(Some(134_955 + k * 10_000)); // a new phase, half a period away
        }
        assert_eq!(due.due_ns(175_001), Some(184_955));
    }

    #[test]
    fn a_missed_sample_is_not_waited_for() {
        let mut due = DueEstimator::new(SETTINGS);
        due.observe(Some(100_000));
        assert_eq!(due.due_ns(109_000), Some(110_000));
        assert_eq!(due.due_ns(110_200), Some(110_000), "still within the wait");
        assert_eq!(due.due_ns(110_201), Some(120_000), "missed: the next one");
        assert_eq!(due.due_ns(135_000), Some(140_000));
    }

    #[test]
    fn a_woken_cycle_is_measured_from_when_its_sample_was_due() {
        let plan = WakePlan::new(SETTINGS, 0, 10_000, Some(5_000));
        assert_eq!(plan.release_of_sample(5_100, 5_101), 5_100, "from its timestamp");
        assert_eq!(plan.release_of_sample(3_000, 4_990), 4_970, "waiting: from the start of polling");
        assert_eq!(plan.release_of_sample(5_500, 5_101), 5_101, "stamped in the future: no lateness");
    }
}
