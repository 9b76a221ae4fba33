//! One simulated run: world, robot body, sensors and the referee that decides the outcome.
//! The real-time IPC driver and the in-process runner both advance the same [`Simulation`].

use detour_control::config::DaemonConfig;
use detour_control::control_loop::{ControlLoop, LoopSettings};
use detour_control::memory_ports::MemoryPorts;
use detour_core::cycle::Mode;
use detour_core::frames::{Pose, SENSOR_COUNT};
use detour_core::kinematics::{Kinematics, RobotGeometry, WheelSpeeds};
use detour_interface::exit::ExitCode;
use detour_interface::messages::{Goal, IrSample, PoseSample};
use detour_viz::ControllerView;
use nalgebra::Point2;
use rand::SeedableRng;
use rand::rngs::StdRng;
use rand_distr::{Distribution, Normal};
use serde::Serialize;

use crate::physics::Robot;
use crate::record::{MemorySnapshot, Recorder, Reported, Row};
use crate::scenario::Scenario;
use crate::sensors::IrSensors;
use crate::world::World;

/// Demo 4.1's acceptance box: ±1 cm in x and in y.
pub const GOAL_BOX_M: f64 = 0.01;
/// The robot counts as settled after this long below the speed thresholds, seconds.
pub const SETTLE_S: f64 = 0.5;
const SETTLED_SPEED_M_S: f64 = 0.002;
const SETTLED_TURN_RAD_S: f64 = 0.02;

/// How a run ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Outcome {
    /// Settled inside the ±1 cm goal box.
    Reached,
    /// The body touched an obstacle.
    Collision,
    /// Neither within the scenario's timeout.
    Timeout,
}

impl Outcome {
    /// The process exit code of `detour-sim run` for this outcome.
    pub fn exit_code(self) -> ExitCode {
        match self {
            Outcome::Reached => ExitCode::Ok,
            Outcome::Collision => ExitCode::Collision,
            Outcome::Timeout => ExitCode::Timeout,
        }
    }
}

/// The result of a run, printed as JSON by `--json`.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Report {
    pub scenario: String,
    pub outcome: Outcome,
    pub final_x: f64,
    pub final_y: f64,
    pub final_theta: f64,
    /// Euclidean distance from the final position to the goal, metres.
    pub final_error_m: f64,
    /// Simulated seconds until the outcome.
    pub time_s: f64,
    pub collisions: u32,
    /// Closest approach of the robot body to any obstacle, metres (null without obstacles).
    pub min_clearance_m: Option<f64>,
    /// Length of the path the robot's centre travelled, metres.
    pub path_length_m: f64,
    /// For each time the command watchdog stopped the wheels: simulated milliseconds from the
    /// last command received to the stop (live runs only).
    pub watchdog_stops_ms: Vec<f64>,
}

/// The world of one run and everything measured in it.
pub struct Simulation {
    scenario: Scenario,
    world: World,
    robot: Robot,
    sensors: IrSensors,
    body_radius_m: f64,
    pose_noise: Option<(Normal<f64>, Normal<f64>)>,
    rng: StdRng,
    time_s: f64,
    settled_for_s: f64,
    min_clearance_m: f64,
    path_length_m: f64,
    collisions: u32,
    last_ir: [u16; SENSOR_COUNT],
}

impl Simulation {
    pub fn new(
        scenario: &Scenario,
        geometry: RobotGeometry,
    ) -> Result<Self, detour_core::config::ConfigError> {
        let kinematics = Kinematics::new(geometry)?;
        let start = Pose::new(scenario.start.x, scenario.start.y, scenario.start.theta);
        let s = &scenario.sensors;
        let noise = |sd: f64| Normal::new(0.0, sd).expect("validated noise");
        let world = scenario.world();
        let mut simulation = Self {
            scenario: scenario.clone(),
            robot: Robot::new(kinematics, scenario.physics.motor_time_constant_s, start),
            sensors: IrSensors::new(
                geometry.sensor_ring_radius_m,
                s.beam_half_angle_deg.to_radians(),
                s.noise_raw,
                s.seed,
            ),
            body_radius_m: geometry.body_radius_m,
            pose_noise: (s.pose_noise_m > 0.0 || s.pose_noise_rad > 0.0)
                .then(|| (noise(s.pose_noise_m), noise(s.pose_noise_rad))),
            rng: StdRng::seed_from_u64(s.seed.wrapping_add(0x5eed)),
            time_s: 0.0,
            settled_for_s: 0.0,
            min_clearance_m: world.clearance(&start.position(), geometry.body_radius_m),
            path_length_m: 0.0,
            collisions: 0,
            last_ir: [0; SENSOR_COUNT],
            world,
        };
        simulation.last_ir = simulation.sensors.read(&simulation.world, &start);
        Ok(simulation)
    }

