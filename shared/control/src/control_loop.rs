//! The control loop: each cycle takes the newest valid IR and pose samples, runs the core's
//! `step`, publishes the wheel command, and reports to the deadline monitor.
//!
//! Time and I/O come in through the [`Clock`] and [`Ports`] traits, so tests drive the loop
//! with a fake clock, scripted samples and forced overruns. Only [`ControlLoop::cycle`] and
//! the status publication are on the critical path; neither allocates in steady state (a log
//! event — a mode change, a rejection, inputs going stale — formats one message).

use std::sync::atomic::{AtomicBool, Ordering};

use detour_core::boundary_following::Side;
use detour_core::cycle::{Controller, ControllerState, Step, step};
use detour_core::frames::Pose;
use detour_core::guarded::Phase;
use detour_interface::messages::{DaemonStatus, Goal, IrSample, PoseSample, WheelCommand};
use detour_interface::mode::Mode;
use detour_interface::validation::{Limits, Rejection, StreamGate, check_goal, check_ir, check_pose};
use nalgebra::Point2;

use crate::clock::Clock;
use crate::config::DaemonConfig;
use crate::monitor::{DeadlineMonitor, Decision, OverrunPolicy, Verdict};
use crate::phase::PhaseLockSettings;
use crate::ports::{PortError, Ports};
use crate::release::{Released, Releaser};
use crate::throttle::Throttle;
use crate::wake::WakeSettings;

/// One input stream: its gate, its newest accepted sample, and its rejection count.
#[derive(Debug, Clone, Copy, Default)]
struct Input<T> {
    gate: StreamGate,
    latest: Option<T>,
    rejected: u64,
    throttle: Throttle,
}

impl<T: Copy> Input<T> {
    fn offer(&mut self, channel: &'static str, sample: T, verdict: Result<(), Rejection>, now_ns: u64) {
        match verdict {
            Ok(()) => self.latest = Some(sample),
            Err(reason) => {
                self.rejected += 1;
                if let Some(suppressed) = self.throttle.admit(now_ns) {
                    tracing::warn!(channel, %reason, total = self.rejected, suppressed, "sample rejected");
                }
            }
        }
    }
}

/// Static settings of the loop, derived from the configuration.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct LoopSettings {
    pub period_ns: u64,
    pub deadline_ns: u64,
    pub status_every: u64,
    pub ir_limits: Limits,
    pub pose_limits: Limits,
    pub goal_limits: Limits,
    pub overrun: OverrunPolicy,
    /// `None` when the releases keep their start-up phase.
    pub phase_lock: Option<PhaseLockSettings>,
    /// `Some` when each cycle runs on its IR sample, the phase-locked release as the backstop.
    pub wake: Option<WakeSettings>,
}

impl LoopSettings {
    pub fn from_config(config: &DaemonConfig) -> Self {
        let ms = |v: f64| (v * 1e6).round() as u64;
        let future = ms(config.inputs.future_tolerance_ms);
        Self {
            period_ns: config.period_ns(),
            deadline_ns: config.deadline_ns(),
            status_every: config.status_every(),
            ir_limits: Limits {
                stale_after_ns: ms(config.inputs.ir_timeout_ms),
                future_tolerance_ns: future,
            },
            pose_limits: Limits {
                stale_after_ns: ms(config.inputs.pose_timeout_ms),
                future_tolerance_ns: future,
            },
            // Goals are commands from any number of publishers (drivers, detourctl), each with
            // its own numbering: the newest received wins, so their sequence is not enforced.
            goal_limits: Limits { stale_after_ns: 0, future_tolerance_ns: future },
            overrun: config.monitor,
            phase_lock: config.phase_lock(),
            wake: config.wake(),
        }
    }
}

/// When one cycle ran: what the deadline monitor measures it by. A recording keeps it, so a
/// replay accounts each cycle exactly as the run did ([`ControlLoop::account`]).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct CycleTiming {
    /// The release the cycle counts from.
    pub release_ns: u64,
    /// When the cycle started: the `now_ns` of [`ControlLoop::cycle`].
    pub wake_ns: u64,
    /// When the cycle had published its command.
    pub done_ns: u64,
    /// Releases that passed while the cycle ran (an overrun).
    pub skipped: u64,
}

