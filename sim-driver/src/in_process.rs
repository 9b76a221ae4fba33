//! A run in this process, faster than real time, through the daemon's own loop: the
//! [`SimDriver`] publishes IR and pose into in-memory ports at their rates, and
//! [`ControlLoop::cycle`] runs at `[loop] rate_hz` on the simulated clock — so validation,
//! staleness and goal handling are exactly those of `detourd`, and the driver's command
//! watchdog is the live run's. The goal is published once at the start, as the live driver does.

use detour_control::config::DaemonConfig;
use detour_control::control_loop::{ControlLoop, LoopSettings};
use detour_control::memory_ports::MemoryPorts;
use detour_core::config::ConfigError;
use detour_core::cycle::Controller;
use detour_interface::messages::{Goal, IrSample, PoseSample, WheelCommand};
use detour_viz::ControllerView;
use nalgebra::Point2;

use crate::driver::{ControlSide, ControllerReport, PublishSchedule, Readings, SimDriver};
use crate::record::{MemorySnapshot, Recorder, Reported};
use crate::scenario::Scenario;
use crate::simulation::{Report, Simulation};

/// The simulated clock of an in-process run starts here, so that every timestamp is positive.
const IN_PROCESS_START_NS: u64 = 1_000_000_000;

/// What goes wrong during an in-process run, on the simulated clock.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Faults {
    /// The daemon restarts at each of these times, s: the loop and everything it remembered
    /// (controller state, obstacle memory, inputs) are thrown away and a fresh [`ControlLoop`]
    /// takes over from the robot's pose, as a restarted `detourd` does. Its ports start empty
    /// but for the goal, which a restarted daemon receives again from the channel's history
    /// (the driver that published it is still attached).
    pub restarts_s: Vec<f64>,
    /// From this time on, s, no wheel command reaches the robot (a daemon that hangs, or a
    /// cut link to the wheels): the driver's watchdog stops the wheels.
    pub commands_lost_from_s: Option<f64>,
}

/// Runs a scenario in this process, undisturbed.
pub fn run_in_process(
    scenario: &Scenario,
    config: &DaemonConfig,
    recorder: Option<&mut Recorder>,
) -> Result<Report, ConfigError> {
    run_with_faults(scenario, config, recorder, &Faults::default())
}

/// Runs a scenario in this process with `faults`.
pub fn run_with_faults(
    scenario: &Scenario,
    config: &DaemonConfig,
    recorder: Option<&mut Recorder>,
    faults: &Faults,
) -> Result<Report, ConfigError> {
    let sim = Simulation::new(scenario, config.robot)?;
    let mut side = InProcess::new(config, scenario, sim.goal(), faults)?;
    let mut driver = SimDriver::new(sim, config.ir, recorder);
    match driver.run(&mut side) {
        Ok(report) => Ok(report),
        Err(never) => match never {},
    }
}

/// The daemon's loop in this process, on the simulated clock.
struct InProcess<'c> {
    config: &'c DaemonConfig,
    controller: Controller,
    control: ControlLoop,
    ports: MemoryPorts,
    goal: Goal,
    physics_hz: f64,
    schedule: PublishSchedule,
    loop_every: u64,
    restart_ticks: Vec<u64>,
    lost_from_tick: Option<u64>,
    /// The target of the newest cycle (the goal before the first step).
    target: Point2<f64>,
}

impl<'c> InProcess<'c> {
    fn new(
        config: &'c DaemonConfig,
        scenario: &Scenario,
        goal: Point2<f64>,
        faults: &Faults,
    ) -> Result<Self, ConfigError> {
        let controller = config.controller()?;
        let physics_hz = scenario.physics.rate_hz;
        let ticks = |t: &f64| (t * physics_hz).round() as u64;
        let mut side = Self {
            config,
            control: ControlLoop::new(controller.clone(), LoopSettings::from_config(config), None),
            controller,
            ports: MemoryPorts::default(),
            goal: Goal { seq: 1, timestamp_ns: IN_PROCESS_START_NS, x: goal.x, y: goal.y },
            physics_hz,
            schedule: PublishSchedule::of(scenario),
            loop_every: ((physics_hz / config.control_loop.rate_hz).round() as u64).max(1),
            restart_ticks: faults.restarts_s.iter().map(ticks).collect(),
            lost_from_tick: faults.commands_lost_from_s.as_ref().map(ticks),
            target: goal,
        };
        side.ports.goal.push(side.goal);
        Ok(side)
    }

    fn now_ns(&self, tick: u64) -> u64 {
        IN_PROCESS_START_NS + (tick as f64 * 1e9 / self.physics_hz).round() as u64
    }

    /// A fresh loop and fresh ports, as after a restart of `detourd`.
    fn restart(&mut self) {
        self.control =
            ControlLoop::new(self.controller.clone(), LoopSettings::from_config(self.config), None);
        self.ports = MemoryPorts::default();
        self.ports.goal.push(self.goal);
    }
}

impl ControlSide for InProcess<'_> {
    type Error = std::convert::Infallible;

    fn publish(&mut self, readings: &Readings) -> Result<(), Self::Error> {
        let (tick, now_ns) = (readings.tick, self.now_ns(readings.tick));
        if tick > 0 && self.restart_ticks.contains(&tick) {
            self.restart();
        }
        // The n-th sample of a stream has sequence number n.
        let seq = |every: u64| tick / every + 1;
        if let Some(raw) = readings.ir {
            let seq = seq(self.schedule.ir_every);
            self.ports.ir.push(IrSample { seq, timestamp_ns: now_ns, raw, reserved: 0 });
        }
        if let Some(p) = readings.pose {
            let seq = seq(self.schedule.pose_every);
            self.ports.pose.push(PoseSample { seq, timestamp_ns: now_ns, x: p.x, y: p.y, theta: p.theta });
        }
        Ok(())
    }

    fn answers(
        &mut self,
        readings: &Readings,
        apply: &mut dyn FnMut(&WheelCommand, f64),
    ) -> Result<(), Self::Error> {
        let tick = readings.tick;
        if !tick.is_multiple_of(self.loop_every) {
            return Ok(());
        }
        let command = self.control.cycle(self.now_ns(tick), &mut self.ports);
        let goal = Point2::new(self.goal.x, self.goal.y);
        self.target = self.control.last_step().map_or(goal, |s| s.diagnostics.target);
        if self.lost_from_tick.is_none_or(|from| tick < from) {
            apply(&command, 0.0);
        }
        Ok(())
    }

    fn report(&mut self, readings: &Readings, time_s: f64) -> ControllerReport {
        let status = self.control.status(self.now_ns(readings.tick));
        let period_s = 1.0 / self.config.control_loop.rate_hz;
        ControllerReport {
            target: self.target,
            reported: ControllerView::from_status(&status).map(|view| Reported {
                view,
                loop_stats: None,
                at_s: time_s,
            }),
            memory: MemorySnapshot::of(time_s, &self.control.state().memory, period_s),
        }
    }
}
