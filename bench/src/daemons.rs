//! Figures 4 and 5: the real `detourd` as a child process, driven by a light driver in this
//! process: end-to-end sensor-to-actuator latency, and CPU and memory as the work grows.

use std::process::Stdio;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Duration;

use detour_interface::ipc::Channel;
use detour_interface::messages::{DaemonStatus, Goal, IrSample, PoseSample, WheelCommand};
use detour_link::{Link, Notifier, Publisher, Subscriber};
use detour_rt::child::Reaped;
use detour_rt::{monotonic_now_ns, sleep_until_ns};
use serde::Serialize;

use super::stats::Distribution;
use detourd::record_writer::THREAD_NAME;

use super::{Figure, Sandbox, machine, sibling};

/// A `detourd` child at a given rate, on its own namespace; stopped and reaped when dropped.
struct Daemon {
    process: Reaped,
}

impl Daemon {
    fn start(sandbox: &Sandbox, namespace: &str, rate_hz: f64) -> Daemon {
        Self::start_with(sandbox, namespace, &format!("[loop]\nrate_hz = {rate_hz}\nstatus_rate_hz = 10.0\n"))
    }

    /// A daemon with the configuration file `toml`.
    fn start_with(sandbox: &Sandbox, namespace: &str, toml: &str) -> Daemon {
        let config = sandbox.root.join(format!("{namespace}.toml"));
        std::fs::write(&config, toml).expect("config written");
        let mut command = sibling(sandbox, "detourd");
        command.arg("--namespace").arg(namespace).arg("--config").arg(&config);
        command.stdout(Stdio::null()).stderr(Stdio::null());
        let process =
            Reaped::spawn(&mut command).expect("detourd starts (build it with cargo build --release)");
        Daemon { process }
    }

    /// CPU time of all its threads so far, ns (the scheduler's own accounting, from
    /// `/proc/<pid>/task/*/schedstat`, which resolves nanoseconds where `stat` has 10 ms ticks).
    fn cpu_ns(&self) -> u64 {
        self.threads_cpu_ns(|_| true)
    }

    /// CPU time so far of its threads named `name`, ns.
    fn thread_cpu_ns(&self, name: &str) -> u64 {
        self.threads_cpu_ns(|task| std::fs::read_to_string(task.join("comm")).is_ok_and(|c| c.trim() == name))
    }

    fn threads_cpu_ns(&self, counted: impl Fn(&std::path::Path) -> bool) -> u64 {
        let tasks = std::fs::read_dir(format!("/proc/{}/task", self.process.id()));
        tasks
            .into_iter()
            .flatten()
            .flatten()
            .map(|task| task.path())
            .filter(|task| counted(task))
            .filter_map(|task| std::fs::read_to_string(task.join("schedstat")).ok())
            .filter_map(|line| line.split_whitespace().next().and_then(|ns| ns.parse::<u64>().ok()))
            .sum()
    }

    /// Resident set size, bytes.
    fn rss_bytes(&self) -> u64 {
        let status =
            std::fs::read_to_string(format!("/proc/{}/status", self.process.id())).unwrap_or_default();
        status
            .lines()
            .find(|l| l.starts_with("VmRSS:"))
            .and_then(|l| l.split_whitespace().nth(1))
            .and_then(|kb| kb.parse::<u64>().ok())
            .map_or(0, |kb| kb * 1024)
    }
}

/// The driver side of one namespace.
struct Driver {
    ir: Publisher<IrSample>,
    /// Notifies the IR channel's event after each sample, when the driver is a notifying one.
    ir_notifier: Option<Notifier>,
    pose: Publisher<PoseSample>,
    goal: Publisher<Goal>,
    commands: Subscriber<WheelCommand>,
    status: Subscriber<DaemonStatus>,
    seq: u64,
    _link: Link,
}

impl Driver {
    fn attach(sandbox: &Sandbox, namespace: &str, notifies: bool) -> Driver {
        let link = Link::attach(&sandbox.ipc(), namespace, "bench-driver").expect("driver attaches");
        Driver {
            ir: link.publisher().expect("ir"),
            ir_notifier: notifies.then(|| link.channel_notifier(Channel::Ir).expect("ir event")),
            pose: link.publisher().expect("pose"),
            goal: link.publisher().expect("goal"),
            commands: link.subscriber().expect("wheel_cmd"),
            status: link.subscriber().expect("status"),
            seq: 0,
            _link: link,
        }
    }

