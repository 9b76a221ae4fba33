//! The whole control cycle as one function of plain data: the state, raw IR readings, pose and
//! goal in; the state advanced in place, wheel angular velocities and diagnostics out. No I/O,
//! no clock, no allocation: the result depends on the arguments alone. The daemon calls it once
//! a period, the in-process simulation calls the very same function.
//!
//! The state is advanced in place rather than returned: it holds the obstacle memory (8 KiB),
//! and a new state by value would cost three copies of it a cycle, a tenth to a fifth of `step`
//! (docs/benchmarks.md §1).
//!
//! ```
//! use detour_core::config::CoreConfig;
//! use detour_core::cycle::{Controller, ControllerState, Mode, step};
//! use detour_core::frames::Pose;
//! use nalgebra::Point2;
//! let controller = Controller::new(CoreConfig::default()).unwrap();
//! let mut state = ControllerState::default();
//! let out = step(&controller, &mut state, &[0; 6], &Pose::default(), Some(&Point2::new(0.7, 1.0)));
//! // A cold start with the default (guarded) strategy: it first turns in place to look around.
//! assert_eq!(out.diagnostics.mode, Mode::Scan);
//! assert!(out.wheels.iter().any(|w| *w != 0.0));
//! ```

use std::f64::consts::FRAC_PI_3;

use nalgebra::Point2;

use crate::avoidance::{Distances, Risk, Strategy, temporary_goal};
use crate::config::{ConfigError, CoreConfig};
use crate::controller::{Direction, PolarError};
use crate::frames::{Pose, SENSOR_ANGLES_RAD, SENSOR_COUNT, SensorFrames, wrap_angle};
use crate::guarded::{GuardedState, SearchSteps};
use crate::kinematics::{Kinematics, WheelSpeeds};
use crate::obstacle_memory::{BeamModel, ObstacleMemory};
use crate::sensor_health::{HealthLimits, SensorFaults};

/// What the step chose to do this cycle. The daemon's loop reports it with modes of its own
/// (stale inputs, overruns, shutdown): the wire enum is the contract's (`detour-interface`).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Hash)]
pub enum Mode {
    /// No goal yet: the wheels are held at zero.
    #[default]
    Waiting,
    /// Driving toward the final goal (Eq. 4.1–4.3, 4.12–4.13).
    GoToGoal,
    /// At risk of collision (Eq. 4.4): driving toward the temporary goal (Eq. 4.7–4.11).
    Avoid,
    /// At risk and no sensor reads collision-free: rotating in place toward the widest gap.
    Escape,
    /// Within the goal tolerance: stopped.
    GoalReached,
    /// A sample that failed validation reached the cycle: stopped.
    InvalidInput,
    /// (Guarded) keeping a boundary on one side until the progress condition lets it go.
    FollowBoundary,
    /// (Guarded) cold start: rotating in place to look around before translating.
    Scan,
    /// (Guarded) near the goal: holonomic position control, heading held.
    Arrive,
}

/// What the cycle remembers from one period to the next.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct ControllerState {
    /// Collision risk with the hysteresis of Eq. (4.4)–(4.5).
    pub risk: Risk,
    /// The temporary goal (x̄, ȳ) in the base frame while avoiding.
    pub temporary_goal: Option<Point2<f64>>,
    /// Driving direction toward the current target.
    pub direction: Direction,
    /// Whether the goal was reached (held until ρ exceeds the release distance).
    pub goal_reached: bool,
    /// (Guarded) the remembered obstacle points; empty after a cold start.
    pub memory: ObstacleMemory,
    /// (Guarded) phase, estimates and the boundary being followed.
    pub guarded: GuardedState,
}

impl ControllerState {
    /// Tells the state the command the caller actually sent, when it is not the step's (a loop
    /// holding the robot on stale inputs or overruns sends zero): the guarded strategy's next
    /// command changes from it within `robot.max_wheel_accel_rad_s2`.
    pub fn sent(&mut self, wheels: WheelSpeeds) {
        self.guarded.sent = wheels;
    }
}