/// Why [`ControlLoop::run`] returned.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum LoopEnd {
    /// The shutdown flag was set (SIGINT/SIGTERM).
    Shutdown,
    /// The overrun policy gave up after `monitor.exit_after_misses` consecutive misses.
    Overrun,
}

/// The daemon's control loop and everything it remembers.
pub struct ControlLoop {
    controller: Controller,
    settings: LoopSettings,
    goal: Option<Point2<f64>>,
    /// `timestamp_ns` of the goal in force (0: the configured or no goal): a goal stamped
    /// earlier never replaces it, so the newest goal wins whatever order goals arrive in.
    goal_timestamp_ns: u64,
    ir: Input<IrSample>,
    pose: Input<PoseSample>,
    goals: Input<Goal>,
    /// `new goal` is logged at most once a second, like the loop's other repeated messages.
    goal_throttle: Throttle,
    monitor: DeadlineMonitor,
    mode: Mode,
    mode_throttle: Throttle,
    /// What the core carries from cycle to cycle, advanced in place by each step: a few KiB
    /// (the guarded strategy's obstacle memory), never copied.
    state: ControllerState,
    /// The core's step of the last cycle (command and diagnostics), if the inputs allowed one.
    step: Option<Step>,
    /// The wheel speeds of the last command sent, rad/s.
    wheels: [f64; 3],
    stale_events: u64,
    io_errors: u64,
    io_throttle: Throttle,
    command_seq: u64,
    status_seq: u64,
    first_release_ns: u64,
    last_release_ns: u64,
    /// The last cycle's timing, as given to the deadline monitor.
    timing: CycleTiming,
    ages_ns: (u64, u64),
}

impl ControlLoop {
    pub fn new(controller: Controller, settings: LoopSettings, initial_goal: Option<Point2<f64>>) -> Self {
        Self {
            controller,
            settings,
            goal: initial_goal,
            goal_timestamp_ns: 0,
            ir: Input::default(),
            pose: Input::default(),
            goals: Input::default(),
            goal_throttle: Throttle::default(),
            monitor: DeadlineMonitor::new(settings.deadline_ns, settings.overrun),
            mode: Mode::Waiting,
            mode_throttle: Throttle::default(),
            state: ControllerState::default(),
            step: None,
            wheels: [0.0; 3],
            stale_events: 0,
            io_errors: 0,
            io_throttle: Throttle::default(),
            command_seq: 0,
            status_seq: 0,
            first_release_ns: 0,
            last_release_ns: 0,
            timing: CycleTiming::default(),
            ages_ns: (u64::MAX, u64::MAX),
        }
    }

    pub fn monitor(&self) -> &DeadlineMonitor {
        &self.monitor
    }

    pub fn mode(&self) -> Mode {
        self.mode
    }

    /// The core's step of the last cycle, if the inputs allowed one.
    pub fn last_step(&self) -> Option<&Step> {
        self.step.as_ref()
    }

    /// What the core carries from cycle to cycle (the guarded strategy's obstacle memory
    /// among it), as of the last step.
    pub fn state(&self) -> &ControllerState {
        &self.state
    }

    /// The last cycle's timing, as given to the deadline monitor.
    pub fn last_timing(&self) -> CycleTiming {
        self.timing
    }

    /// The goal being pursued, if any.
    pub fn goal(&self) -> Option<Point2<f64>> {
        self.goal
    }

    /// The goal in force with its `timestamp_ns` (0 for a configured goal), for persisting.
    pub fn stamped_goal(&self) -> Option<(Point2<f64>, u64)> {
        self.goal.map(|g| (g, self.goal_timestamp_ns))
    }

    /// Resumes a goal set before a restart, stamped `timestamp_ns`: goals stamped earlier (a
    /// driver's older goal in the channel's history) do not replace it.
    pub fn resume_goal(&mut self, goal: Point2<f64>, timestamp_ns: u64) {
        self.goal = Some(goal);
        self.goal_timestamp_ns = timestamp_ns;
    }