    /// A driver restart: sequence numbers start again from 1.
    fn restart(&mut self) {
        self.seq = 0;
    }

    fn publish(&mut self) -> (u64, u64) {
        self.seq += 1;
        let t = monotonic_now_ns();
        let _ = self.ir.send(IrSample {
            seq: self.seq,
            timestamp_ns: t,
            raw: [76, 76, 900, 76, 76, 76],
            reserved: 0,
        });
        if let Some(notifier) = &self.ir_notifier {
            notifier.notify();
        }
        let _ = self.pose.send(PoseSample { seq: self.seq, timestamp_ns: t, x: 0.0, y: 0.0, theta: 0.0 });
        if self.seq == 1 || self.seq.is_multiple_of(100) {
            let _ = self.goal.send(Goal { seq: self.seq, timestamp_ns: t, x: 50.0, y: 50.0 });
        }
        (self.seq, t)
    }

    /// Publishes until the daemon answers with commands computed from our samples.
    fn wait_for_daemon(&mut self, namespace: &str) {
        // (A stop during these 10 s is honoured by the measurement loop that follows.)
        let deadline = monotonic_now_ns() + 10_000_000_000;
        while monotonic_now_ns() < deadline {
            self.publish();
            std::thread::sleep(Duration::from_millis(5));
            if self.commands.latest().ok().flatten().is_some_and(|c| c.ir_seq > 0) {
                return;
            }
        }
        panic!("detourd on {namespace} did not start commanding within 10 s");
    }

    fn latest_status(&self) -> Option<DaemonStatus> {
        self.status.latest().ok().flatten()
    }

    /// Waits for the daemon's first status without publishing anything.
    fn wait_for_status(&self, namespace: &str) {
        let deadline = monotonic_now_ns() + 10_000_000_000;
        while monotonic_now_ns() < deadline {
            if self.latest_status().is_some() {
                return;
            }
            std::thread::sleep(Duration::from_millis(5));
        }
        panic!("detourd on {namespace} published no status within 10 s");
    }
}

/// How the loop meets the samples in one end-to-end run.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Sync {
    /// `phase_lock = "off"`, the driver slightly slower than the loop: its samples arrive at
    /// every phase of the period once, as an unsynchronised sensor's would (`phase_lock = "off"`).
    Free,
    /// `phase_lock = "sensor"`, the driver at the loop's rate on a phase of its own.
    Locked,
    /// `phase_lock = "wake"`: the loop polls for each sample from just before it is due.
    Wake,
    /// `phase_lock = "wake"` with a driver that notifies: the loop sleeps until each sample.
    Notified,
}

impl Sync {
    fn config_value(self) -> &'static str {
        match self {
            Sync::Free => "off",
            Sync::Locked => "sensor",
            Sync::Wake | Sync::Notified => "wake",
        }
    }

    fn label(self) -> &'static str {
        match self {
            Sync::Free => "free",
            Sync::Locked => "phase-locked",
            Sync::Wake => "wake-on-sample",
            Sync::Notified => "wake-on-sample, notifying driver",
        }
    }
}

/// A latency at or below this, 50 samples in a row, counts as locked (convergence time).
const LOCKED_BELOW_NS: u64 = 200_000;
const LOCKED_RUN: usize = 50;
/// The driver wakes this long before each sample and spins to its instant, so that its
/// timestamps keep to the schedule within a microsecond or two, not the timer's jitter.
const PUBLISH_GUARD_NS: u64 = 100_000;
/// After a sample the driver spins on `wheel_cmd` for at most this long (or half a period),
/// then looks every [`SLEEP_POLL_NS`], sleeping between: it never holds its core for long,
/// so SCHED_FIFO does not throttle it and SCHED_OTHER does not deschedule it for spinning.
const SPIN_NS: u64 = 300_000;
const SLEEP_POLL_NS: u64 = 50_000;

/// What the driver has sent and what came back.
#[derive(Default)]
struct Answers {
    sent: std::collections::VecDeque<(u64, u64)>,
    /// (sample timestamp, latency) of every sample a command answered.
    answered: Vec<(u64, u64)>,
    last_seen: u64,
}

