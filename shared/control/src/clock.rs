//! The loop's source of time: the real clock in the daemon, a simulated one in simulations and
//! tests.

/// The loop's source of time.
pub trait Clock {
    /// CLOCK_MONOTONIC nanoseconds.
    fn now_ns(&self) -> u64;
    /// Blocks until the absolute time `deadline_ns`.
    fn sleep_until_ns(&self, deadline_ns: u64);
    /// Busy-waits until `ready()` or the absolute time `deadline_ns`, whichever comes first;
    /// returns whether `ready()` was. `ready()` is asked at least once, even at the deadline.
    /// (Wake-on-sample: a poll of the subscriber costs about a microsecond, a wake-up from a
    /// sleep tens on a VM; see [`crate::wake`].)
    fn spin_until_ns(&self, deadline_ns: u64, ready: &mut dyn FnMut() -> bool) -> bool {
        loop {
            if ready() {
                return true;
            }
            if self.now_ns() >= deadline_ns {
                return false;
            }
            std::hint::spin_loop();
        }
    }
}

/// The real clock: CLOCK_MONOTONIC and `clock_nanosleep(TIMER_ABSTIME)`.
#[derive(Debug, Clone, Copy, Default)]
pub struct MonotonicClock;

impl Clock for MonotonicClock {
    fn now_ns(&self) -> u64 {
        detour_rt::monotonic_now_ns()
    }

    fn sleep_until_ns(&self, deadline_ns: u64) {
        if let Err(e) = detour_rt::sleep_until_ns(deadline_ns) {
            tracing::error!(error = %e, "clock_nanosleep failed");
        }
    }
}