    /// Runs at the configured rate until `shutdown` is set or the overrun policy gives up,
    /// then publishes a final zero command. `after_cycle` is called after each cycle (the
    /// daemon uses it for systemd notifications). With `[loop] phase_lock = "sensor"` the
    /// releases follow the IR samples' phase (see [`crate::phase`]); with `"wake"` each cycle
    /// runs when its sample arrives, the release as its backstop (see [`crate::wake`]). The
    /// period never changes, and every period runs exactly one cycle.
    pub fn run(
        &mut self,
        clock: &impl Clock,
        ports: &mut impl Ports,
        shutdown: &AtomicBool,
        mut after_cycle: impl FnMut(&ControlLoop),
    ) -> LoopEnd {
        let mut releaser = Releaser::new(&self.settings, clock.now_ns());
        self.first_release_ns = releaser.backstop_ns();
        let mut end = LoopEnd::Shutdown;
        while !shutdown.load(Ordering::Relaxed) {
            let wakeup = releaser.wait(clock, ports);
            let newest_before = self.newest_ir_ns();
            self.cycle(wakeup.at_ns, ports);
            let done = clock.now_ns();
            let Released { release_ns, skipped } =
                releaser.finish(&wakeup, newest_before, self.newest_ir_ns(), done);
            self.account(CycleTiming { release_ns, wake_ns: wakeup.at_ns, done_ns: done, skipped });
            if self.monitor.cycles.is_multiple_of(self.settings.status_every) {
                let status = self.status(done);
                let sent = ports.publish_status(&status);
                self.count_io(sent, done);
            }
            after_cycle(self);
            if self.monitor.decision() == Decision::Exit {
                tracing::error!(
                    consecutive_misses = self.settings.overrun.exit_after_misses,
                    "deadlines missed too long: stopping (monitor.exit_after_misses)"
                );
                end = LoopEnd::Overrun;
                break;
            }
        }
        self.shutdown(clock.now_ns(), ports);
        end
    }

    fn newest_ir_ns(&self) -> Option<u64> {
        self.ir.latest.map(|s| s.timestamp_ns)
    }

    /// Reports the cycle just run to the deadline monitor, whose verdict holds the next cycles
    /// after sustained misses. [`ControlLoop::run`] calls it after each cycle; a replay calls it
    /// with the recorded timing.
    pub fn account(&mut self, timing: CycleTiming) {
        let CycleTiming { release_ns, wake_ns: wake, done_ns: done, skipped } = timing;
        self.timing = timing;
        self.last_release_ns = release_ns;
        let verdict = self.monitor.record(release_ns, wake, done, skipped);
        if let Verdict::Missed { warn: Some(misses) } = verdict {
            tracing::warn!(
                misses_since_last_warning = misses,
                total = self.monitor.deadline_misses,
                execution_us = (done - wake) / 1000,
                lateness_us = wake.saturating_sub(release_ns) / 1000,
                deadline_us = self.settings.deadline_ns / 1000,
                "deadline missed"
            );
        }
    }

    /// One cycle at time `now_ns`: read, validate, decide, publish. Returns the command sent.
    pub fn cycle(&mut self, now_ns: u64, ports: &mut impl Ports) -> WheelCommand {
        self.receive(now_ns, ports);
        let mut mode = self.decide(now_ns);
        let mut wheels = self.step.map_or([0.0; 3], |s| s.wheels);
        if self.monitor.decision() == Decision::Hold && mode != Mode::Stale {
            (mode, wheels) = (Mode::Overrun, [0.0; 3]);
        }
        self.wheels = wheels;
        self.state.sent(wheels);
        if mode != self.mode {
            if let Some(suppressed) = self.mode_throttle.admit(now_ns) {
                tracing::info!(from = self.mode.name(), to = mode.name(), suppressed, "mode changed");
            }
            self.mode = mode;
        }
        let command = self.command(now_ns, wheels, mode);
        let sent = ports.publish_command(&command);
        self.count_io(sent, now_ns);
        command
    }

