//! The simulated robot's driver: one physics tick of a run, the same for the in-process and the
//! live runner. Each tick publishes the readings due, applies the wheel commands the controller
//! answered, stops the wheels when none arrived for `physics.command_timeout_ms` (the driver's
//! command watchdog), records, and integrates the physics. Where the commands come from (the
//! daemon's loop in this process, or `detourd` over iceoryx2) is the runner's [`ControlSide`].

use detour_core::frames::{Pose, SENSOR_COUNT};
use detour_core::ir_calibration::IrCalibration;
use detour_core::kinematics::WheelSpeeds;
use detour_interface::messages::WheelCommand;
use detour_interface::mode::Mode;
use nalgebra::Point2;

use crate::record::{MemorySnapshot, Recorder, Reported};
use crate::scenario::Scenario;
use crate::simulation::{Outcome, Report, Simulation};

/// Rows a second the recording keeps.
const RECORD_RATE_HZ: f64 = 100.0;

/// Which ticks publish IR and pose and record a row: each at the nearest whole number of
/// physics ticks to its rate (at least every tick).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct PublishSchedule {
    pub ir_every: u64,
    pub pose_every: u64,
    pub record_every: u64,
}

impl PublishSchedule {
    pub fn of(scenario: &Scenario) -> Self {
        let physics_hz = scenario.physics.rate_hz;
        let every = |rate_hz: f64| ((physics_hz / rate_hz).round() as u64).max(1);
        Self {
            ir_every: every(scenario.sensors.ir_rate_hz),
            pose_every: every(scenario.sensors.pose_rate_hz),
            record_every: every(RECORD_RATE_HZ),
        }
    }
}

/// The readings a tick publishes: the world as it is at the tick's start.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Readings {
    /// The tick's index, from 0 at the first physics tick.
    pub tick: u64,
    /// The simulated time at the tick's start, s.
    pub time_s: f64,
    pub ir: Option<[u16; SENSOR_COUNT]>,
    pub pose: Option<Pose>,
}

/// What the controller reported for a recording row.
#[derive(Debug, Clone, PartialEq)]
pub struct ControllerReport {
    /// The controller's active target: the goal, or the temporary goal while avoiding.
    pub target: Point2<f64>,
    pub reported: Option<Reported>,
    pub memory: MemorySnapshot,
}

/// The controller as the driver sees it: it receives the readings, answers with wheel commands.
pub trait ControlSide {
    type Error;

    /// Delivers the readings due at this tick.
    fn publish(&mut self, readings: &Readings) -> Result<(), Self::Error>;

    /// Hands each wheel command answered during this tick, once, to `apply`, with how far into
    /// the tick it arrived, s (0 for an answer in the same instant).
    fn answers(
        &mut self,
        readings: &Readings,
        apply: &mut dyn FnMut(&WheelCommand, f64),
    ) -> Result<(), Self::Error>;

    /// What the controller reports at `time_s`, for a recording row.
    fn report(&mut self, readings: &Readings, time_s: f64) -> ControllerReport;
}

/// The driver's command watchdog: the wheels stop when no command arrived for the timeout,
/// on the simulator's clock (the time the simulated robot lives in).
#[derive(Debug, Clone, PartialEq)]
struct Watchdog {
    timeout_s: f64,
    last_command_s: f64,
    tripped: bool,
    /// For each stop: simulated milliseconds from the last command to the stop.
    stops_ms: Vec<f64>,
}

impl Watchdog {
    /// Whether the wheels must stop at `now_s`; `dt` is the physics step (the timeout is met
    /// within half a step).
    fn must_stop(&mut self, now_s: f64, dt: f64) -> bool {
        let silence_s = now_s - self.last_command_s;
        if silence_s >= self.timeout_s - dt / 2.0 {
            if !self.tripped {
                tracing::warn!(timeout_ms = self.timeout_s * 1e3, "no fresh wheel command: wheels stopped");
                self.stops_ms.push(silence_s * 1e3);
                self.tripped = true;
            }
            return true;
        }
        if self.tripped {
            tracing::info!("wheel commands are back");
            self.tripped = false;
        }
        false
    }
}