/// What the cycle computed, for status messages, logs and recordings. Always finite.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Diagnostics {
    pub mode: Mode,
    /// d_0 … d_5 from Eq. (4.15), metres (zero when the readings were invalid).
    pub distances: Distances,
    /// min_i d_i, metres.
    pub min_distance_m: f64,
    /// ρ, α, β toward the active target (final goal, or temporary goal while avoiding).
    pub error: PolarError,
    /// ρ toward the final goal, metres (zero without a goal).
    pub goal_distance_m: f64,
    /// The active target in the base frame: the goal, or (x̄, ȳ) while avoiding.
    pub target: Point2<f64>,
    /// v and ω of Eq. (4.12)–(4.13) after the obstacle veto, m/s and rad/s.
    pub v: f64,
    pub omega: f64,
    /// How many sensors read collision-free.
    pub free_sensors: u8,
    /// (Guarded) the body's clearance to the nearest seen or remembered point, metres (`None`
    /// without one nearby, and always with the handout's strategy).
    pub clearance_m: Option<f64>,
    /// (Guarded) the factor in [0, 1] the safety layer applied to the requested velocity (1 when
    /// it did not act, and always with the handout's strategy).
    pub speed_scale: f64,
    /// (Guarded) the sensors found dead or stuck ([`sensor_health`](crate::sensor_health)),
    /// whose readings this cycle ignored (none with the handout's strategy).
    pub sensor_faults: SensorFaults,
}

/// One cycle's result (the state it advanced is the caller's).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Step {
    /// Wheel angular velocities to execute, rad/s, already saturated.
    pub wheels: WheelSpeeds,
    pub diagnostics: Diagnostics,
}

impl Step {
    /// A zero command in `mode`.
    pub fn hold(mode: Mode, pose: &Pose) -> Step {
        Step {
            wheels: [0.0; 3],
            diagnostics: Diagnostics {
                mode,
                distances: [0.0; SENSOR_COUNT],
                min_distance_m: 0.0,
                error: PolarError { rho: 0.0, alpha: 0.0, beta: 0.0 },
                goal_distance_m: 0.0,
                target: if pose.is_finite() { pose.position() } else { Point2::origin() },
                v: 0.0,
                omega: 0.0,
                free_sensors: 0,
                clearance_m: None,
                speed_scale: 1.0,
                sensor_faults: SensorFaults::default(),
            },
        }
    }
}

/// A validated [`CoreConfig`] with everything derived from it computed once: the sensor frames
/// H_{S_i}^R, the beams as the obstacle memory sees them, the direction searches' steps and the
/// wheel matrices.
#[derive(Debug, Clone, PartialEq)]
pub struct Controller {
    config: CoreConfig,
    frames: SensorFrames,
    beams: BeamModel,
    health_limits: HealthLimits,
    search_steps: SearchSteps,
    kinematics: Kinematics,
}

/// Translation is vetoed while a sensor that reads d_i ≤ d_min looks within this angle of the
/// direction of travel: the temporary goal is a sum, and a sum of free directions can still
/// point between two of them at a blocked one.
pub const TRAVEL_VETO_HALF_ANGLE_RAD: f64 = FRAC_PI_3;

impl Controller {
    pub fn new(config: CoreConfig) -> Result<Self, ConfigError> {
        config.controller.validate()?;
        config.avoidance.validate()?;
        let ir = &config.ir;
        crate::config::require_positive_at_most("ir.c1", ir.c1, 100.0)?;
        crate::config::require_positive_at_most("ir.c2", ir.c2, 10.0)?;
        crate::config::require_positive_at_most("ir.min_distance_m", ir.min_distance_m, 10.0)?;
        if !(ir.max_distance_m > ir.min_distance_m && ir.max_distance_m <= 10.0) {
            return Err(ConfigError::new(
                "ir.max_distance_m",
                "must be larger than ir.min_distance_m and at most 10 m",
            ));
        }
        if ir.max_distance_m < config.avoidance.d_free_m {
            return Err(ConfigError::new(
                "ir.max_distance_m",
                "must be at least avoidance.d_free_m, or no sensor could ever read collision-free",
            ));
        }
        let frames = SensorFrames::new(config.robot.sensor_ring_radius_m);
        Ok(Self {
            beams: BeamModel::new(
                &frames,
                &config.avoidance.memory,
                config.ir.min_distance_m,
                config.avoidance.guarded.cycle_period_s,
            ),
            health_limits: HealthLimits::new(
                config.avoidance.memory.max_hit_distance_m,
                config.avoidance.guarded.cycle_period_s,
            ),
            search_steps: SearchSteps::default(),
            frames,
            kinematics: Kinematics::new(config.robot)?,
            config,
        })
    }

    pub fn config(&self) -> &CoreConfig {
        &self.config
    }