impl Answers {
    /// Takes the newest command; returns whether it answers the newest sample sent.
    fn poll(&mut self, driver: &Driver) -> bool {
        if let Ok(Some(c)) = driver.commands.latest()
            && c.ir_seq != self.last_seen
        {
            let received = monotonic_now_ns();
            self.last_seen = c.ir_seq;
            while self.sent.front().is_some_and(|(seq, _)| *seq < c.ir_seq) {
                self.sent.pop_front();
            }
            if self.sent.front().is_some_and(|(seq, t)| *seq == c.ir_seq && *t == c.ir_timestamp_ns) {
                self.answered.push((c.ir_timestamp_ns, received - c.ir_timestamp_ns));
                self.sent.pop_front();
            }
        }
        self.sent.is_empty()
    }
}

/// The driver's loop for `seconds`: publishes every `publish_period` from `first` (sleeping
/// to just before each instant, spinning to it), then waits for the answer — spinning up to
/// [`SPIN_NS`], then polling every [`SLEEP_POLL_NS`] until just before the next sample — and
/// returns (timestamp, latency) of every sample a command answered.
fn drive(
    driver: &mut Driver,
    first: u64,
    publish_period: u64,
    seconds: f64,
    stop: &AtomicBool,
) -> Vec<(u64, u64)> {
    let mut answers = Answers::default();
    let (end, mut next) = (first + (seconds * 1e9) as u64, first);
    while next < end && !stop.load(Ordering::Relaxed) {
        let _ = sleep_until_ns(next.saturating_sub(PUBLISH_GUARD_NS));
        while monotonic_now_ns() < next {
            std::hint::spin_loop();
        }
        answers.sent.push_back(driver.publish());
        let spin_until = next + SPIN_NS.min(publish_period / 2);
        next += publish_period;
        let mut done = answers.poll(driver);
        while !done && monotonic_now_ns() < spin_until {
            std::hint::spin_loop();
            done = answers.poll(driver);
        }
        while !done {
            let at = monotonic_now_ns() + SLEEP_POLL_NS;
            if at + PUBLISH_GUARD_NS >= next {
                break;
            }
            let _ = sleep_until_ns(at);
            done = answers.poll(driver);
        }
    }
    answers.answered
}

/// From `start` to the first of `LOCKED_RUN` latencies in a row at most `LOCKED_BELOW_NS`,
/// and the latencies from then on; without such a run (a host too loaded for it), the
/// latencies from `settled` on.
fn converge(answered: &[(u64, u64)], start: u64, settled: u64) -> (Option<u64>, Vec<u64>) {
    let at =
        answered.windows(LOCKED_RUN).position(|w| w.iter().all(|(_, latency)| *latency <= LOCKED_BELOW_NS));
    let from = at.unwrap_or_else(|| answered.partition_point(|(t, _)| *t < settled));
    (at.map(|i| answered[i].0 - start), answered[from..].iter().map(|(_, l)| *l).collect())
}

/// Where the daemon and the driver run: with two CPUs or more, each on its own (the daemon
/// on the last, the driver on the first), so neither waits for the other's core.
fn placement() -> Option<(usize, usize)> {
    let cpus = detour_rt::usable_cpus().ok()?;
    (cpus.len() >= 2).then(|| (cpus[cpus.len() - 1], cpus[0]))
}

/// Runs `f` on a thread of its own at the daemon's policy (SCHED_FIFO 80 or SCHED_OTHER),
/// pinned to `cpu`: the driver of a real robot would be set up so too.
fn on_driver_thread<R: Send>(fifo: bool, cpu: Option<usize>, f: impl FnOnce() -> R + Send) -> R {
    std::thread::scope(|scope| {
        scope
            .spawn(|| {
                if let Some(cpu) = cpu
                    && let Err(e) = detour_rt::set_cpu_affinity(&[cpu])
                {
                    eprintln!("bench: cannot pin the driver to CPU {cpu}: {e}");
                }
                if fifo && let Err(e) = detour_rt::set_scheduling(detour_rt::SchedulingPolicy::Fifo(80)) {
                    eprintln!("bench: the driver stays at SCHED_OTHER: {e}");
                }
                f()
            })
            .join()
            .expect("the driver thread does not panic")
    })
}

/// Beside a free end-to-end figure: the period, and the median against half of it (what a
/// sample waits on average for a loop that is not phase-locked).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct FreeExtra {
    pub period_ms: f64,
    pub p50_over_half_period: f64,
    pub load_average_1min: Option<f64>,
}