/// One run's world with its driver: publish schedule, watchdog, the commands applied, and the
/// recording.
pub struct SimDriver<'r> {
    sim: Simulation,
    schedule: PublishSchedule,
    watchdog: Watchdog,
    ir: IrCalibration,
    recorder: Option<&'r mut Recorder>,
    dt: f64,
    tick: u64,
    commanded: WheelSpeeds,
    mode: Mode,
    /// Physics already integrated into the current tick (a command that arrived mid-tick), s.
    partial_s: f64,
    mid_tick_outcome: Option<Outcome>,
}

impl<'r> SimDriver<'r> {
    /// The driver of `sim`, the robot standing still; `ir` converts the recorded readings.
    pub fn new(sim: Simulation, ir: IrCalibration, mut recorder: Option<&'r mut Recorder>) -> Self {
        if let Some(recorder) = recorder.as_deref_mut() {
            recorder.moving = (0..sim.world().len()).filter(|&i| sim.world().is_moving(i)).collect();
        }
        let scenario = sim.scenario();
        let timeout_s = scenario.physics.command_timeout_ms / 1e3;
        Self {
            schedule: PublishSchedule::of(scenario),
            watchdog: Watchdog { timeout_s, last_command_s: 0.0, tripped: false, stops_ms: Vec::new() },
            dt: 1.0 / scenario.physics.rate_hz,
            sim,
            ir,
            recorder,
            tick: 0,
            commanded: [0.0; 3],
            mode: Mode::Waiting,
            partial_s: 0.0,
            mid_tick_outcome: None,
        }
    }

    pub fn sim(&mut self) -> &mut Simulation {
        &mut self.sim
    }

    pub fn schedule(&self) -> PublishSchedule {
        self.schedule
    }

    /// Applies a wheel command from `into_tick_s` into the current tick: the previous command
    /// drives the physics until then (`None`: before the run starts, no physics).
    pub fn apply(&mut self, command: &WheelCommand, into_tick_s: Option<f64>) {
        if let Some(into_tick_s) = into_tick_s
            && self.mid_tick_outcome.is_none()
            && into_tick_s > self.partial_s
        {
            self.mid_tick_outcome = self.sim.advance(&self.commanded, into_tick_s - self.partial_s);
            self.partial_s = into_tick_s;
        }
        self.watchdog.last_command_s = self.sim.time_s();
        self.mode = Mode::from_wire(command.mode).unwrap_or(Mode::InvalidInput);
        self.commanded =
            if command.wheel_rad_s.iter().all(|w| w.is_finite()) { command.wheel_rad_s } else { [0.0; 3] };
    }

    /// The mode of the newest command applied.
    pub fn mode(&self) -> Mode {
        self.mode
    }

    /// One physics tick against `side`; the report once the run's outcome is decided.
    pub fn tick<S: ControlSide>(&mut self, side: &mut S) -> Result<Option<Report>, S::Error> {
        let tick = self.tick;
        self.tick += 1;
        let ir = tick.is_multiple_of(self.schedule.ir_every).then(|| self.sim.read_ir());
        let pose = tick.is_multiple_of(self.schedule.pose_every).then(|| self.sim.measured_pose());
        let readings = Readings { tick, time_s: self.sim.time_s(), ir, pose };
        side.publish(&readings)?;
        side.answers(&readings, &mut |command, into_tick_s| self.apply(command, Some(into_tick_s)))?;
        if self.watchdog.must_stop(self.sim.time_s(), self.dt) {
            self.commanded = [0.0; 3];
        }
        if let Some(recorder) =
            self.recorder.as_deref_mut().filter(|_| tick.is_multiple_of(self.schedule.record_every))
        {
            let report = side.report(&readings, self.sim.time_s());
            recorder.push(self.sim.row(&self.commanded, self.mode, report.target, report.reported, &self.ir));
            if !recorder.moving.is_empty() {
                recorder.moving_positions.push(self.sim.world().moving_positions());
            }
            recorder.push_memory(report.memory);
        }
        let outcome = match self.mid_tick_outcome.take() {
            Some(outcome) => Some(outcome),
            None => self.sim.advance(&self.commanded, (self.dt - self.partial_s).max(0.0)),
        };
        self.partial_s = 0.0;
        Ok(outcome.map(|outcome| Report {
            watchdog_stops_ms: self.watchdog.stops_ms.clone(),
            ..self.sim.report(outcome)
        }))
    }

    /// Ticks against `side` until the run's outcome.
    pub fn run<S: ControlSide>(&mut self, side: &mut S) -> Result<Report, S::Error> {
        loop {
            if let Some(report) = self.tick(side)? {
                return Ok(report);
            }
        }
    }
}