    pub fn frames(&self) -> &SensorFrames {
        &self.frames
    }

    /// The beams as the obstacle memory sees them.
    pub fn beams(&self) -> &BeamModel {
        &self.beams
    }

    /// What the sensor check needs of the configuration.
    pub fn health_limits(&self) -> &HealthLimits {
        &self.health_limits
    }

    /// The guarded strategy's direction-search steps.
    pub fn search_steps(&self) -> &SearchSteps {
        &self.search_steps
    }

    pub fn kinematics(&self) -> &Kinematics {
        &self.kinematics
    }
}

/// One control cycle: `state` advanced by the readings, pose and goal; wheel speeds and
/// diagnostics out. Invalid input or a missing goal give a zero command and leave the state as
/// it was; a reached goal gives a zero command. The configured [`Strategy`] decides the rest:
/// the handout's Section 4.1 or the guarded strategy ([`crate::guarded::step`]). A result that
/// would not be finite becomes a zero command in mode `invalid-input` and leaves a cold start:
/// the state it advanced is not trusted.
pub fn step(
    controller: &Controller,
    state: &mut ControllerState,
    raw_ir: &[u16; SENSOR_COUNT],
    pose: &Pose,
    goal: Option<&Point2<f64>>,
) -> Step {
    let cfg = &controller.config;
    let mut distances = [0.0; SENSOR_COUNT];
    for (d, &raw) in distances.iter_mut().zip(raw_ir) {
        match cfg.ir.distance(raw) {
            Ok(value) => *d = value,
            Err(_) => return Step::hold(Mode::InvalidInput, pose),
        }
    }
    let goal = match goal {
        Some(g) if g.coords.iter().all(|c| c.is_finite()) && pose.is_finite() => g,
        Some(_) => return Step::hold(Mode::InvalidInput, pose),
        None => return Step::hold(Mode::Waiting, pose),
    };
    let min_distance_m = distances.iter().copied().fold(f64::INFINITY, f64::min);
    let goal_error = PolarError::toward(pose, goal);
    let diagnostics = Diagnostics {
        mode: Mode::GoToGoal,
        distances,
        min_distance_m,
        error: goal_error,
        goal_distance_m: goal_error.rho,
        target: *goal,
        v: 0.0,
        omega: 0.0,
        free_sensors: distances.iter().filter(|&&d| d >= cfg.avoidance.d_free_m).count() as u8,
        clearance_m: None,
        speed_scale: 1.0,
        sensor_faults: SensorFaults::default(),
    };
    let step = match cfg.avoidance.strategy {
        Strategy::Handout => handout_step(controller, state, &distances, diagnostics, pose),
        Strategy::Guarded => crate::guarded::step(controller, state, &distances, diagnostics, pose, goal),
    };
    if is_finite_and_saturated(&step, state, controller) {
        step
    } else {
        *state = ControllerState::default();
        Step::hold(Mode::InvalidInput, pose)
    }
}

/// The algorithm of Section 4.1, from valid distances, pose and goal.
///
/// 1. collision risk (Eq. 4.4–4.5);
/// 2. the target: the goal, or the temporary goal (Eq. 4.7–4.11) while at risk;
/// 3. (v, ω) from Eq. (4.12)–(4.13);
/// 4. wheel speeds by inverse kinematics of ṗ = [v cos θ, v sin θ, ω]^T, saturated.
fn handout_step(
    controller: &Controller,
    state: &mut ControllerState,
    distances: &Distances,
    mut diagnostics: Diagnostics,
    pose: &Pose,
) -> Step {
    let cfg = &controller.config;
    let min_distance_m = diagnostics.min_distance_m;
    let risk = state.risk.update(min_distance_m, &cfg.avoidance);
    let goal_error = diagnostics.error;

    let release =
        if state.goal_reached { cfg.controller.goal_release_m } else { cfg.controller.goal_tolerance_m };
    let goal_reached = goal_error.rho <= release;
    (state.risk, state.goal_reached) = (risk, goal_reached);
    if goal_reached {
        diagnostics.mode = Mode::GoalReached;
        state.direction = Direction::Forward;
        return Step { wheels: [0.0; 3], diagnostics };
    }

    state.temporary_goal =
        avoidance_target(controller, state.temporary_goal, risk, distances, min_distance_m, pose);
    let (v, omega) = match (state.temporary_goal, risk) {
        (Some(target), _) => {
            let error = PolarError::toward(pose, &target);
            state.direction = state.direction.update(&error);
            diagnostics.mode = Mode::Avoid;
            diagnostics.error = error;
            diagnostics.target = target;
            cfg.controller.gains().control(&error, state.direction)
        }
        (None, Risk::AtRisk) => {
            diagnostics.mode = Mode::Escape;
            (0.0, cfg.controller.k_alpha * widest_gap_angle(distances))
        }
        (None, Risk::Clear) => {
            state.direction = state.direction.update(&goal_error);
            cfg.controller.gains().control(&goal_error, state.direction)
        }
    };
    let v = if travel_is_blocked(distances, v, cfg.avoidance.d_min_m) { 0.0 } else { v };
    diagnostics.v = v;
    diagnostics.omega = omega;
    let wheels = controller.kinematics.saturate(controller.kinematics.unicycle_wheels(v, omega));
    Step { wheels, diagnostics }
}