/// Beside a locked or woken end-to-end figure: how fast the loop converged, and the daemon's
/// own account of the run.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct LockedExtra {
    pub period_ms: f64,
    pub convergence_after_start_ms: Option<f64>,
    pub convergence_after_restart_ms: Option<f64>,
    pub locked_means: String,
    pub latencies_from: &'static str,
    pub daemon_cycles: u64,
    pub daemon_uptime_s: f64,
    pub daemon_rate_error_percent: Option<f64>,
    pub daemon_deadline_misses: u64,
    pub daemon_missed_releases: u64,
    pub load_average_1min: Option<f64>,
}

/// Figure 4: from an IR sample's timestamp to the moment the driver holds the first command
/// computed from it. Free: the whole run. Locked and wake: after the loop converged; the
/// driver then stops for 200 ms and restarts half a period later in phase, and the
/// convergence after its start and after its restart are reported.
pub fn end_to_end(
    sandbox: &Sandbox,
    rate_hz: f64,
    sync: Sync,
    fifo: bool,
    plan: &super::Plan,
    stop: &AtomicBool,
) -> Figure {
    let seconds = plan.e2e_seconds;
    let policy = if fifo { "SCHED_FIFO 80" } else { "SCHED_OTHER" };
    let namespace =
        format!("e2e-{}-{sync:?}-{}", rate_hz as u64, if fifo { "fifo" } else { "other" }).to_lowercase();
    let placement = placement();
    let mut realtime = String::from("[realtime]\n");
    if fifo {
        realtime += "policy = \"fifo\"\npriority = 80\n";
    }
    if let Some((daemon_cpu, _)) = placement {
        realtime += &format!("cpu_affinity = [{daemon_cpu}]\n");
    }
    let _daemon = Daemon::start_with(
        sandbox,
        &namespace,
        &format!(
            "[loop]\nrate_hz = {rate_hz}\nstatus_rate_hz = 10.0\nphase_lock = \"{}\"\n{realtime}",
            sync.config_value()
        ),
    );
    let period = (1e9 / rate_hz) as u64;
    let name = format!("sensor to actuator, {rate_hz} Hz, {policy}, {}", sync.label());
    let pinned = match placement {
        Some((d, c)) => format!("daemon on CPU {d}, driver on CPU {c}"),
        None => "not pinned (one CPU)".to_owned(),
    };
    let run = E2eRun { name, pinned, rate_hz, period, seconds, load: machine::load_average() };
    on_driver_thread(fifo, placement.map(|p| p.1), || {
        let mut driver = Driver::attach(sandbox, &namespace, sync == Sync::Notified);
        driver.wait_for_daemon(&namespace);
        match sync {
            Sync::Free => run.free(&mut driver, stop),
            _ => run.locked(&mut driver, sync, plan, stop),
        }
    })
}

/// What one end-to-end figure measures and reports beside its values.
struct E2eRun {
    name: String,
    pinned: String,
    rate_hz: f64,
    period: u64,
    seconds: f64,
    load: Option<f64>,
}

impl E2eRun {
    /// Free: IR drifting once through the loop's phase over the whole run.
    fn free(self, driver: &mut Driver, stop: &AtomicBool) -> Figure {
        let cycles = (self.rate_hz * self.seconds).max(1.0);
        let publish_period = (self.period as f64 * (1.0 + 1.0 / cycles)) as u64;
        let answered = drive(driver, monotonic_now_ns(), publish_period, self.seconds, stop);
        let value = Distribution::from_u64(answered.into_iter().map(|(_, l)| l));
        let extra = FreeExtra {
            period_ms: 1e3 / self.rate_hz,
            p50_over_half_period: value.p50_ns / (self.period as f64 / 2.0),
            load_average_1min: self.load,
        };
        let method = format!(
            "phase_lock = \"off\"; IR drifting once through the loop's phase; driver at the daemon's policy, {}",
            self.pinned
        );
        Figure::new("e2e", self.name, method, value).with_extra(extra)
    }

