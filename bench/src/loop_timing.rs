//! Figure 3: timing of the real daemon loop (`ControlLoop::run` with the monotonic clock and
//! absolute-time sleeps), against cyclictest at the same interval and priority, or, where
//! cyclictest is not installed, against the built-in bare sleep loop ([`super::sleep_loop`]).

use std::cell::RefCell;
use std::process::Command;
use std::sync::atomic::{AtomicBool, Ordering};

use detour_control::clock::Clock;
use detour_control::config::DaemonConfig;
use detour_control::control_loop::{ControlLoop, LoopSettings};
use detour_control::ports::{PortError, Ports};

use detour_interface::messages::{DaemonStatus, Goal, IrSample, PoseSample, WheelCommand};
use detour_rt::{SchedulingPolicy, monotonic_now_ns, set_scheduling, sleep_until_ns};
use nalgebra::Point2;
use serde::Serialize;

use super::stats::Distribution;
use super::{Figure, Ratio};

/// The monotonic clock, recording each release and the wake-up that followed it.
struct RecordingClock {
    wakes: RefCell<Vec<(u64, u64)>>,
}

impl Clock for RecordingClock {
    fn now_ns(&self) -> u64 {
        monotonic_now_ns()
    }
    fn sleep_until_ns(&self, deadline_ns: u64) {
        let _ = sleep_until_ns(deadline_ns);
        let wake = monotonic_now_ns();
        self.wakes.borrow_mut().push((deadline_ns, wake));
    }
}

/// Fresh, valid samples every cycle: the loop does its full work. Free: each stamped when
/// received. Locked: from a virtual driver at exactly the loop's period, on the phase half a
/// period away from the loop's first wake-up (the farthest the lock has to move), stamped
/// at its own instants.
pub struct FreshPorts {
    seq: u64,
    driver_period_ns: Option<u64>,
    grid_start_ns: Option<u64>,
    last_ns: u64,
}

impl FreshPorts {
    pub fn new(driver_period_ns: Option<u64>) -> Self {
        Self { seq: 0, driver_period_ns, grid_start_ns: None, last_ns: 0 }
    }

    /// The newest sample's timestamp at `now`.
    fn stamp(&mut self, now: u64) -> u64 {
        let Some(period) = self.driver_period_ns else { return now };
        let start = *self.grid_start_ns.get_or_insert(now - period / 2);
        start + (now - start) / period * period
    }
}

impl Ports for FreshPorts {
    fn receive_ir(&mut self, accept: &mut dyn FnMut(IrSample)) -> Result<(), PortError> {
        let t = self.stamp(monotonic_now_ns());
        if t != self.last_ns {
            (self.seq, self.last_ns) = (self.seq + 1, t);
            accept(IrSample {
                seq: self.seq,
                timestamp_ns: t,
                raw: [76, 76, 900, 2727, 76, 76],
                reserved: 0,
            });
        }
        Ok(())
    }
    fn pending_ir_ns(&mut self) -> Result<Option<u64>, PortError> {
        let t = self.stamp(monotonic_now_ns());
        Ok((t != self.last_ns).then_some(t))
    }
    fn receive_pose(&mut self, accept: &mut dyn FnMut(PoseSample)) -> Result<(), PortError> {
        accept(PoseSample { seq: self.seq, timestamp_ns: self.last_ns, x: 0.1, y: 0.2, theta: 0.3 });
        Ok(())
    }
    fn receive_goal(&mut self, _: &mut dyn FnMut(Goal)) -> Result<(), PortError> {
        Ok(())
    }
    fn publish_command(&mut self, c: &WheelCommand) -> Result<(), PortError> {
        std::hint::black_box(c);
        Ok(())
    }
    fn publish_status(&mut self, s: &DaemonStatus) -> Result<(), PortError> {
        std::hint::black_box(s);
        Ok(())
    }
}

/// Scheduling of one measurement.
#[derive(Debug, Clone, Copy)]
pub enum Policy {
    Normal,
    Fifo(u8),
}

impl Policy {
    fn name(self) -> String {
        match self {
            Policy::Normal => "SCHED_OTHER".into(),
            Policy::Fifo(p) => format!("SCHED_FIFO {p}"),
        }
    }
}

struct LoopRun {
    lateness: Distribution,
    period_error: Distribution,
    mean_rate_hz: f64,
    misses_per_million: f64,
}

