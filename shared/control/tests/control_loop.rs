//! `ControlLoop::run` through its seams: a fake clock that the loop's sleeps and the cycles'
//! costs move, and scripted ports. Every behaviour here is decided by the loop, not by timing.

use std::sync::atomic::{AtomicBool, Ordering};

use detour_control::config::DaemonConfig;
use detour_control::control_loop::{ControlLoop, LoopEnd, LoopSettings};
use detour_control::memory_ports::MemoryPorts;
use detour_control::ports::PortError;
use detour_interface::messages::{Goal, IrSample, PoseSample, WheelCommand};
use detour_interface::mode::Mode;
use detour_testkit::fakes::{FakeClock, ScriptedPorts};
use nalgebra::Point2;

const PERIOD_NS: u64 = 10_000_000;
const MS: u64 = 1_000_000;

/// Publishes cycle `k`'s IR and pose samples, stamped now: a robot at rest with nothing in view.
fn publish_samples(k: u64, now_ns: u64, ports: &mut MemoryPorts) {
    let seq = k + 1;
    ports.ir.push(IrSample { seq, timestamp_ns: now_ns, raw: [0; 6], reserved: 0 });
    ports.pose.push(PoseSample { seq, timestamp_ns: now_ns, x: 0.0, y: 0.0, theta: 0.0 });
}

fn control_loop(config: &str, goal: Option<Point2<f64>>) -> ControlLoop {
    let config = DaemonConfig::parse(config, "test").unwrap();
    ControlLoop::new(config.controller().unwrap(), LoopSettings::from_config(&config), goal)
}

/// Runs `control` for `cycles` cycles (then SIGTERM, as it were) and returns why it ended.
fn run_for(
    control: &mut ControlLoop,
    clock: &FakeClock,
    ports: &mut ScriptedPorts<impl FnMut(u64, &mut MemoryPorts)>,
    cycles: u64,
) -> LoopEnd {
    let shutdown = AtomicBool::new(false);
    control.run(clock, ports, &shutdown, |c| {
        if c.monitor().cycles == cycles {
            shutdown.store(true, Ordering::Relaxed);
        }
    })
}

fn moves(command: &WheelCommand) -> bool {
    command.wheel_rad_s.iter().any(|w| *w != 0.0)
}

fn mode(command: &WheelCommand) -> Mode {
    Mode::from_wire(command.mode).unwrap()
}

#[test]
fn stale_input_commands_zero_within_the_timeout() {
    let clock = FakeClock::starting_at(MS);
    let last_fed = 20;
    let mut ports = ScriptedPorts::new(|k, ports| {
        if k < last_fed {
            publish_samples(k, clock.peek_ns(), ports);
        }
    });
    let mut control =
        control_loop("[inputs]\nir_timeout_ms = 50.0\npose_timeout_ms = 50.0\n", Some(Point2::new(1.0, 0.0)));
    run_for(&mut control, &clock, &mut ports, 40);
    let commands = &ports.commands;
    assert!(commands[..last_fed as usize].iter().all(moves), "fresh samples drive the robot");
    // The newest sample is from cycle 19; at cycle k it is (k − 19) periods old. Cycle 24 sees
    // it exactly 50 ms old, still fresh; from cycle 25 on it is older than the timeout.
    let first_stale = commands.iter().position(|c| mode(c) == Mode::Stale).unwrap();
    assert_eq!(first_stale, 25);
    let last_sample_ns = commands[last_fed as usize - 1].timestamp_ns;
    assert!(commands[first_stale].timestamp_ns - last_sample_ns <= 50 * MS + PERIOD_NS);
    assert!(commands[first_stale..commands.len() - 1].iter().all(|c| !moves(c) && mode(c) == Mode::Stale));
}

