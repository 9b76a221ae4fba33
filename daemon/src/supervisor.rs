//! systemd integration: the `sd_notify` protocol, from a thread of its own.
//!
//! The loop only stores its progress into a [`Heartbeat`] (atomics, no I/O, no allocation).
//! The supervisor thread reads it and talks to systemd: `READY=1` once the first cycle has run,
//! `WATCHDOG=1` every half `WATCHDOG_USEC` but only if the loop completed cycles since the last
//! ping (a hung loop stops the pings, and systemd restarts the service), and `STATUS=` with the
//! mode and deadline misses. Without `NOTIFY_SOCKET` nothing is started.

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicU32, AtomicU64, Ordering};
use std::thread::JoinHandle;
use std::time::Duration;

use detour_interface::mode::Mode;
use sd_notify::NotifyState;

use detour_control::control_loop::ControlLoop;

/// The loop's progress, shared with the supervisor.
#[derive(Debug, Default)]
pub struct Heartbeat {
    cycles: AtomicU64,
    mode: AtomicU32,
    deadline_misses: AtomicU64,
}

impl Heartbeat {
    /// Called by the loop after every cycle.
    pub fn beat(&self, control: &ControlLoop) {
        self.mode.store(control.mode() as u32, Ordering::Relaxed);
        self.deadline_misses.store(control.monitor().deadline_misses, Ordering::Relaxed);
        self.cycles.store(control.monitor().cycles, Ordering::Release);
    }

    fn status(&self) -> String {
        let mode = Mode::from_wire(self.mode.load(Ordering::Relaxed)).unwrap_or_default();
        format!(
            "mode {}; {} deadline misses in {} cycles",
            mode.name(),
            self.deadline_misses.load(Ordering::Relaxed),
            self.cycles.load(Ordering::Relaxed)
        )
    }
}

/// The supervisor thread; stopped (and joined) by [`Supervisor::stop`].
pub struct Supervisor {
    stop: Arc<AtomicBool>,
    thread: Option<JoinHandle<()>>,
}

/// How often the supervisor looks at the heartbeat when systemd asks for no watchdog.
const STATUS_INTERVAL: Duration = Duration::from_secs(1);

impl Supervisor {
    /// Starts the thread if the daemon runs under a service manager (`NOTIFY_SOCKET` is set).
    pub fn start(heartbeat: Arc<Heartbeat>) -> Supervisor {
        let stop = Arc::new(AtomicBool::new(false));
        let thread = std::env::var_os("NOTIFY_SOCKET").map(|_| {
            let stop = Arc::clone(&stop);
            let watchdog = sd_notify::watchdog_enabled();
            std::thread::Builder::new()
                .name("sd-notify".into())
                .spawn(move || supervise(&heartbeat, &stop, watchdog))
                .expect("the supervisor thread starts")
        });
        Supervisor { stop, thread }
    }

    /// Stops the thread and tells systemd the service is stopping.
    pub fn stop(mut self) {
        self.stop.store(true, Ordering::Relaxed);
        if let Some(thread) = self.thread.take() {
            let _ = thread.join();
            send(&[NotifyState::Stopping]);
        }
    }
}

fn supervise(heartbeat: &Heartbeat, stop: &AtomicBool, watchdog: Option<Duration>) {
    let mut pacer = Pacer::new(watchdog);
    while !stop.load(Ordering::Relaxed) {
        std::thread::sleep(pacer.tick);
        let status = || heartbeat.status();
        match pacer.observe(heartbeat.cycles.load(Ordering::Acquire)) {
            Notice::Nothing => {}
            Notice::Ready => send(&[NotifyState::Ready, NotifyState::Status(&status())]),
            Notice::Watchdog => send(&[NotifyState::Watchdog, NotifyState::Status(&status())]),
            Notice::Status => send(&[NotifyState::Status(&status())]),
            Notice::WithholdWatchdog => {
                tracing::error!("the control loop made no progress: withholding the watchdog ping")
            }
        }
    }
}