    pub fn scenario(&self) -> &Scenario {
        &self.scenario
    }

    pub fn time_s(&self) -> f64 {
        self.time_s
    }

    pub fn pose(&self) -> Pose {
        self.robot.pose
    }

    pub fn goal(&self) -> Point2<f64> {
        Point2::new(self.scenario.goal.x, self.scenario.goal.y)
    }

    /// Integrates one physics step under `commanded` and returns the outcome once decided.
    pub fn advance(&mut self, commanded: &WheelSpeeds, dt: f64) -> Option<Outcome> {
        let before = self.robot.pose.position();
        self.robot.advance(commanded, dt);
        self.path_length_m += (self.robot.pose.position() - before).norm();
        self.time_s += dt;
        let clearance = self.world.clearance(&self.robot.pose.position(), self.body_radius_m);
        self.min_clearance_m = self.min_clearance_m.min(clearance);
        if clearance < 0.0 {
            self.collisions += 1;
            return Some(Outcome::Collision);
        }
        let (speed, turn) = self.robot.speed();
        let offset = self.robot.pose.position() - self.goal();
        let in_box = offset.x.abs() <= GOAL_BOX_M && offset.y.abs() <= GOAL_BOX_M;
        let still = speed < SETTLED_SPEED_M_S && turn < SETTLED_TURN_RAD_S;
        self.settled_for_s = if in_box && still { self.settled_for_s + dt } else { 0.0 };
        if self.settled_for_s >= SETTLE_S {
            return Some(Outcome::Reached);
        }
        (self.time_s >= self.scenario.timeout_s).then_some(Outcome::Timeout)
    }

    /// Samples the six IR sensors (and keeps the reading for [`Self::row`]).
    pub fn read_ir(&mut self) -> [u16; SENSOR_COUNT] {
        self.last_ir = self.sensors.read(&self.world, &self.robot.pose);
        self.last_ir
    }

    /// The pose as the driver reports it: ground truth plus the scenario's pose noise.
    pub fn measured_pose(&mut self) -> Pose {
        let p = self.robot.pose;
        match &self.pose_noise {
            Some((xy, th)) => Pose::new(
                p.x + xy.sample(&mut self.rng),
                p.y + xy.sample(&mut self.rng),
                p.theta + th.sample(&mut self.rng),
            ),
            None => p,
        }
    }

    /// A recording row for the current instant: what the controller did (`commanded`, `mode`,
    /// `target`, `controller`) and what the world looked like.
    pub fn row(
        &self,
        commanded: &WheelSpeeds,
        mode: Mode,
        target: Point2<f64>,
        controller: Option<Reported>,
        ir: &detour_core::ir_calibration::IrCalibration,
    ) -> Row {
        Row {
            time_s: self.time_s,
            pose: self.robot.pose,
            wheels: *commanded,
            mode,
            distances: self.last_ir.map(|raw| ir.distance(raw).unwrap_or(f64::NAN)),
            target,
            controller,
        }
    }

    pub fn report(&self, outcome: Outcome) -> Report {
        let p = self.robot.pose;
        Report {
            scenario: self.scenario.name.clone(),
            outcome,
            final_x: p.x,
            final_y: p.y,
            final_theta: p.theta,
            final_error_m: (p.position() - self.goal()).norm(),
            time_s: self.time_s,
            collisions: self.collisions,
            min_clearance_m: self.min_clearance_m.is_finite().then_some(self.min_clearance_m),
            path_length_m: self.path_length_m,
            watchdog_stops_ms: Vec::new(),
        }
    }
}

/// The simulated clock of an in-process run starts here, so that every timestamp is positive.
const IN_PROCESS_START_NS: u64 = 1_000_000_000;