#[test]
fn an_overrun_skips_the_releases_it_covered_and_counts_one_miss() {
    let clock = FakeClock::starting_at(MS);
    // Cycle 10 takes 35 ms: releases 11, 12 and 13 pass while it runs.
    clock.charge(std::iter::repeat_n(100_000, 10).chain([35 * MS]));
    let mut ports = ScriptedPorts::new(|k, ports| publish_samples(k, clock.peek_ns(), ports));
    let mut control = control_loop("", Some(Point2::new(1.0, 0.0)));
    run_for(&mut control, &clock, &mut ports, 20);
    let m = control.monitor();
    assert_eq!((m.deadline_misses, m.missed_releases), (1, 3));
    let release = |i: usize| ports.commands[i].timestamp_ns;
    assert_eq!(release(11) - release(10), 4 * PERIOD_NS, "the loop resumes on its original phase");
    assert_eq!(release(12) - release(11), PERIOD_NS);
    assert!(ports.commands[..20].iter().all(moves), "one miss does not stop the robot");
}

#[test]
fn a_new_goal_is_taken() {
    let clock = FakeClock::starting_at(MS);
    let mut ports = ScriptedPorts::new(|k, ports| {
        publish_samples(k, clock.peek_ns(), ports);
        if k == 10 {
            ports.goal.push(Goal { seq: 1, timestamp_ns: clock.peek_ns(), x: -0.5, y: 0.3 });
        }
    });
    let mut control = control_loop("", None);
    run_for(&mut control, &clock, &mut ports, 20);
    let commands = &ports.commands;
    assert!(commands[..10].iter().all(|c| !moves(c) && mode(c) == Mode::Waiting), "no goal, no motion");
    assert!(commands[10..20].iter().all(moves), "the goal is pursued from the cycle it arrived in");
    assert_eq!(control.goal(), Some(Point2::new(-0.5, 0.3)));
}

#[test]
fn shutdown_publishes_a_final_zero_command_and_status() {
    let clock = FakeClock::starting_at(MS);
    let mut ports = ScriptedPorts::new(|k, ports| publish_samples(k, clock.peek_ns(), ports));
    let mut control = control_loop("", Some(Point2::new(1.0, 0.0)));
    assert_eq!(run_for(&mut control, &clock, &mut ports, 30), LoopEnd::Shutdown);
    let (last, before) = (ports.commands.last().unwrap(), &ports.commands[ports.commands.len() - 2]);
    assert!(moves(before), "the robot was moving");
    assert!(!moves(last) && mode(last) == Mode::Shutdown);
    assert_eq!(last.seq, before.seq + 1);
    let status = ports.ports.status.last.unwrap();
    assert_eq!(status.mode, Mode::Shutdown as u32);
    assert_eq!(status.cycles, 30);
}

#[test]
fn sustained_overruns_hold_the_robot_then_stop_the_loop() {
    let policy = "[monitor]\nhold_after_misses = 3\nresume_after_on_time = 4\nexit_after_misses = 6\n";
    let clock = FakeClock::starting_at(MS);
    // Cycles 5–7 overrun (3 misses: hold), 8–11 are on time (4: resume), then overruns for good.
    let late = 15 * MS;
    clock.charge(
        std::iter::repeat_n(0, 5)
            .chain(std::iter::repeat_n(late, 3))
            .chain(std::iter::repeat_n(0, 4))
            .chain(std::iter::repeat_n(late, 100)),
    );
    let mut ports = ScriptedPorts::new(|k, ports| publish_samples(k, clock.peek_ns(), ports));
    let mut control = control_loop(policy, Some(Point2::new(1.0, 0.0)));
    assert_eq!(run_for(&mut control, &clock, &mut ports, 1000), LoopEnd::Overrun);
    let modes: Vec<Mode> = ports.commands.iter().map(mode).collect();
    let driving = |m: &Mode| m.moves();
    assert!(modes[..8].iter().all(driving), "{modes:?}");
    // Decided after cycle 7 (the third miss): cycles 8–11 are held although they are on time,
    // the fourth of them ends the hold.
    assert!(modes[8..12].iter().all(|m| *m == Mode::Overrun), "{modes:?}");
    assert!(ports.commands[8..12].iter().all(|c| !moves(c)));
    assert!(modes[12..15].iter().all(driving), "{modes:?}");
    // Cycles 12–14 miss (hold from 15), 15–17 too: the sixth miss in a row stops the loop.
    assert!(modes[15..18].iter().all(|m| *m == Mode::Overrun), "{modes:?}");
    assert_eq!(modes.len(), 19, "18 cycles and the final command: {modes:?}");
    assert_eq!(modes[18], Mode::Shutdown);
    assert!(!moves(ports.commands.last().unwrap()));
}

