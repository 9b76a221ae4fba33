//! When each cycle of the loop is released: the fixed-rate schedule, moved by the phase lock
//! (`[loop] phase_lock = "sensor"` or `"wake"`), and with `"wake"` the plan by which a slot
//! waits for its IR sample before the backstop. Every period (a *slot*) runs exactly one cycle.

use crate::clock::Clock;
use crate::control_loop::LoopSettings;
use crate::phase::{LockState, PhaseLock};
use crate::ports::Ports;
use crate::schedule::ReleaseSchedule;
use crate::wake::{DueEstimator, WakePlan, WakeSettings};

/// Chooses each slot's release and waits for it.
pub struct Releaser {
    schedule: ReleaseSchedule,
    phase: Option<PhaseLock>,
    wake: Option<WakeSettings>,
    due: Option<DueEstimator>,
    /// When the current slot opened: the previous slot's end or its cycle's, whichever is later.
    opened_ns: u64,
}

/// How a slot's cycle was woken.
#[derive(Debug, Clone, Copy)]
pub struct Wakeup {
    /// The slot's fixed-rate release.
    pub backstop_ns: u64,
    /// How the slot waited for its sample, with `phase_lock = "wake"`.
    pub plan: Option<WakePlan>,
    /// Whether the slot's IR sample woke it (else the backstop did).
    pub on_sample: bool,
    /// When the cycle started.
    pub at_ns: u64,
}

/// What a slot's cycle counts from, and what the schedule skipped after it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Released {
    /// The release the deadline monitor measures the cycle from.
    pub release_ns: u64,
    /// Releases that passed while the cycle ran (an overrun).
    pub skipped: u64,
}

impl Releaser {
    /// The first slot ends one period after `now_ns`.
    pub fn new(settings: &LoopSettings, now_ns: u64) -> Self {
        let schedule = ReleaseSchedule::new(now_ns + settings.period_ns, settings.period_ns);
        Self {
            opened_ns: schedule.release_ns() - settings.period_ns,
            schedule,
            phase: settings.phase_lock.map(PhaseLock::new),
            wake: settings.wake,
            due: settings.wake.map(DueEstimator::new),
        }
    }

    /// The current slot's fixed-rate release.
    pub fn backstop_ns(&self) -> u64 {
        self.schedule.release_ns()
    }

    /// Waits for the current slot's cycle: its IR sample (with a wake plan) or the backstop.
    pub fn wait(&self, clock: &impl Clock, ports: &mut impl Ports) -> Wakeup {
        let backstop_ns = self.backstop_ns();
        let plan = self.plan(backstop_ns);
        let on_sample = match &plan {
            Some(plan) => wait_for_sample(clock, ports, plan),
            None => {
                clock.sleep_until_ns(backstop_ns);
                false
            }
        };
        Wakeup { backstop_ns, plan, on_sample, at_ns: clock.now_ns() }
    }

    /// The slot's wake plan; the sample's due time is trusted only once the phase is locked.
    fn plan(&self, backstop_ns: u64) -> Option<WakePlan> {
        let locked = self.phase.as_ref().is_some_and(|lock| lock.state() == LockState::Locked);
        self.wake.map(|wake| {
            let due = self.due.as_ref().filter(|_| locked).and_then(|d| d.due_ns(self.opened_ns));
            WakePlan::new(wake, self.opened_ns, backstop_ns, due)
        })
    }

    /// Ends the slot whose cycle woke as `wakeup` and finished at `done_ns`, the newest IR
    /// sample's timestamp being `newest_before` before the cycle and `newest` after it, and
    /// opens the next.
    pub fn finish(
        &mut self,
        wakeup: &Wakeup,
        newest_before: Option<u64>,
        newest: Option<u64>,
        done_ns: u64,
    ) -> Released {
        // A cycle woken by a sample that was rejected counts from the start of polling.
        let release_ns = match wakeup.plan {
            Some(plan) if wakeup.on_sample => plan.release_of_sample(
                newest.filter(|_| newest != newest_before).unwrap_or(plan.poll_from_ns),
                wakeup.at_ns,
            ),
            _ => wakeup.backstop_ns,
        };
        if let Some(lock) = self.phase.as_mut() {
            self.schedule.shift(lock.observe(wakeup.backstop_ns, newest));
        }
        if let Some(due) = self.due.as_mut() {
            due.observe(newest);
        }
        let skipped = self.schedule.advance(done_ns);
        // The next slot opens when this one has ended and its cycle is done.
        self.opened_ns = done_ns.max(wakeup.backstop_ns);
        Released { release_ns, skipped }
    }
}

/// Waits for the slot's cycle as `plan` says. With a driver that notifies, asleep until its
/// notification of the slot's sample or the backstop. Otherwise: sleeps to the start of
/// polling, polls for the slot's IR sample until its end, then looks again at every recheck,
/// else sleeps to the backstop. Returns whether a sample woke it.
fn wait_for_sample(clock: &impl Clock, ports: &mut impl Ports, plan: &WakePlan) -> bool {
    if plan.polls() {
        if let Some(woken) = wait_notified(ports, plan) {
            return woken;
        }
        clock.sleep_until_ns(plan.poll_from_ns);
        if clock.spin_until_ns(plan.poll_until_ns, &mut || has_slots_sample(ports, plan)) {
            return true;
        }
        let mut looked = plan.poll_until_ns;
        while let Some(next) = plan.recheck_after(looked) {
            clock.sleep_until_ns(next);
            if has_slots_sample(ports, plan) {
                return true;
            }
            looked = clock.now_ns();
        }
    }
    clock.sleep_until_ns(plan.backstop_ns);
    false
}

/// Sleeps until the driver's notification of the slot's sample (a late one of the slot before
/// wakes it too, and it sleeps again) or the backstop. `None` when the driver does not notify.
fn wait_notified(ports: &mut impl Ports, plan: &WakePlan) -> Option<bool> {
    loop {
        if has_slots_sample(ports, plan) {
            return Some(true);
        }
        if !ports.wait_ir_until_ns(plan.backstop_ns)? {
            return Some(false);
        }
    }
}

/// Whether the slot's IR sample is waiting. An error wakes the cycle, whose receive reports
/// and counts it.
fn has_slots_sample(ports: &mut impl Ports, plan: &WakePlan) -> bool {
    ports.pending_ir_ns().map_or(true, |t| t.is_some_and(|t| plan.is_this_slots(t)))
}