    /// Locked and wake: latencies once the loop converged, and how long it took to converge
    /// after the driver's start and after its restart half a period later in phase.
    fn locked(self, driver: &mut Driver, sync: Sync, plan: &super::Plan, stop: &AtomicBool) -> Figure {
        // Long enough for the lock to converge from any phase (it slews 1 % of a period per cycle).
        let settle = plan.e2e_settle_seconds + 200.0 / self.rate_hz;
        let start = monotonic_now_ns();
        let first = drive(driver, start, self.period, settle + self.seconds, stop);
        let settle_ns = (settle * 1e9) as u64;
        let (start_convergence, latencies) = converge(&first, start, start + settle_ns);
        // The driver stops, and restarts from sequence 1 half a period later in phase.
        std::thread::sleep(Duration::from_millis(200));
        driver.restart();
        let restart = monotonic_now_ns() + self.period / 2;
        let second = drive(driver, restart, self.period, settle, stop);
        let (restart_convergence, _) = converge(&second, restart, restart + settle_ns);
        let ms = |ns: Option<u64>| ns.map(|ns| ns as f64 / 1e6);
        let value = Distribution::from_u64(latencies);
        let status = driver.latest_status().unwrap_or_default();
        let extra = LockedExtra {
            period_ms: 1e3 / self.rate_hz,
            convergence_after_start_ms: ms(start_convergence),
            convergence_after_restart_ms: ms(restart_convergence),
            locked_means: format!("{LOCKED_RUN} latencies in a row at most {} us", LOCKED_BELOW_NS / 1000),
            latencies_from: if start_convergence.is_some() {
                "convergence"
            } else {
                "settle time (never converged)"
            },
            daemon_cycles: status.cycles,
            daemon_uptime_s: status.uptime_ns as f64 / 1e9,
            daemon_rate_error_percent: rate_error_percent(&status),
            daemon_deadline_misses: status.deadline_misses,
            daemon_missed_releases: status.missed_releases,
            load_average_1min: self.load,
        };
        let method = format!(
            "phase_lock = \"{}\" (other [loop] settings at their defaults); driver at the loop's rate and the daemon's policy, {}; latencies once converged",
            sync.config_value(),
            self.pinned
        );
        Figure::new("e2e", self.name, method, value).with_extra(extra)
    }
}

/// How far the daemon's measured rate (cycles over uptime) is from its nominal one, percent.
fn rate_error_percent(status: &DaemonStatus) -> Option<f64> {
    (status.uptime_ns > 0 && status.cycles > 1).then(|| {
        let measured = (status.cycles - 1) as f64 / (status.uptime_ns as f64 / 1e9);
        (measured * status.period_ns as f64 / 1e9 - 1.0) * 100.0
    })
}

/// What drives the daemons of a cost row.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Feed {
    /// No driver: the daemon runs its loop on no inputs, and waits for goals.
    Idle,
    /// IR and pose at min(rate, 100 Hz), no notification: the loop polls for each sample.
    Polled,
    /// The same, notifying the IR channel's event after each sample: the loop sleeps until it.
    Notifying,
}

/// One point of figure 5, a row of the cost table.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Cost {
    pub rate_hz: f64,
    pub daemons: usize,
    pub feed: Feed,
    pub cpu_ns_per_cycle: f64,
    /// CPU time of all the daemons over the wall-clock time, percent of one CPU.
    pub cpu_percent_total: f64,
    pub rss_bytes_per_daemon: u64,
    pub deadline_misses: u64,
    pub cycles: u64,
}

/// Publishes from each of `drivers` at min(rate, 100 Hz), like a robot's sensors, for
/// `seconds`, then waits for one more status message; returns the time it took, ns.
fn feed_for(drivers: &mut [Driver], rate_hz: f64, seconds: f64, stop: &AtomicBool) -> f64 {
    let (start, period) = (monotonic_now_ns(), (1e9 / rate_hz.min(100.0)) as u64);
    let mut next = start;
    while monotonic_now_ns() - start < (seconds * 1e9) as u64 && !stop.load(Ordering::Relaxed) {
        next += period;
        let _ = sleep_until_ns(next);
        for d in drivers.iter_mut() {
            d.publish();
            let _ = d.commands.latest();
        }
    }
    std::thread::sleep(Duration::from_millis(150));
    (monotonic_now_ns() - start) as f64
}