#[test]
fn an_older_goal_never_replaces_a_newer_one_whatever_the_order_of_arrival() {
    let mut control = control_loop("", None);
    let mut ports = MemoryPorts::default();
    let goal = |timestamp_ns, x| Goal { seq: 1, timestamp_ns, x, y: 0.0 };
    // A goal resumed after a restart, then a driver's older goal from the channel's history.
    control.resume_goal(Point2::new(-0.3, -0.4), 5 * MS);
    ports.goal.push(goal(2 * MS, 0.7));
    control.cycle(10 * MS, &mut ports);
    assert_eq!(control.goal(), Some(Point2::new(-0.3, -0.4)));
    // In one drain: a newer goal, then an older one; the newer wins.
    ports.goal.push(goal(8 * MS, 0.5));
    ports.goal.push(goal(6 * MS, 0.9));
    control.cycle(20 * MS, &mut ports);
    assert_eq!(control.stamped_goal(), Some((Point2::new(0.5, 0.0), 8 * MS)));
}

#[test]
fn staleness_fires_at_the_first_cycle_that_sees_a_sample_older_than_the_timeout() {
    // A 55 ms timeout at a 10 ms period: the sample of cycle 19 is 50 ms old at cycle 24 and
    // 60 ms old at cycle 25, which is the first stale one: 5 ms after the timeout expired, and
    // never a whole period or more after it (docs/interface.md, "Staleness").
    let clock = FakeClock::starting_at(MS);
    let mut ports = ScriptedPorts::new(|k, ports| {
        if k < 20 {
            publish_samples(k, clock.peek_ns(), ports);
        }
    });
    let mut control =
        control_loop("[inputs]\nir_timeout_ms = 55.0\npose_timeout_ms = 55.0\n", Some(Point2::new(1.0, 0.0)));
    run_for(&mut control, &clock, &mut ports, 40);
    let first_stale = ports.commands.iter().position(|c| mode(c) == Mode::Stale).unwrap();
    assert_eq!(first_stale, 25);
    let age = ports.commands[first_stale].timestamp_ns - ports.commands[19].timestamp_ns;
    assert!(age > 55 * MS && age < 55 * MS + PERIOD_NS, "{age}");
}

/// A driver on its own clock phase: one sample every period at `phase + n·PERIOD_NS`, seq
/// numbered from 1 since its start. `runs` are (start, stop, phase): it publishes only then.
struct PhasedDriver {
    runs: Vec<(u64, u64, u64)>,
    last_sent_ns: std::cell::Cell<Option<u64>>,
}

impl PhasedDriver {
    fn new(runs: Vec<(u64, u64, u64)>) -> Self {
        Self { runs, last_sent_ns: Default::default() }
    }

    /// The newest sample stamped at or before `t`: (seq, timestamp).
    fn newest(&self, t: u64) -> Option<(u64, u64)> {
        let (start, stop, phase) = self.runs.iter().rev().find(|(s, _, _)| *s <= t).copied()?;
        let first = start + (phase + PERIOD_NS - start % PERIOD_NS) % PERIOD_NS;
        let last_time = t.min(stop - 1);
        (last_time >= first).then(|| {
            let n = (last_time - first) / PERIOD_NS;
            (n + 1, first + n * PERIOD_NS)
        })
    }

    /// Publishes the newest sample, if it is one not sent before.
    fn publish(&self, now_ns: u64, ports: &mut MemoryPorts) {
        if let Some((seq, timestamp_ns)) = self.newest(now_ns)
            && self.last_sent_ns.replace(Some(timestamp_ns)) != Some(timestamp_ns)
        {
            ports.ir.push(IrSample { seq, timestamp_ns, raw: [0; 6], reserved: 0 });
            ports.pose.push(PoseSample { seq, timestamp_ns, x: 0.0, y: 0.0, theta: 0.0 });
        }
    }
}