/// Runs a scenario in this process, faster than real time, through the daemon's own loop:
/// physics at the scenario's rate, IR and pose published into in-memory ports at their rates,
/// and [`ControlLoop::cycle`] at `[loop] rate_hz` on the simulated clock — so validation,
/// staleness and goal handling are exactly those of `detourd`. The goal is published once at
/// the start, as the live driver does.
pub fn run_in_process(
    scenario: &Scenario,
    config: &DaemonConfig,
    recorder: Option<&mut Recorder>,
) -> Result<Report, detour_core::config::ConfigError> {
    run_in_process_with_restarts(scenario, config, recorder, &[])
}

/// [`run_in_process`] with the daemon restarted at each of `restarts_s` (simulated seconds): the
/// loop and everything it remembered (controller state, obstacle memory, inputs) are thrown away
/// and a fresh [`ControlLoop`] takes over from the robot's pose, as a restarted `detourd` does.
/// Its ports start empty but for the goal, which a restarted daemon receives again from the
/// channel's history (the driver that published it is still attached).
pub fn run_in_process_with_restarts(
    scenario: &Scenario,
    config: &DaemonConfig,
    mut recorder: Option<&mut Recorder>,
    restarts_s: &[f64],
) -> Result<Report, detour_core::config::ConfigError> {
    let mut sim = Simulation::new(scenario, config.robot)?;
    let controller = config.controller()?;
    let fresh_loop = || ControlLoop::new(controller.clone(), LoopSettings::from_config(config), None);
    let mut control = fresh_loop();
    let mut ports = MemoryPorts::default();
    let physics_hz = scenario.physics.rate_hz;
    let every = |rate_hz: f64| ((physics_hz / rate_hz).round() as u64).max(1);
    let (loop_every, ir_every, pose_every) = (
        every(config.control_loop.rate_hz),
        every(scenario.sensors.ir_rate_hz),
        every(scenario.sensors.pose_rate_hz),
    );
    let record_every = every(100.0);
    let period_s = 1.0 / config.control_loop.rate_hz;
    let dt = 1.0 / physics_hz;
    let goal = sim.goal();
    let published_goal = Goal { seq: 1, timestamp_ns: IN_PROCESS_START_NS, x: goal.x, y: goal.y };
    ports.goal.push(published_goal);
    let restart_ticks: Vec<u64> = restarts_s.iter().map(|t| (t * physics_hz).round() as u64).collect();
    let (mut wheels, mut mode, mut target) = ([0.0; 3], Mode::Waiting, goal);
    for tick in 0u64.. {
        let now_ns = IN_PROCESS_START_NS + (tick as f64 * 1e9 / physics_hz).round() as u64;
        if tick > 0 && restart_ticks.contains(&tick) {
            control = fresh_loop();
            ports = MemoryPorts::default();
            ports.goal.push(published_goal);
        }
        let seq = |every: u64| tick / every + 1;
        if tick.is_multiple_of(ir_every) {
            ports.ir.push(IrSample {
                seq: seq(ir_every),
                timestamp_ns: now_ns,
                raw: sim.read_ir(),
                reserved: 0,
            });
        }
        if tick.is_multiple_of(pose_every) {
            let p = sim.measured_pose();
            ports.pose.push(PoseSample {
                seq: seq(pose_every),
                timestamp_ns: now_ns,
                x: p.x,
                y: p.y,
                theta: p.theta,
            });
        }
        if tick.is_multiple_of(loop_every) {
            let command = control.cycle(now_ns, &mut ports);
            wheels = command.wheel_rad_s;
            mode = control.mode();
            target = control.last_step().map_or(goal, |s| s.diagnostics.target);
        }
        if let Some(r) = recorder.as_deref_mut().filter(|_| tick.is_multiple_of(record_every)) {
            let controller = ControllerView::from_status(&control.status(now_ns)).map(|view| Reported {
                view,
                loop_stats: None,
                at_s: sim.time_s(),
            });
            r.push(sim.row(&wheels, mode, target, controller, &config.ir));
            r.push_memory(MemorySnapshot::of(sim.time_s(), &control.state().memory, period_s));
        }
        if let Some(outcome) = sim.advance(&wheels, dt) {
            return Ok(sim.report(outcome));
        }
    }
    unreachable!("the timeout ends every run")
}