/// CPU time per cycle and resident memory of `daemons` daemons at `rate_hz`, each fed as
/// `feed` says: at min(rate, 100 Hz) like a robot's sensors, or not at all.
pub fn cost(
    sandbox: &Sandbox,
    rate_hz: f64,
    daemons: usize,
    feed: Feed,
    seconds: f64,
    stop: &AtomicBool,
) -> Cost {
    let names: Vec<String> = (0..daemons)
        .map(|i| format!("cost-{}-{daemons}-{feed:?}-{i}", rate_hz as u64).to_lowercase())
        .collect();
    let running: Vec<Daemon> = names.iter().map(|n| Daemon::start(sandbox, n, rate_hz)).collect();
    let mut drivers: Vec<Driver> =
        names.iter().map(|n| Driver::attach(sandbox, n, feed == Feed::Notifying)).collect();
    for (driver, name) in drivers.iter_mut().zip(&names) {
        match feed {
            Feed::Idle => driver.wait_for_status(name),
            _ => driver.wait_for_daemon(name),
        }
    }
    let cpu_before: Vec<u64> = running.iter().map(Daemon::cpu_ns).collect();
    let status_before: Vec<Option<DaemonStatus>> = drivers.iter().map(Driver::latest_status).collect();
    let fed = if feed == Feed::Idle { &mut [][..] } else { &mut drivers[..] };
    let elapsed = feed_for(fed, rate_hz, seconds, stop);
    let mut total = (0u64, 0u64, 0u64, 0u64); // cpu, cycles, rss, misses
    for (i, daemon) in running.iter().enumerate() {
        let after = drivers[i].latest_status().unwrap_or_default();
        let before = status_before[i].unwrap_or_default();
        total.0 += daemon.cpu_ns() - cpu_before[i];
        total.1 += after.cycles.saturating_sub(before.cycles);
        total.2 += daemon.rss_bytes();
        total.3 += after.deadline_misses.saturating_sub(before.deadline_misses);
    }
    Cost {
        rate_hz,
        daemons,
        feed,
        cpu_ns_per_cycle: total.0 as f64 / total.1.max(1) as f64,
        cpu_percent_total: total.0 as f64 / elapsed * 100.0,
        rss_bytes_per_daemon: total.2 / daemons as u64,
        deadline_misses: total.3,
        cycles: total.1,
    }
}

/// One row of the record's cost: the real daemon at `rate_hz`, recording (its default), fed at
/// min(rate, 100 Hz).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct RecordCost {
    pub rate_hz: f64,
    /// CPU time of the record's writer thread over the wall-clock time, percent of one CPU.
    pub writer_cpu_percent: f64,
    /// CPU time of all the daemon's threads per cycle, ns.
    pub cpu_ns_per_cycle: f64,
    /// The size of the record it wrote, per hour of running.
    pub bytes_per_hour: f64,
    /// Record items it dropped (the status's `record_dropped`).
    pub items_dropped: u64,
}

/// The record's cost in the real daemon at `rate_hz` over `seconds`.
pub fn record_cost(sandbox: &Sandbox, rate_hz: f64, seconds: f64, stop: &AtomicBool) -> RecordCost {
    let name = format!("record-{}", rate_hz as u64);
    let daemon = Daemon::start(sandbox, &name, rate_hz);
    let mut driver = Driver::attach(sandbox, &name, false);
    driver.wait_for_daemon(&name);
    let (cpu_before, writer_before) = (daemon.cpu_ns(), daemon.thread_cpu_ns(THREAD_NAME));
    let status_before = driver.latest_status();
    let elapsed = feed_for(std::slice::from_mut(&mut driver), rate_hz, seconds, stop);
    let writer_ns = daemon.thread_cpu_ns(THREAD_NAME) - writer_before;
    let cpu_ns = daemon.cpu_ns() - cpu_before;
    let status = driver.latest_status().unwrap_or_default();
    let cycles = status.cycles.saturating_sub(status_before.unwrap_or_default().cycles);
    let pid = daemon.process.id();
    let _ = daemon.process.stop();
    // The record covers the daemon's whole run, start-up included: its uptime.
    let bytes = record_bytes(&sandbox.record_dir(), pid);
    RecordCost {
        rate_hz,
        writer_cpu_percent: writer_ns as f64 / elapsed * 100.0,
        cpu_ns_per_cycle: cpu_ns as f64 / cycles.max(1) as f64,
        bytes_per_hour: bytes as f64 / (status.uptime_ns.max(1) as f64 / 1e9) * 3600.0,
        items_dropped: status.record_dropped,
    }
}

/// The size of the segments the daemon `pid` wrote into `dir` (named `detour-<ms>-<pid>-<n>.mcap`).
fn record_bytes(dir: &std::path::Path, pid: u32) -> u64 {
    let ours = format!("-{pid}-");
    let entries = std::fs::read_dir(dir).into_iter().flatten().flatten();
    entries
        .filter(|e| e.file_name().to_string_lossy().contains(&ours))
        .filter_map(|e| e.metadata().ok())
        .map(|m| m.len())
        .sum()
}