    fn receive(&mut self, now: u64, ports: &mut impl Ports) {
        let s = self.settings;
        let in_force_ns = self.goal_timestamp_ns;
        let (ir, pose, goals) = (&mut self.ir, &mut self.pose, &mut self.goals);
        let results = [
            ports.receive_ir(&mut |sample| {
                let verdict = check_ir(&sample)
                    .and_then(|_| ir.gate.admit(sample.seq, sample.timestamp_ns, now, &s.ir_limits));
                ir.offer("ir", sample, verdict, now);
            }),
            ports.receive_pose(&mut |sample| {
                let verdict = check_pose(&sample)
                    .and_then(|_| pose.gate.admit(sample.seq, sample.timestamp_ns, now, &s.pose_limits));
                pose.offer("pose", sample, verdict, now);
            }),
            ports.receive_goal(&mut |sample| {
                let verdict = check_goal(&sample)
                    .and_then(|_| goals.gate.admit(sample.seq, sample.timestamp_ns, now, &s.goal_limits));
                let newest_ns = goals.latest.map_or(in_force_ns, |g| g.timestamp_ns.max(in_force_ns));
                if verdict.is_ok() && sample.timestamp_ns < newest_ns {
                    tracing::debug!(x = sample.x, y = sample.y, "goal older than the one in force: ignored");
                    return;
                }
                goals.offer("goal", sample, verdict, now);
            }),
        ];
        for result in results {
            self.count_io(result, now);
        }
        if let Some(g) = self.goals.latest.take() {
            let goal = Point2::new(g.x, g.y);
            self.goal_timestamp_ns = g.timestamp_ns;
            if self.goal != Some(goal) {
                if let Some(suppressed) = self.goal_throttle.admit(now) {
                    tracing::info!(x = g.x, y = g.y, suppressed, "new goal");
                }
                self.goal = Some(goal);
            }
        }
    }

    /// The mode of this cycle; when the inputs allow it, runs the core's step into `self.step`.
    fn decide(&mut self, now: u64) -> Mode {
        self.step = None;
        let (Some(ir), Some(pose)) = (self.ir.latest, self.pose.latest) else {
            return Mode::Waiting;
        };
        self.ages_ns = (now.saturating_sub(ir.timestamp_ns), now.saturating_sub(pose.timestamp_ns));
        let stale = self.ages_ns.0 > self.settings.ir_limits.stale_after_ns
            || self.ages_ns.1 > self.settings.pose_limits.stale_after_ns;
        if stale {
            if self.mode != Mode::Stale {
                self.stale_events += 1;
                tracing::warn!(
                    ir_age_ms = self.ages_ns.0 / 1_000_000,
                    pose_age_ms = self.ages_ns.1 / 1_000_000,
                    "inputs are stale: holding the robot until fresh samples arrive"
                );
            }
            return Mode::Stale;
        }
        if self.mode == Mode::Stale {
            tracing::info!("inputs are fresh again: resuming");
        }
        let pose_now = Pose::new(pose.x, pose.y, pose.theta);
        let step = step(&self.controller, &mut self.state, &ir.raw, &pose_now, self.goal.as_ref());
        self.step = Some(step);
        step.diagnostics.mode.into()
    }

    fn command(&mut self, now: u64, wheels: [f64; 3], mode: Mode) -> WheelCommand {
        self.command_seq += 1;
        let (ir, pose) = (self.ir.latest.unwrap_or_default(), self.pose.latest.unwrap_or_default());
        WheelCommand {
            seq: self.command_seq,
            timestamp_ns: now,
            wheel_rad_s: wheels,
            ir_seq: ir.seq,
            ir_timestamp_ns: ir.timestamp_ns,
            pose_seq: pose.seq,
            pose_timestamp_ns: pose.timestamp_ns,
            mode: mode as u32,
            reserved: 0,
        }
    }

    fn count_io(&mut self, result: Result<(), PortError>, now: u64) {
        if let Err(error) = result {
            self.io_errors += 1;
            if let Some(suppressed) = self.io_throttle.admit(now) {
                tracing::error!(%error, total = self.io_errors, suppressed, "IPC error");
            }
        }
    }