/// The last line of defence: whether a step's command and diagnostics (and the temporary goal it
/// left) are finite and its wheels within the limit. [`step`] turns a step that is not into a
/// zero command in mode `invalid-input`, and resets the state it advanced, which is not trusted,
/// to a cold start. Validation bounds every input so this never fires in the daemon; it makes
/// "the cycle emits only finite, saturated commands" true for any input at all (1e300 goals,
/// poses or gains, whose ρ or ρ·k overflow to infinity).
fn is_finite_and_saturated(step: &Step, state: &ControllerState, controller: &Controller) -> bool {
    let limit = controller.kinematics.geometry().max_wheel_speed_rad_s;
    let d = &step.diagnostics;
    let finite = [
        d.min_distance_m,
        d.error.rho,
        d.error.alpha,
        d.error.beta,
        d.goal_distance_m,
        d.v,
        d.omega,
        d.speed_scale,
    ]
    .iter()
    .chain(d.clearance_m.iter())
    .chain(d.target.coords.iter())
    .chain(state.temporary_goal.iter().flat_map(|t| t.coords.iter()))
    .all(|x| x.is_finite());
    finite && step.wheels.iter().all(|w| w.abs() <= limit)
}

/// The temporary goal (x̄, ȳ) to pursue this cycle, if any, given the one pursued so far.
///
/// The handout changes the goal "temporarily until the obstacle is cleared". Recomputed every
/// cycle in the robot frame, the temporary goal turns with the robot and is never reached; and
/// released as soon as Eq. (4.5) holds, it leaves the robot 2 cm from the obstacle facing it, so
/// go-to-goal and avoidance alternate at the hysteresis band. Here the temporary goal is a point
/// of the base frame, computed by Eq. (4.7) whenever Eq. (4.4) holds (or the robot is at risk
/// without one), and pursued until reached: only then is the obstacle taken as cleared.
fn avoidance_target(
    controller: &Controller,
    latched: Option<Point2<f64>>,
    risk: Risk,
    distances: &Distances,
    min_distance_m: f64,
    pose: &Pose,
) -> Option<Point2<f64>> {
    let cfg = &controller.config.avoidance;
    let reached = |t: &Point2<f64>| (t - pose.position()).norm() <= cfg.temporary_goal_reached_m;
    let latched = latched.filter(|t| !reached(t));
    let fresh_needed = min_distance_m <= cfg.d_min_m || (risk == Risk::AtRisk && latched.is_none());
    if fresh_needed {
        temporary_goal(distances, &controller.frames, pose, cfg).map(|t| t.base_frame).or(latched)
    } else {
        latched
    }
}

/// θ_{S_i} of the sensor with the largest reading: the way out when nothing reads free.
fn widest_gap_angle(distances: &Distances) -> f64 {
    let widest = (0..SENSOR_COUNT).fold(0, |best, i| if distances[i] > distances[best] { i } else { best });
    SENSOR_ANGLES_RAD[widest]
}

/// Whether driving at `v` along x_R would head into a sensor direction that reads ≤ d_min.
fn travel_is_blocked(distances: &Distances, v: f64, d_min_m: f64) -> bool {
    let travel = if v >= 0.0 { 0.0 } else { std::f64::consts::PI };
    v != 0.0
        && distances
            .iter()
            .zip(SENSOR_ANGLES_RAD)
            .any(|(&d, angle)| d <= d_min_m && wrap_angle(angle - travel).abs() <= TRAVEL_VETO_HALF_ANGLE_RAD)
}