#[test]
fn the_loop_locks_to_the_drivers_phase_follows_its_restart_and_runs_free_when_it_stops() {
    const LEAD_NS: u64 = 20_000;
    let clock = FakeClock::starting_at(MS);
    // 3.7 ms into each period for 1.5 s, silence for 0.1 s, restarted at 8.1 ms into each
    // period (numbering from 1 again) until 3.5 s, then nothing.
    let driver = PhasedDriver::new(vec![(0, 1_500 * MS, 3_700_000), (1_600 * MS, 3_500 * MS, 8_100_000)]);
    let mut ports = ScriptedPorts::new(|_, ports| driver.publish(clock.peek_ns(), ports));
    let mut control =
        control_loop("[loop]\nphase_lock = \"sensor\"\nphase_lead_us = 20.0\n", Some(Point2::new(1.0, 0.0)));
    run_for(&mut control, &clock, &mut ports, 400);
    // With no cost charged, every command is stamped at its cycle's release.
    let releases: Vec<u64> = ports.commands[..400].iter().map(|c| c.timestamp_ns).collect();
    let after_sample = |release: u64| release - driver.newest(release).unwrap().1;
    let locked = |range: std::ops::Range<usize>| {
        releases[range].iter().all(|r| after_sample(*r).abs_diff(LEAD_NS) <= 3)
    };
    assert_eq!(releases[0] % PERIOD_NS, MS, "it starts free, one period after start-up");
    assert!(!locked(0..40), "the driver's rate is verified before the loop follows it");
    // Verification (32 intervals), a 2.7 ms shift at 1 % of the period per cycle and the
    // filter's tail take about 130 cycles; from then on each release comes the lead after the
    // sample. (The driver's last sample before its stop is at cycle 148.)
    assert!(locked(130..148));
    assert!(!locked(160..200), "the restarted driver has another phase");
    assert!(locked(290..349), "and the loop follows it (its last sample is at cycle 348)");
    let free = &releases[360..400];
    assert!(free.windows(2).all(|w| w[1] - w[0] == PERIOD_NS), "without samples it runs free");
    assert!((free[0] % PERIOD_NS).abs_diff(8_100_000 + LEAD_NS) <= 3, "on the phase it had");
    assert!(releases.windows(2).all(|w| (w[1] - w[0]).abs_diff(PERIOD_NS) <= PERIOD_NS / 100));
}

#[test]
fn with_the_lock_off_the_releases_keep_their_start_up_phase() {
    let clock = FakeClock::starting_at(MS);
    let driver = PhasedDriver::new(vec![(0, u64::MAX, 3_700_000)]);
    let mut ports = ScriptedPorts::new(|_, ports| driver.publish(clock.peek_ns(), ports));
    let mut control = control_loop("[loop]\nphase_lock = \"off\"\n", Some(Point2::new(1.0, 0.0)));
    run_for(&mut control, &clock, &mut ports, 200);
    let releases: Vec<u64> = ports.commands[..200].iter().map(|c| c.timestamp_ns).collect();
    assert!(releases.iter().enumerate().all(|(k, r)| *r == MS + (k as u64 + 1) * PERIOD_NS));
}

/// A driver whose runs each have a phase and a period of their own, and whose sample `seq`
/// comes `late_ns(seq)` after its nominal instant (its jitter). A sample arrives the moment it
/// is stamped.
struct JitteryDriver {
    /// (start, stop, phase, period): it publishes only from start to stop.
    runs: Vec<(u64, u64, u64, u64)>,
    late_ns: fn(u64) -> u64,
}

impl JitteryDriver {
    fn stamp(&self, first: u64, period: u64, n: u64) -> u64 {
        first + n * period + (self.late_ns)(n + 1)
    }

    /// The newest sample that has arrived at `t`: (seq, timestamp).
    fn newest(&self, t: u64) -> Option<(u64, u64)> {
        let (start, stop, phase, period) = self.runs.iter().rev().find(|r| r.0 <= t).copied()?;
        let first = start + (phase + PERIOD_NS - start % PERIOD_NS) % PERIOD_NS;
        let last_time = t.min(stop - 1);
        let n = last_time.checked_sub(first)? / period;
        (0..=n)
            .rev()
            .find(|&n| self.stamp(first, period, n) <= last_time)
            .map(|n| (n + 1, self.stamp(first, period, n)))
    }
}