    /// The status message for the current state.
    pub fn status(&mut self, now: u64) -> DaemonStatus {
        self.status_seq += 1;
        let (lateness, execution) = (self.monitor.lateness.stats(), self.monitor.execution.stats());
        let d = self.last_step().map(|s| &s.diagnostics);
        let goal = self.goal.unwrap_or_else(Point2::origin);
        // The translation the wheels sent realise, in the robot frame (θ = 0).
        let velocity = self.controller.kinematics().forward(&self.wheels, 0.0);
        DaemonStatus {
            seq: self.status_seq,
            timestamp_ns: now,
            mode: self.mode as u32,
            has_goal: u32::from(self.goal.is_some()),
            goal_x: goal.x,
            goal_y: goal.y,
            target_x: d.map_or(0.0, |d| d.target.x),
            target_y: d.map_or(0.0, |d| d.target.y),
            rho: d.map_or(0.0, |d| d.error.rho),
            alpha: d.map_or(0.0, |d| d.error.alpha),
            goal_distance_m: d.map_or(0.0, |d| d.goal_distance_m),
            v: d.map_or(0.0, |d| d.v),
            omega: d.map_or(0.0, |d| d.omega),
            min_distance_m: d.map_or(0.0, |d| d.min_distance_m),
            period_ns: self.settings.period_ns,
            cycles: self.monitor.cycles,
            uptime_ns: self.last_release_ns.saturating_sub(self.first_release_ns),
            missed_releases: self.monitor.missed_releases,
            deadline_misses: self.monitor.deadline_misses,
            lateness,
            execution,
            ir_age_ns: self.ages_ns.0,
            pose_age_ns: self.ages_ns.1,
            rejected_ir: self.ir.rejected,
            rejected_pose: self.pose.rejected,
            rejected_goal: self.goals.rejected,
            stale_events: self.stale_events,
            strategy: self.controller.config().avoidance.strategy as u32,
            follow_side: DaemonStatus::follow_side_wire(self.follow_side()),
            remembered_points: self.state().memory.points().len() as u32,
            has_clearance: u32::from(d.is_some_and(|d| d.clearance_m.is_some())),
            clearance_m: d.and_then(|d| d.clearance_m).unwrap_or(0.0),
            speed_scale: d.map_or(1.0, |d| d.speed_scale),
            vx_m_s: velocity.x,
            vy_m_s: velocity.y,
            // The record is the daemon's, not the loop's: its ports fill these in.
            record_state: 0,
            dead_sensors: d.map_or(0, |d| u16::from(d.sensor_faults.dead.bits())),
            stuck_sensors: d.map_or(0, |d| u16::from(d.sensor_faults.stuck.bits())),
            record_dropped: 0,
        }
    }

    /// The side of the boundary being followed, in mode `follow-boundary`.
    fn follow_side(&self) -> Option<Side> {
        match self.state().guarded.phase {
            Phase::FollowBoundary { side, .. } if self.mode == Mode::FollowBoundary => Some(side),
            _ => None,
        }
    }

    fn shutdown(&mut self, now: u64, ports: &mut impl Ports) {
        (self.mode, self.wheels) = (Mode::Shutdown, [0.0; 3]);
        let command = self.command(now, [0.0; 3], Mode::Shutdown);
        let sent = ports.publish_command(&command);
        self.count_io(sent, now);
        let status = self.status(now);
        let sent = ports.publish_status(&status);
        self.count_io(sent, now);
        let (l, e) = (self.monitor.lateness.stats(), self.monitor.execution.stats());
        tracing::info!(
            cycles = self.monitor.cycles,
            deadline_misses = self.monitor.deadline_misses,
            missed_releases = self.monitor.missed_releases,
            lateness_p50_us = l.p50_ns as f64 / 1e3,
            lateness_p99_us = l.p99_ns as f64 / 1e3,
            lateness_max_us = l.max_ns as f64 / 1e3,
            execution_p50_us = e.p50_ns as f64 / 1e3,
            execution_p99_us = e.p99_ns as f64 / 1e3,
            execution_max_us = e.max_ns as f64 / 1e3,
            rejected_ir = self.ir.rejected,
            rejected_pose = self.pose.rejected,
            rejected_goal = self.goals.rejected,
            stale_events = self.stale_events,
            "loop stopped; final zero command sent"
        );
    }
}