/// What the supervisor tells systemd after one tick.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Notice {
    Nothing,
    /// The first cycle has run: `READY=1`.
    Ready,
    /// Cycles progressed during the interval: `WATCHDOG=1`.
    Watchdog,
    /// No cycle completed during the interval: no ping, so systemd's watchdog fires.
    WithholdWatchdog,
    /// Without a watchdog: just the periodic `STATUS=`.
    Status,
}

/// The supervisor's decisions, from the loop's cycle count alone, one tick at a time.
#[derive(Debug)]
struct Pacer {
    tick: Duration,
    interval: Duration,
    watchdog: bool,
    ready: bool,
    last_cycles: u64,
    since_notice: Duration,
}

impl Pacer {
    /// Pings every half `watchdog` timeout (systemd's advice), or sends the status every
    /// [`STATUS_INTERVAL`] without one; looks at the heartbeat every 10 ms at most.
    fn new(watchdog: Option<Duration>) -> Self {
        let interval = watchdog.map_or(STATUS_INTERVAL, |timeout| timeout / 2);
        Self {
            tick: interval.min(Duration::from_millis(10)),
            interval,
            watchdog: watchdog.is_some(),
            ready: false,
            last_cycles: 0,
            since_notice: Duration::ZERO,
        }
    }

    /// One tick later the loop has completed `cycles` cycles in all.
    fn observe(&mut self, cycles: u64) -> Notice {
        self.since_notice += self.tick;
        if !self.ready {
            if cycles == 0 {
                return Notice::Nothing;
            }
            (self.ready, self.last_cycles, self.since_notice) = (true, cycles, Duration::ZERO);
            return Notice::Ready;
        }
        if self.since_notice < self.interval {
            return Notice::Nothing;
        }
        self.since_notice = Duration::ZERO;
        let progressed = cycles > std::mem::replace(&mut self.last_cycles, cycles);
        match (self.watchdog, progressed) {
            (true, true) => Notice::Watchdog,
            (true, false) => Notice::WithholdWatchdog,
            (false, _) => Notice::Status,
        }
    }
}

fn send(states: &[NotifyState]) {
    if let Err(e) = sd_notify::notify(states) {
        tracing::warn!(error = %e, "sd_notify failed");
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Feeds the pacer one cycle count per tick and returns its non-empty notices.
    fn notices(pacer: &mut Pacer, counts: impl IntoIterator<Item = u64>) -> Vec<Notice> {
        counts.into_iter().map(|c| pacer.observe(c)).filter(|n| *n != Notice::Nothing).collect()
    }

    #[test]
    fn ready_comes_after_the_first_cycle_and_pings_while_cycles_progress() {
        // WatchdogSec = 200 ms: a ping every 100 ms, ticks of 10 ms.
        let mut pacer = Pacer::new(Some(Duration::from_millis(200)));
        assert_eq!(notices(&mut pacer, [0, 0, 0]), []);
        assert_eq!(notices(&mut pacer, [1]), [Notice::Ready]);
        let running = (2..=31).map(|k| k * 10);
        assert_eq!(notices(&mut pacer, running), [Notice::Watchdog; 3]);
    }

    #[test]
    fn the_watchdog_ping_is_held_back_when_cycles_stop() {
        let mut pacer = Pacer::new(Some(Duration::from_millis(200)));
        assert_eq!(notices(&mut pacer, (1..=10).map(|k| k * 10)), [Notice::Ready]);
        // The loop hangs at 100 cycles: every later interval withholds the ping.
        assert_eq!(
            notices(&mut pacer, std::iter::repeat_n(100, 30)),
            [Notice::Watchdog, Notice::WithholdWatchdog, Notice::WithholdWatchdog]
        );
        // It recovers: pings resume.
        assert_eq!(notices(&mut pacer, (11..=20).map(|k| k * 10)), [Notice::Watchdog]);
    }

    #[test]
    fn without_a_watchdog_only_the_status_is_sent() {
        let mut pacer = Pacer::new(None);
        assert_eq!(pacer.tick, Duration::from_millis(10));
        assert_eq!(notices(&mut pacer, [1]), [Notice::Ready]);
        assert_eq!(notices(&mut pacer, std::iter::repeat_n(1, 100)), [Notice::Status]);
    }
}