/// Ports fed by a [`JitteryDriver`] on the fake clock: whatever has arrived by now is waiting.
struct LivePorts<'a> {
    clock: &'a FakeClock,
    driver: &'a JitteryDriver,
    last_sent_ns: Option<u64>,
    ports: MemoryPorts,
    commands: Vec<WheelCommand>,
}

impl<'a> LivePorts<'a> {
    fn new(clock: &'a FakeClock, driver: &'a JitteryDriver) -> Self {
        Self { clock, driver, last_sent_ns: None, ports: MemoryPorts::default(), commands: Vec::new() }
    }

    fn deliver(&mut self) {
        if let Some((seq, timestamp_ns)) = self.driver.newest(self.clock.peek_ns())
            && self.last_sent_ns.replace(timestamp_ns) != Some(timestamp_ns)
        {
            self.ports.ir.push(IrSample { seq, timestamp_ns, raw: [0; 6], reserved: 0 });
            self.ports.pose.push(PoseSample { seq, timestamp_ns, x: 0.0, y: 0.0, theta: 0.0 });
        }
    }
}

impl detour_control::ports::Ports for LivePorts<'_> {
    fn receive_ir(&mut self, accept: &mut dyn FnMut(IrSample)) -> Result<(), PortError> {
        self.deliver();
        self.ports.receive_ir(accept)
    }
    fn pending_ir_ns(&mut self) -> Result<Option<u64>, PortError> {
        self.deliver();
        self.ports.pending_ir_ns()
    }
    fn receive_pose(&mut self, accept: &mut dyn FnMut(PoseSample)) -> Result<(), PortError> {
        self.ports.receive_pose(accept)
    }
    fn receive_goal(&mut self, accept: &mut dyn FnMut(Goal)) -> Result<(), PortError> {
        self.ports.receive_goal(accept)
    }
    fn publish_command(&mut self, command: &WheelCommand) -> Result<(), PortError> {
        self.commands.push(*command);
        Ok(())
    }
    fn publish_status(&mut self, status: &detour_interface::messages::DaemonStatus) -> Result<(), PortError> {
        self.ports.publish_status(status)
    }
}

/// Every 4th sample 150 µs late (beyond the phase lock's 20 µs lead, within the 200 µs wait),
/// every 10th 2 ms late (beyond the wait, within the rate check's quarter period). 3.7 ms into
/// each period until 1.5 s, silence, 8.1 ms into each period from 1.6 s to 3 s, then at twice
/// the loop's rate until 3.5 s, then nothing until 4 s.
fn jittery_driver() -> JitteryDriver {
    JitteryDriver {
        runs: vec![
            (0, 1_500 * MS, 3_700_000, PERIOD_NS),
            (1_600 * MS, 3_000 * MS, 8_100_000, PERIOD_NS),
            (3_000 * MS, 3_500 * MS, 0, PERIOD_NS / 2),
        ],
        late_ns: |seq| match (seq % 10, seq % 4) {
            (0, _) => 2 * MS,
            (_, 0) => 150_000,
            _ => 0,
        },
    }
}

/// Runs the wake-on-sample loop with `[loop]` settings `settings` for 400 cycles on
/// [`jittery_driver`]; returns its commands and the loop.
fn run_woken(settings: &str) -> (Vec<WheelCommand>, ControlLoop) {
    let clock = FakeClock::starting_at(MS);
    let driver = jittery_driver();
    let mut ports = LivePorts::new(&clock, &driver);
    let mut control =
        control_loop(&format!("[loop]\nphase_lock = \"wake\"\n{settings}"), Some(Point2::new(1.0, 0.0)));
    let shutdown = AtomicBool::new(false);
    control.run(&clock, &mut ports, &shutdown, |c| {
        if c.monitor().cycles == 400 {
            shutdown.store(true, Ordering::Relaxed);
        }
    });
    ports.commands.truncate(400);
    (ports.commands, control)
}

/// With no cost charged, a command is stamped when its cycle woke.
fn latency(c: &WheelCommand) -> u64 {
    c.timestamp_ns - c.ir_timestamp_ns
}

