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

use detour_core::cycle::Mode;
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
    let interval = watchdog.map_or(STATUS_INTERVAL, |timeout| timeout / 2);
    let tick = interval.min(Duration::from_millis(10));
    let (mut ready, mut last_cycles, mut since_ping) = (false, 0, Duration::ZERO);
    while !stop.load(Ordering::Relaxed) {
        std::thread::sleep(tick);
        since_ping += tick;
        let cycles = heartbeat.cycles.load(Ordering::Acquire);
        if !ready && cycles > 0 {
            send(&[NotifyState::Ready, NotifyState::Status(&heartbeat.status())]);
            ready = true;
            last_cycles = cycles;
            since_ping = Duration::ZERO;
        }
        if !ready || since_ping < interval {
            continue;
        }
        since_ping = Duration::ZERO;
        let progressed = cycles > last_cycles;
        last_cycles = cycles;
        let status = heartbeat.status();
        match (watchdog.is_some(), progressed) {
            (true, true) => send(&[NotifyState::Watchdog, NotifyState::Status(&status)]),
            (true, false) => {
                tracing::error!("the control loop made no progress: withholding the watchdog ping")
            }
            (false, _) => send(&[NotifyState::Status(&status)]),
        }
    }
}

fn send(states: &[NotifyState]) {
    if let Err(e) = sd_notify::notify(states) {
        tracing::warn!(error = %e, "sd_notify failed");
    }
}