/// Cycles left out of every figure: long enough for the lock to converge from half a period
/// off (verification, 50 cycles of slew at 1 % and the filter's tail).
const SETTLE_CYCLES: usize = 200;

fn run_loop(rate_hz: f64, cycles: u64, policy: Policy, locked: bool, stop: &AtomicBool) -> LoopRun {
    std::thread::scope(|scope| {
        scope
            .spawn(move || {
                let sched = match policy {
                    Policy::Normal => SchedulingPolicy::Normal,
                    Policy::Fifo(p) => SchedulingPolicy::Fifo(p),
                };
                let _ = set_scheduling(sched);
                // As detourd does with its default `[realtime] timer_slack_ns = 1`.
                let _ = detour_rt::set_timer_slack_ns(1);
                let lock = if locked { "sensor" } else { "off" };
                let config = DaemonConfig::parse(
                    &format!("[loop]\nrate_hz = {rate_hz}\nphase_lock = \"{lock}\"\n"),
                    "bench",
                )
                .expect("valid rate");
                let settings = LoopSettings::from_config(&config);
                let mut control = ControlLoop::new(
                    config.controller().expect("valid"),
                    settings,
                    Some(Point2::new(5.0, 5.0)),
                );
                let total = cycles + SETTLE_CYCLES as u64;
                let clock = RecordingClock { wakes: RefCell::new(Vec::with_capacity(total as usize + 2)) };
                let shutdown = AtomicBool::new(false);
                let mut ports = FreshPorts::new(locked.then_some(settings.period_ns));
                let mut misses_at_settle = 0;
                control.run(&clock, &mut ports, &shutdown, |c| {
                    if c.monitor().cycles == SETTLE_CYCLES as u64 {
                        misses_at_settle = c.monitor().deadline_misses;
                    }
                    if c.monitor().cycles >= total || stop.load(Ordering::Relaxed) {
                        shutdown.store(true, Ordering::Relaxed);
                    }
                });
                let wakes = clock.wakes.into_inner();
                let wakes = &wakes[SETTLE_CYCLES.min(wakes.len().saturating_sub(2))..];
                let period = settings.period_ns as f64;
                let lateness = Distribution::from_u64(wakes.iter().map(|(release, wake)| wake - release));
                let period_error = Distribution::from_samples(
                    wakes.windows(2).map(|w| ((w[1].1 - w[0].1) as f64 - period).abs()).collect(),
                );
                let span = (wakes[wakes.len() - 1].1 - wakes[0].1) as f64;
                let monitor = control.monitor();
                LoopRun {
                    lateness,
                    period_error,
                    mean_rate_hz: (wakes.len() - 1) as f64 * 1e9 / span,
                    misses_per_million: (monitor.deadline_misses - misses_at_settle) as f64 * 1e6
                        / monitor.cycles.saturating_sub(SETTLE_CYCLES as u64).max(1) as f64,
                }
            })
            .join()
    })
    .expect("the loop thread finishes")
}

/// Why cyclictest gave no histogram.
#[derive(Debug, thiserror::Error)]
enum CyclictestError {
    #[error("cannot run cyclictest: {0}; install it with `apt-get install rt-tests`")]
    Spawn(std::io::Error),
    #[error("cyclictest failed: {stderr}")]
    Failed { stderr: String },
}