/// The latencies of the locked cycles (40..148) on samples later than the wait.
fn very_late_latencies(commands: &[WheelCommand]) -> Vec<u64> {
    let late = jittery_driver().late_ns;
    commands[40..148].iter().filter(|c| late(c.ir_seq) == 2 * MS).map(latency).collect()
}

#[test]
fn woken_by_samples_the_loop_answers_each_at_once_late_ones_too_and_keeps_its_rate_without_them() {
    let (commands, control) =
        run_woken("wake_early_us = 30.0\nwake_wait_us = 200.0\nwake_recheck_us = 100.0\n");
    let late = jittery_driver().late_ns;
    let answered_at_once = |range: std::ops::Range<usize>| {
        commands[range]
            .iter()
            .filter(|c| late(c.ir_seq) < 2 * MS)
            .all(|c| latency(c) <= FakeClock::SPIN_STEP_NS)
    };
    assert!(!answered_at_once(0..30), "the driver's rate is verified first");
    assert!(answered_at_once(40..148), "once locked, on-time and 150 µs late samples alike");
    // A sample later than the wait is taken at the next recheck.
    let very_late = very_late_latencies(&commands);
    assert!(!very_late.is_empty() && very_late.iter().all(|l| *l <= 100_000), "{very_late:?}");
    // The silence: a cycle every period, the robot held (stale) once the samples are old.
    assert!(commands[152..160].windows(2).all(|w| w[1].timestamp_ns - w[0].timestamp_ns == PERIOD_NS));
    assert!(commands[155..160].iter().all(|c| mode(c) == Mode::Stale));
    assert!(answered_at_once(200..298), "the restarted driver, at its new phase");
    // Never two cycles in one period of the schedule (whose phase moves by at most 1 % a
    // cycle), not even with the driver at twice the rate, and the rate is the loop's.
    let t = |k: usize| commands[k].timestamp_ns;
    assert!((2..400).all(|k| t(k) - t(k - 2) > PERIOD_NS - PERIOD_NS / 100), "three cycles in a period");
    let span = commands[399].timestamp_ns - commands[0].timestamp_ns;
    assert!(span.abs_diff(399 * PERIOD_NS) <= PERIOD_NS, "{span}");
    assert_eq!(control.monitor().deadline_misses, 0);
}

#[test]
fn without_rechecks_a_sample_later_than_the_wait_is_left_to_the_backstop() {
    let (commands, control) = run_woken("wake_recheck_us = 0.0\n");
    // The backstop comes half a period after the samples' phase: 3 ms after these samples.
    let very_late = very_late_latencies(&commands);
    assert!(
        !very_late.is_empty() && very_late.iter().all(|l| (MS..PERIOD_NS / 2).contains(l)),
        "{very_late:?}"
    );
    assert_eq!(control.monitor().deadline_misses, 0);
}

#[test]
fn after_holding_the_robot_an_acceleration_limited_command_starts_again_from_zero() {
    // Samples for 20 cycles, none for 10 (stale: held at zero), then samples again.
    let clock = FakeClock::starting_at(MS);
    let mut ports = ScriptedPorts::new(|k, ports| {
        if !(20..30).contains(&k) {
            publish_samples(k, clock.peek_ns(), ports);
        }
    });
    let config =
        "[inputs]\nir_timeout_ms = 30.0\npose_timeout_ms = 30.0\n[robot]\nmax_wheel_accel_rad_s2 = 40.0\n";
    let mut control = control_loop(config, Some(Point2::new(1.0, 0.0)));
    run_for(&mut control, &clock, &mut ports, 60);
    let commands = &ports.commands;
    assert!(commands.iter().any(|c| mode(c) == Mode::Stale), "the inputs went stale");
    for pair in commands.windows(2) {
        let (before, after) = (pair[0].wheel_rad_s, pair[1].wheel_rad_s);
        let change = (0..3).map(|i| (after[i] - before[i]).abs()).fold(0.0, f64::max);
        // Holding zeroes the wheels at once; every other change is within 40 rad/s² · 10 ms.
        assert!(!moves(&pair[1]) || change <= 0.4 + 1e-12, "{before:?} → {after:?}");
    }
}