/// cyclictest's latency histogram at the same interval and priority (1 µs buckets).
fn cyclictest(rate_hz: f64, cycles: u64, policy: Policy) -> Result<Distribution, CyclictestError> {
    let interval_us = (1e6 / rate_hz).round() as u64;
    let (policy, priority) = match policy {
        Policy::Normal => ("other", 0),
        Policy::Fifo(p) => ("fifo", p),
    };
    // --default-system: leave power management alone, as detourd does.
    let output = Command::new("cyclictest")
        .args(["--default-system", "-q", "-t", "1"])
        .arg(format!("-i{interval_us}"))
        .arg(format!("-l{cycles}"))
        .arg(format!("--policy={policy}"))
        .arg(format!("-p{priority}"))
        .arg("-h20000")
        .output()
        .map_err(CyclictestError::Spawn)?;
    if !output.status.success() {
        return Err(CyclictestError::Failed { stderr: String::from_utf8_lossy(&output.stderr).into_owned() });
    }
    let text = String::from_utf8_lossy(&output.stdout);
    let mut samples = Vec::new();
    let mut max_us = 0.0f64;
    for line in text.lines() {
        let mut fields = line.split_whitespace();
        match (fields.next(), fields.next()) {
            (Some(bucket), Some(count)) if !bucket.starts_with('#') => {
                if let (Ok(us), Ok(n)) = (bucket.parse::<f64>(), count.parse::<usize>()) {
                    samples.extend(std::iter::repeat_n(us * 1e3, n));
                }
            }
            _ if line.starts_with("# Max Latencies:") => {
                max_us = line.split(':').nth(1).and_then(|v| v.trim().parse().ok()).unwrap_or(0.0);
            }
            _ => {}
        }
    }
    // Overflows beyond the histogram range count at the maximum.
    let overflow = text
        .lines()
        .find(|l| l.starts_with("# Histogram Overflows:"))
        .and_then(|l| l.split(':').nth(1))
        .and_then(|v| v.trim().parse::<usize>().ok())
        .unwrap_or(0);
    samples.extend(std::iter::repeat_n(max_us * 1e3, overflow));
    Ok(Distribution::from_samples(samples))
}

/// The loop figure's baseline: cyclictest when installed, else the built-in sleep loop; a
/// cyclictest that fails falls back too, with the reason as the figure's note.
fn baseline(
    rate: f64,
    cycles: u64,
    policy: Policy,
    cyclictest_installed: bool,
) -> (&'static str, Distribution, Option<String>) {
    if !cyclictest_installed {
        return (super::sleep_loop::NAME, super::sleep_loop::measure(rate, cycles, policy), None);
    }
    match cyclictest(rate, cycles, policy) {
        Ok(latency) => ("cyclictest latency", latency, None),
        Err(e) => {
            (super::sleep_loop::NAME, super::sleep_loop::measure(rate, cycles, policy), Some(e.to_string()))
        }
    }
}

pub fn measure(
    rates_and_cycles: &[(f64, u64)],
    fifo_permitted: bool,
    cyclictest_installed: bool,
    stop: &AtomicBool,
) -> Vec<Figure> {
    let mut policies = vec![Policy::Normal];
    if fifo_permitted {
        policies.push(Policy::Fifo(80));
    }
    let mut figures = Vec::new();
    for &(rate, cycles) in rates_and_cycles {
        for &policy in &policies {
            if stop.load(Ordering::Relaxed) {
                return figures;
            }
            let baseline = baseline(rate, cycles, policy, cyclictest_installed);
            for locked in [false, true] {
                figures.extend(loop_figures(rate, cycles, policy, locked, &baseline, stop));
            }
        }
    }
    figures
}

/// Beside a loop figure: the rate it kept, and its deadline misses.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct LoopExtra {
    pub nominal_rate_hz: f64,
    pub mean_rate_hz: f64,
    pub rate_error_percent: f64,
    pub deadline_misses_per_million: f64,
}

/// The lateness and period-error figures of one configuration.
fn loop_figures(
    rate: f64,
    cycles: u64,
    policy: Policy,
    locked: bool,
    (baseline_name, baseline, note): &(&'static str, Distribution, Option<String>),
    stop: &AtomicBool,
) -> Vec<Figure> {
    let run = run_loop(rate, cycles, policy, locked, stop);
    let mode = if locked { "phase-locked" } else { "free" };
    let settings = format!("{rate} Hz, {}, {mode}, {cycles} cycles after {SETTLE_CYCLES}", policy.name());
    let extra = LoopExtra {
        nominal_rate_hz: rate,
        mean_rate_hz: run.mean_rate_hz,
        rate_error_percent: (run.mean_rate_hz - rate) / rate * 100.0,
        deadline_misses_per_million: run.misses_per_million,
    };
    let name = format!("{rate} Hz, {}, {mode}", policy.name());
    let mut lateness = Figure::new("loop", format!("release lateness, {name}"), &settings, run.lateness)
        .with_extra(extra)
        .with_baseline(baseline_name, baseline.clone(), Ratio::ValueOverBaseline);
    if let Some(note) = note {
        lateness = lateness.with_note(note.clone());
    }
    vec![lateness, Figure::new("period", format!("period error, {name}"), &settings, run.period_error)]
}
