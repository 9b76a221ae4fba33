//! The guarded strategy: the default, beyond the handout. It remembers what the beams saw
//! ([`obstacle_memory`](crate::obstacle_memory)), drives the omnidirectional base in any
//! direction while turning its densest sensor fan toward the direction of travel, follows
//! boundaries with a progress condition to leave traps, and runs every command through the
//! [`safety`](crate::safety) layer.
//!
//! # Phases
//! - **Scan** (cold start, empty memory): rotate in place through `cold_start_scan_rad` before
//!   translating, so a restart next to an obstacle sees it first. The six beams are at most 90°
//!   apart, so a quarter turn sweeps every direction.
//! - **Go to goal**: translate toward the goal, or the free direction nearest to it (within
//!   `max_deflection_rad`). Every such direction has a positive component toward the goal, so
//!   the distance to the goal ρ (Eq. 4.1) only decreases in this phase. Within `arrive_radius_m`
//!   the heading is held and the position controller v = k·(goal − position) is holonomic.
//! - **Follow boundary**: when no direction within `max_deflection_rad` of the goal is free (a
//!   wall across the way, the bottom of a U), keep the boundary on the side the free direction
//!   was nearest, at `follow_clearance_m`. Leave only once ρ is `progress_margin_m` below its
//!   value where following began and a direction toward the goal is free again (the progress
//!   condition of Bug2 / TangentBug). Each following episode therefore ends closer to the goal
//!   than the previous one began: no limit cycle between the phases. Beyond Bug2, for a world
//!   that moves: an episode also ends after [`FOLLOW_GIVE_UP_M`] along the boundary.
//! - **Reached**: within `controller.goal_tolerance_m`, held until `controller.goal_release_m`.
//!
//! The robot keeps sensor S_3 (60°) on the direction of travel: its neighbours S_2 and S_4 then
//! look 30° to either side, S_1 and S_5 abeam and S_0 behind, so the 60° blind cone between S_4
//! and S_5 of the handout's forward driving is never where the robot goes.
//!
//! Positions are an α-filter of the measured pose predicted with the commanded velocity through
//! the motor lag ([`motion_estimate`](crate::motion_estimate)): with pose noise the goal
//! tolerance is judged on the estimate, not on one noisy sample.

use std::f64::consts::{FRAC_PI_2, FRAC_PI_6, PI};

use nalgebra::{Point2, Rotation2, Vector2};
use serde::{Deserialize, Serialize};

use crate::avoidance::Distances;
use crate::boundary_following::{SWEEP_STEP_RAD, Side, Surroundings, SweepStep, moves_at_all};
use crate::config::{ConfigError, require_positive_at_most, require_within};
use crate::controller::PolarError;
use crate::cycle::{Controller, ControllerState, Diagnostics, Mode, Step};
use crate::frames::{Pose, SENSOR_ANGLES_RAD, wrap_angle};
use crate::kinematics::WheelSpeeds;
use crate::motion_estimate::{PoseFilter, VelocityEstimator};
use crate::obstacle_memory::Neighbourhood;
use crate::safety::{back_off, limit};
use crate::sensor_health::{SensorHealth, SensorSet};

/// The sensor kept on the direction of travel in the open: S_3, the middle of the three
/// 30°-spaced beams S_2, S_3, S_4.
pub const LEAD_SENSOR: usize = 3;
/// Passing an obstacle on the right, S_2 leads: S_3 and S_4 then look 30° and 60° to the right,
/// where the obstacle is. On the left, S_4 leads, with S_3 and S_2 on that side. With S_3 in
/// the lead, the 40° blind sector between S_4 and S_5 would face the obstacle being passed.
pub const LEAD_SENSOR_OBSTACLE_RIGHT: usize = 2;
pub const LEAD_SENSOR_OBSTACLE_LEFT: usize = 4;

/// Which sensor leads.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub enum Lead {
    /// [`LEAD_SENSOR`].
    #[default]
    Middle,
    /// [`LEAD_SENSOR_OBSTACLE_LEFT`].
    ObstacleLeft,
    /// [`LEAD_SENSOR_OBSTACLE_RIGHT`].
    ObstacleRight,
}

impl Lead {
    /// The leading sensor: this lead's, or with it `faulty`, the first working one of its
    /// neighbours (toward the obstacle's side first), so that a working sensor always looks
    /// where the robot goes.
    pub fn sensor(self, faulty: SensorSet) -> usize {
        let order = match self {
            Lead::Middle => [LEAD_SENSOR, LEAD_SENSOR_OBSTACLE_RIGHT, LEAD_SENSOR_OBSTACLE_LEFT],
            // S_5 and S_1 are the next beams beyond S_4 and S_2, 60° on.
            Lead::ObstacleLeft => [LEAD_SENSOR_OBSTACLE_LEFT, LEAD_SENSOR, 5],
            Lead::ObstacleRight => [LEAD_SENSOR_OBSTACLE_RIGHT, LEAD_SENSOR, 1],
        };
        order.into_iter().find(|&i| !faulty.contains(i)).unwrap_or(order[0])
    }

    /// θ_{S_i} of the leading sensor (Table 4.1), radians.
    pub fn sensor_angle_rad(self, faulty: SensorSet) -> f64 {
        SENSOR_ANGLES_RAD[self.sensor(faulty)]
    }
}
/// An obstacle point within this distance of the centre decides which sensor leads, metres.
pub const SIDE_DECIDING_RANGE_M: f64 = 0.30;
/// Up to this heading error from the lead sensor's ideal, the robot translates at full speed;
/// beyond, it slows linearly toward none at [`ZERO_SPEED_HEADING_ERROR_RAD`], but not below
/// [`MIN_TURNING_SPEED_FRACTION`].
pub const FULL_SPEED_HEADING_ERROR_RAD: f64 = FRAC_PI_6;
/// 90°: the lead sensor then looks across the direction of travel.
pub const ZERO_SPEED_HEADING_ERROR_RAD: f64 = FRAC_PI_2;
pub const MIN_TURNING_SPEED_FRACTION: f64 = 0.2;
/// A search for the way toward the goal sweeps up to a half turn on each side: the two sides
/// together try every direction.
pub const GOAL_SWEEP_RAD: f64 = PI;
/// A following sweep turns from its start (turned [`FOLLOW_TURN_IN_RAD`] in toward the
/// boundary) through all but the last 18° of a full turn: a full turn would end on the start
/// direction again, already found blocked.
pub const FOLLOW_SWEEP_RAD: f64 = 1.9 * PI;
/// Backing away with no direction free, the robot moves at this fraction of `max_speed_m_s`:
/// the way back is checked only for moving at all, not for the body's width over a distance,
/// so slowly, for the safety layer and the next readings to catch what lies there.
pub const ESCAPE_SPEED_FRACTION: f64 = 0.25;
/// While following, each cycle's sweep starts this far toward the boundary from the previous
/// direction of travel, so the robot wraps around convex corners.
pub const FOLLOW_TURN_IN_RAD: f64 = PI / 3.0;
/// The deflection side changes only when the other side is better by this much, radians.
pub const SIDE_HYSTERESIS_RAD: f64 = PI / 9.0;
/// Squeezing through a narrow way must save at least this much deflection, radians (30°).
pub const SQUEEZE_GAIN_RAD: f64 = FRAC_PI_6;
/// A narrow way is looked for in steps of 2.5°, up to 45° either side of the goal.
pub const SQUEEZE_STEP_RAD: f64 = PI / 72.0;
pub const SQUEEZE_MAX_DEFLECTION_RAD: f64 = PI / 4.0;
/// A beam this close to a narrow way's direction must see through it, radians (20°).
pub const SQUEEZE_SEEN_RAD: f64 = PI / 9.0;
/// A narrow way must be free for this many body diameters beyond the look-ahead (or to the
/// goal): through a gap between two walls it is, into a dead end it is not.
pub const SQUEEZE_THROUGH_BODIES: f64 = 2.0;
/// A following episode ends after this much travel along the boundary, metres, and going to
/// the goal begins anew (and with it, if the way is still blocked, a new episode measured from
/// where the robot then is). Around standing obstacles the progress condition ends every episode
/// well before (the longest boundary of the shipped sweeps' traps is under 2 m); a person who
/// blocked the way where an episode began can leave the robot a progress condition that no
/// boundary left standing meets.
pub const FOLLOW_GIVE_UP_M: f64 = 4.0;
/// A following episode may leave only for a deflection this much smaller than the largest.
pub const LEAVE_HYSTERESIS_RAD: f64 = PI / 12.0;

/// The direction searches' steps, their rotations computed once (the controller holds them).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SearchSteps {
    /// [`SWEEP_STEP_RAD`], around an obstacle or along a boundary.
    pub boundary: SweepStep,
    /// [`SQUEEZE_STEP_RAD`], for a narrow way.
    pub squeeze: SweepStep,
}

impl Default for SearchSteps {
    fn default() -> Self {
        Self { boundary: SweepStep::new(SWEEP_STEP_RAD), squeeze: SweepStep::new(SQUEEZE_STEP_RAD) }
    }
}

/// `[avoidance.guarded]`: the guarded strategy's motion.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct GuardedConfig {
    /// The control loop's period, seconds (default 0.01): the core has no clock, it counts
    /// cycles. `detourd` and `detour-sim` set it from `[loop] rate_hz`; a value given here is
    /// replaced by theirs.
    pub cycle_period_s: f64,
    /// Translation speed limit, m/s (default 0.35, near the wheel limit of 0.36 m/s).
    pub max_speed_m_s: f64,
    /// Within this clearance of a remembered point the robot moves at most `close_speed_m_s`,
    /// metres (default 0.10): more readings per centimetre where a surface not yet seen would
    /// matter.
    pub close_clearance_m: f64,
    /// Speed limit close to obstacles, m/s (default 0.2).
    pub close_speed_m_s: f64,
    /// Gain of the holonomic position controller v = k·(goal − position), 1/s (default 3).
    pub arrive_gain_per_s: f64,
    /// Within this distance of the goal the heading is held (Mode `arrive`), metres
    /// (default 0.05).
    pub arrive_radius_m: f64,
    /// Heading gain ω = k·(θ_desired − θ), 1/s (default 6).
    pub turn_gain_per_s: f64,
    /// Largest commanded turn rate, rad/s (default 4).
    pub max_turn_rate_rad_s: f64,
    /// Rotation in place after a cold start, before the first translation, radians
    /// (default π/2: the largest angle between two beams).
    pub cold_start_scan_rad: f64,
    /// While translating, the heading sways this far either side of the lead sensor's ideal,
    /// radians (default π/12 = 15°), so the beams sweep the 10° gaps between them and the wider
    /// ones beside; 0 turns the sway off.
    pub sway_amplitude_rad: f64,
    /// Period of the sway, seconds (default 0.6).
    pub sway_period_s: f64,
    /// How far ahead the way to the goal must be free, metres (default 0.20).
    pub look_ahead_m: f64,
    /// Clearance each side of the body the way to the goal must leave, metres (default 0.035),
    /// narrowing to `avoidance.safety.stop_margin_m` over the last `look_ahead_m` to the goal.
    pub pass_margin_m: f64,
    /// Clearance each side of the body when squeezing through a way too narrow for
    /// `pass_margin_m`, metres (default 0.015; at least `avoidance.safety.stop_margin_m`).
    pub squeeze_margin_m: f64,
    /// Clearance kept to a followed boundary, metres (default 0.05).
    pub follow_clearance_m: f64,
    /// How far ahead the way along a boundary must be free, metres (default 0.12).
    pub follow_look_ahead_m: f64,
    /// Largest angle between the direction of travel and the goal before the robot follows the
    /// boundary instead, radians (default 5π/12 = 75°).
    pub max_deflection_rad: f64,
    /// How much closer to the goal than where following began the robot must be to leave the
    /// boundary, metres (default 0.01).
    pub progress_margin_m: f64,
    /// Weight of a new pose measurement in the position estimate, in (0, 1] (default 0.05; 1
    /// uses the measured pose as it is).
    pub pose_filter_gain: f64,
}

impl Default for GuardedConfig {
    fn default() -> Self {
        Self {
            cycle_period_s: 0.01,
            max_speed_m_s: 0.35,
            close_clearance_m: 0.10,
            close_speed_m_s: 0.2,
            arrive_gain_per_s: 3.0,
            arrive_radius_m: 0.05,
            turn_gain_per_s: 6.0,
            max_turn_rate_rad_s: 4.0,
            cold_start_scan_rad: FRAC_PI_2,
            sway_amplitude_rad: PI / 12.0,
            sway_period_s: 0.6,
            look_ahead_m: 0.20,
            pass_margin_m: 0.035,
            squeeze_margin_m: 0.015,
            follow_clearance_m: 0.05,
            follow_look_ahead_m: 0.12,
            max_deflection_rad: 5.0 * PI / 12.0,
            progress_margin_m: 0.01,
            pose_filter_gain: 0.05,
        }
    }
}

impl GuardedConfig {
    pub fn validate(&self) -> Result<(), ConfigError> {
        let key = |name: &str| format!("avoidance.guarded.{name}");
        for (name, value) in [
            ("cycle_period_s", self.cycle_period_s),
            ("max_speed_m_s", self.max_speed_m_s),
            ("close_clearance_m", self.close_clearance_m),
            ("close_speed_m_s", self.close_speed_m_s),
            ("arrive_gain_per_s", self.arrive_gain_per_s),
            ("arrive_radius_m", self.arrive_radius_m),
            ("turn_gain_per_s", self.turn_gain_per_s),
            ("max_turn_rate_rad_s", self.max_turn_rate_rad_s),
            ("look_ahead_m", self.look_ahead_m),
            ("pass_margin_m", self.pass_margin_m),
            ("squeeze_margin_m", self.squeeze_margin_m),
            ("follow_clearance_m", self.follow_clearance_m),
            ("follow_look_ahead_m", self.follow_look_ahead_m),
            ("progress_margin_m", self.progress_margin_m),
            ("sway_period_s", self.sway_period_s),
        ] {
            // Positive and at most 1000 (m, m/s, s, 1/s): loose, but no product in the cycle
            // can then overflow.
            require_positive_at_most(&key(name), value, 1e3)?;
        }
        require_within(key("cold_start_scan_rad"), self.cold_start_scan_rad, 0.0..=2.0 * PI, "rad")?;
        if !(self.max_deflection_rad > LEAVE_HYSTERESIS_RAD && self.max_deflection_rad < FRAC_PI_2) {
            return Err(ConfigError::new(
                key("max_deflection_rad"),
                format!(
                    "must be in ({LEAVE_HYSTERESIS_RAD:.3}, π/2): beyond π/2 the robot could move away from the goal without following a boundary, got {}",
                    self.max_deflection_rad
                ),
            ));
        }
        require_within(
            key("sway_amplitude_rad"),
            self.sway_amplitude_rad,
            0.0..=FULL_SPEED_HEADING_ERROR_RAD,
            "rad",
        )?;
        require_positive_at_most(&key("pose_filter_gain"), self.pose_filter_gain, 1.0)
    }
}

/// The strategy's phase, kept from cycle to cycle.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub enum Phase {
    /// Cold start: rotating in place before the first translation.
    #[default]
    Scan,
    GoToGoal,
    /// Keeping the boundary on `side`; began `hit_distance_m` from the goal, with the memory's
    /// odometer at `from_odometer_m`.
    FollowBoundary {
        side: Side,
        hit_distance_m: f64,
        from_odometer_m: f64,
    },
    Reached,
}

/// What the guarded strategy remembers besides the obstacle points.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct GuardedState {
    pub phase: Phase,
    /// Rotation accumulated by the cold-start scan, radians.
    pub scan_turned_rad: f64,
    /// Direction of the scan's rotation (+1 counter-clockwise), 0 before it starts.
    pub scan_sign: f64,
    /// Heading at the previous cycle, radians.
    pub last_theta: Option<f64>,
    /// Estimated position, base frame.
    pub position_estimate: PoseFilter,
    /// Estimated velocity, base frame (the commanded one through the motor lag), m/s.
    pub velocity_estimate: VelocityEstimator,
    /// Direction of travel at the last cycle, base frame, radians.
    pub travel_rad: f64,
    /// The side last passed an obstacle on while going to the goal.
    pub deflection_side: Side,
    /// The sensor kept on the direction of travel.
    pub lead: Lead,
    /// Which sensors are dead or stuck.
    pub health: SensorHealth,
    /// The last command sent, rad/s: the next differs by `robot.max_wheel_accel_rad_s2` per
    /// second at most ([`ControllerState::sent`]).
    pub sent: WheelSpeeds,
}

/// The heading's oscillation about the lead sensor's ideal while translating: the beams sweep
/// the sectors between them, so what lies ahead between two beams is seen before the body gets
/// there (a wall's end a few centimetres beside the direction of travel is between S_3's cone
/// and its neighbours' for the whole approach without it).
#[derive(Debug, Clone, Copy, Default, PartialEq)]
struct Sway {
    /// Offset from the ideal heading, radians.
    offset_rad: f64,
    /// Its rate of change, rad/s.
    rate_rad_s: f64,
}

impl Sway {
    fn at(g: &GuardedConfig, time_s: f64) -> Self {
        let w = 2.0 * PI / g.sway_period_s;
        let phase = w * time_s;
        Self {
            offset_rad: g.sway_amplitude_rad * phase.sin(),
            rate_rad_s: g.sway_amplitude_rad * w * phase.cos(),
        }
    }
}

/// What the strategy sees this cycle.
struct Situation<'a> {
    /// Remembered points near the robot, relative to its centre.
    near: &'a [Vector2<f64>],
    /// The nearest of them.
    nearest: Option<Vector2<f64>>,
    /// This cycle's readings.
    distances: &'a Distances,
    /// The sensors whose readings are ignored.
    faulty: SensorSet,
    /// The heading sway to add this cycle.
    sway: Sway,
    /// The memory's odometer, metres.
    odometer_m: f64,
    /// The pose, with the estimated position.
    pose: &'a Pose,
    goal: &'a Point2<f64>,
}

/// This cycle's intent before the safety layer.
struct Intent {
    mode: Mode,
    /// Requested velocity, base frame, m/s.
    velocity: Vector2<f64>,
    /// Requested turn rate, rad/s.
    omega: f64,
    target: Point2<f64>,
}

/// The intent as the wheels will carry it out.
struct Command {
    wheels: WheelSpeeds,
    /// The safety layer's factor on the intended velocity, in [0, 1].
    speed_scale: f64,
    /// The velocity asked of the wheels (before their saturation), base frame, m/s.
    velocity: Vector2<f64>,
}

/// One cycle of the guarded strategy from valid distances, pose and goal.
pub fn step(
    controller: &Controller,
    state: &mut ControllerState,
    distances: &Distances,
    diagnostics: Diagnostics,
    pose: &Pose,
    goal: &Point2<f64>,
) -> Step {
    let cfg = controller.config();
    let g = &cfg.avoidance.guarded;
    let dt = g.cycle_period_s;
    let s = &mut state.guarded;
    let position =
        s.position_estimate.update(pose.position(), s.velocity_estimate.displacement(dt), g.pose_filter_gain);
    let here = Pose::new(position.x, position.y, pose.theta);
    state.memory.advance(s.velocity_estimate.travelled_m(dt));
    let mut near = Neighbourhood::new(neighbourhood_radius_m(controller));
    let faulty = s.health.check_readings(distances, &here, controller.health_limits()).any();
    let contradicting = state.memory.observe(distances, faulty, &here, controller.beams(), &mut near);
    let sensor_faults = s.health.contradicted(contradicting, controller.health_limits());

    let sway = Sway::at(g, state.memory.cycle() as f64 * dt);
    let faulty = sensor_faults.any();
    let at = Situation {
        near: near.offsets(),
        nearest: near.nearest(),
        distances,
        faulty,
        sway,
        odometer_m: state.memory.odometer_m(),
        pose: &here,
        goal,
    };
    let intent = plan(controller, s, &at);
    s.last_theta = Some(pose.theta);
    let command = command(controller, s, &near, &intent, pose.theta);

    let diagnostics = Diagnostics {
        mode: intent.mode,
        error: PolarError::toward(&here, &intent.target),
        target: intent.target,
        v: command.velocity.norm(),
        omega: intent.omega,
        clearance_m: near.nearest_distance_m().map(|r| r - cfg.robot.body_radius_m),
        speed_scale: command.speed_scale,
        sensor_faults,
        ..diagnostics
    };
    Step { wheels: command.wheels, diagnostics }
}

/// How far from the robot's centre the strategy looks at remembered points, metres: the body,
/// the farther of the look-ahead and the safety layer's reach at full speed, and the clearance
/// kept to a boundary. No search and no speed limit of this cycle is decided by a point beyond.
fn neighbourhood_radius_m(controller: &Controller) -> f64 {
    let cfg = controller.config();
    let g = &cfg.avoidance.guarded;
    cfg.robot.body_radius_m
        + g.look_ahead_m.max(cfg.avoidance.safety.reach_m(g.max_speed_m_s))
        + g.follow_clearance_m
}

/// The intent through the safety layer and the wheels' limits, `theta` the measured heading;
/// the velocity estimate follows what the saturated wheels will do.
fn command(
    controller: &Controller,
    s: &mut GuardedState,
    near: &Neighbourhood,
    intent: &Intent,
    theta: f64,
) -> Command {
    let cfg = controller.config();
    let kinematics = controller.kinematics();
    let speed_scale = limit(
        near.offsets(),
        &intent.velocity,
        cfg.robot.body_radius_m,
        kinematics.sure_deceleration_m_s2(),
        &cfg.avoidance.safety,
    );
    let velocity = back_off(
        near.offsets(),
        &(intent.velocity * speed_scale),
        cfg.robot.body_radius_m,
        cfg.avoidance.memory.beam_half_angle_deg.to_radians(),
        &cfg.avoidance.safety,
    );
    let robot_frame = Rotation2::new(-theta) * velocity;
    let wanted = kinematics.saturate(kinematics.robot_wheels(robot_frame.x, robot_frame.y, intent.omega));
    let wheels = kinematics.limit_acceleration(wanted, &s.sent, cfg.avoidance.guarded.cycle_period_s);
    s.sent = wheels;
    let commanded = kinematics.forward(&wheels, theta).xy();
    s.velocity_estimate.follow(
        commanded,
        cfg.avoidance.guarded.cycle_period_s,
        cfg.avoidance.safety.motor_lag_s,
    );
    Command { wheels, speed_scale, velocity }
}

/// The phase machine: what to do this cycle, and the next phase.
fn plan(controller: &Controller, s: &mut GuardedState, at: &Situation<'_>) -> Intent {
    let g = &controller.config().avoidance.guarded;
    let to_goal = at.goal - at.pose.position();
    let rho = to_goal.norm();
    let goal_rad = to_goal.y.atan2(to_goal.x);
    if at_goal(controller, s.phase, rho) {
        s.phase = Phase::Reached;
        return Intent { mode: Mode::GoalReached, velocity: Vector2::zeros(), omega: 0.0, target: *at.goal };
    }
    if let Some(turn) = scan(g, s, at, goal_rad) {
        return turn;
    }
    if matches!(s.phase, Phase::Scan | Phase::Reached) {
        s.phase = Phase::GoToGoal;
    }
    let ways = Ways::new(controller, at, rho, goal_rad);
    // The way toward the goal, once searched this cycle (the searches are pure: when they run
    // changes nothing but the cost).
    let mut way_to_goal = None;
    if let Phase::FollowBoundary { side, hit_distance_m, from_odometer_m } = s.phase {
        // The way matters only once the progress condition holds: searched only then, and kept
        // for going to the goal below.
        if rho < hit_distance_m - g.progress_margin_m {
            way_to_goal = Some(ways.toward_goal(s.deflection_side));
        }
        let given_up = at.odometer_m - from_odometer_m > FOLLOW_GIVE_UP_M;
        if !given_up && !leaves_boundary(g, at, way_to_goal.flatten()) {
            return follow_boundary(controller, s, at, &ways, side);
        }
        s.phase = Phase::GoToGoal;
    }
    let way = way_to_goal.unwrap_or_else(|| ways.toward_goal(s.deflection_side));
    go_to_goal(controller, s, at, &ways, way)
}

/// Whether the goal holds the robot: within `controller.goal_tolerance_m`, or once reached,
/// within `controller.goal_release_m` (the hysteresis keeps pose noise from restarting it).
fn at_goal(controller: &Controller, phase: Phase, rho: f64) -> bool {
    let c = &controller.config().controller;
    rho <= if phase == Phase::Reached { c.goal_release_m } else { c.goal_tolerance_m }
}

/// The cold-start scan: turning in place, toward the goal's side, until `cold_start_scan_rad`
/// has been swept, so that a restart next to an obstacle sees it before translating. `None`
/// outside the scan and once it is done.
fn scan(g: &GuardedConfig, s: &mut GuardedState, at: &Situation<'_>, goal_rad: f64) -> Option<Intent> {
    if s.phase != Phase::Scan {
        return None;
    }
    if let Some(last) = s.last_theta {
        s.scan_turned_rad += wrap_angle(at.pose.theta - last).abs();
    }
    if s.scan_turned_rad < g.cold_start_scan_rad {
        if s.scan_sign == 0.0 {
            let toward = wrap_angle(goal_rad - s.lead.sensor_angle_rad(at.faulty) - at.pose.theta);
            s.scan_sign = if toward < 0.0 { -1.0 } else { 1.0 };
        }
        let omega = s.scan_sign * g.max_turn_rate_rad_s;
        return Some(Intent { mode: Mode::Scan, velocity: Vector2::zeros(), omega, target: *at.goal });
    }
    None
}

/// Whether a following episode ends this cycle: nothing is near any more, or the progress
/// condition held and `way` toward the goal is free within the largest deflection less
/// [`LEAVE_HYSTERESIS_RAD`] (so that it does not begin again at once).
fn leaves_boundary(g: &GuardedConfig, at: &Situation<'_>, way: Option<Way>) -> bool {
    at.near.is_empty() || way.is_some_and(|w| w.deviation_rad <= g.max_deflection_rad - LEAVE_HYSTERESIS_RAD)
}

/// Going to the goal along `way`. A way deflected beyond `max_deflection_rad` begins a following
/// episode, which takes its first step in this cycle: where it begins, its progress condition
/// cannot hold, and the points that blocked the way are near, so it would not end at once.
fn go_to_goal(
    controller: &Controller,
    s: &mut GuardedState,
    at: &Situation<'_>,
    ways: &Ways<'_>,
    way: Option<Way>,
) -> Intent {
    let g = &controller.config().avoidance.guarded;
    match way {
        Some(way) if way.deviation_rad <= g.max_deflection_rad => approach(controller, s, at, &way, ways.rho),
        Some(way) => {
            // The boundary is on the side away from the sweep that found the way round.
            s.phase = Phase::FollowBoundary {
                side: way.side,
                hit_distance_m: ways.rho,
                from_odometer_m: at.odometer_m,
            };
            s.deflection_side = way.side;
            follow_boundary(controller, s, at, ways, way.side)
        }
        None => escape(controller, at),
    }
}

/// Translating along `way`, `rho` from the goal: at a speed the position controller
/// v = k·(goal − position) allows, slow through a narrow way, and within `arrive_radius_m`
/// with the heading held.
fn approach(
    controller: &Controller,
    s: &mut GuardedState,
    at: &Situation<'_>,
    way: &Way,
    rho: f64,
) -> Intent {
    let g = &controller.config().avoidance.guarded;
    if way.deviation_rad > 0.0 {
        s.deflection_side = way.side;
    }
    let limit = if way.squeezed { g.close_speed_m_s } else { g.max_speed_m_s };
    let speed = limit.min(g.arrive_gain_per_s * rho);
    if rho <= g.arrive_radius_m {
        s.travel_rad = way.angle_rad;
        return Intent {
            mode: Mode::Arrive,
            velocity: unit(way.angle_rad) * speed,
            omega: 0.0,
            target: *at.goal,
        };
    }
    travel(controller, s, at, Mode::GoToGoal, way.angle_rad, speed)
}

/// One cycle along the boundary on `side`: the first direction free for
/// `follow_look_ahead_m`, swept away from the boundary from [`FOLLOW_TURN_IN_RAD`] inside the
/// last direction of travel.
fn follow_boundary(
    controller: &Controller,
    s: &mut GuardedState,
    at: &Situation<'_>,
    ways: &Ways<'_>,
    side: Side,
) -> Intent {
    let g = &controller.config().avoidance.guarded;
    let start = s.travel_rad - side.sweep_sign() * FOLLOW_TURN_IN_RAD;
    let along = |half_width_m: f64| {
        let step = &ways.steps.boundary;
        ways.around.first_free_direction(
            start,
            side,
            FOLLOW_SWEEP_RAD,
            half_width_m,
            g.follow_look_ahead_m,
            step,
        )
    };
    // Inside a pocket narrower than the following clearance allows (a U a few centimetres
    // wider than the body), follow at the squeeze margin rather than stop.
    match along(body_half_width(controller, g.follow_clearance_m))
        .or_else(|| along(ways.squeeze_half_width_m))
    {
        Some(angle) => travel(controller, s, at, Mode::FollowBoundary, angle, g.max_speed_m_s),
        None => escape(controller, at),
    }
}

/// A free direction toward the goal found by a search.
#[derive(Debug, Clone, Copy)]
struct Way {
    /// The side the search swept toward (the boundary is on the other).
    side: Side,
    /// |angle − goal direction|, radians.
    deviation_rad: f64,
    /// The direction, base frame, radians.
    angle_rad: f64,
    /// Free only at the squeeze margin.
    squeezed: bool,
}

/// One cycle's searches for a way toward the goal, over the remembered points near the robot,
/// with the widths and lengths they need for the distance ρ to the goal.
struct Ways<'a> {
    around: Surroundings<'a>,
    steps: &'a SearchSteps,
    /// This cycle's readings and pose, to tell whether a beam sees through a narrow way.
    at: &'a Situation<'a>,
    rho: f64,
    /// The goal's direction, base frame, radians.
    goal_rad: f64,
    /// Half-width of the body with the comfortable margin, metres.
    pass_half_width_m: f64,
    /// How far the way toward the goal must be free, metres.
    horizon_m: f64,
    /// Half-width of the body with the squeeze margin, metres.
    squeeze_half_width_m: f64,
    /// How far a narrow way must be free, metres.
    through_m: f64,
    /// A beam reading at least this far sees through a narrow way (`max_hit_distance_m`).
    open_m: f64,
}

impl<'a> Ways<'a> {
    fn new(controller: &'a Controller, at: &'a Situation<'a>, rho: f64, goal_rad: f64) -> Self {
        let cfg = controller.config();
        let g = &cfg.avoidance.guarded;
        // The margin each side narrows toward the stop margin as the goal nears: a goal closer to
        // a wall than `pass_margin_m` is still reachable, slowly, under the safety layer.
        let horizon = rho.min(g.look_ahead_m);
        let stop = cfg.avoidance.safety.stop_margin_m;
        let pass =
            body_half_width(controller, stop + (g.pass_margin_m - stop).max(0.0) * horizon / g.look_ahead_m);
        // A gap a few centimetres wider than the body fails the comfortable margin, all the more
        // as the beams' arcs make it look narrower from afar: when squeezing through it saves at
        // least SQUEEZE_GAIN_RAD of deflection, the robot takes it, slowly, with
        // `squeeze_margin_m` a side.
        let squeeze = body_half_width(controller, g.squeeze_margin_m.min(pass - cfg.robot.body_radius_m));
        // A narrow way counts only if it leads through: free for a body length beyond the
        // look-ahead (or to the goal), as a gap between two walls is, and the way into a pocket
        // is not.
        let through = rho.min(g.look_ahead_m + SQUEEZE_THROUGH_BODIES * 2.0 * cfg.robot.body_radius_m);
        Self {
            around: Surroundings::new(at.near),
            steps: controller.search_steps(),
            at,
            rho,
            goal_rad,
            pass_half_width_m: pass,
            horizon_m: horizon,
            squeeze_half_width_m: squeeze,
            through_m: through,
            open_m: cfg.avoidance.memory.max_hit_distance_m,
        }
    }

    /// The way toward the goal: the comfortable one, or a narrow way that saves at least
    /// [`SQUEEZE_GAIN_RAD`] of deflection and that a beam sees through; `preferred` is the side
    /// last passed an obstacle on.
    fn toward_goal(&self, preferred: Side) -> Option<Way> {
        let way = self.comfortable(preferred);
        // No way at all deviates by as much as any can.
        let deviation = way.map_or(PI, |w| w.deviation_rad);
        // A narrow way is taken only while a beam sees through it (`seen_open`): with no beam
        // reading that far, whatever the search found would be refused, so it does not run.
        let sees_open = self
            .at
            .distances
            .iter()
            .enumerate()
            .any(|(i, &d)| d >= self.open_m && !self.at.faulty.contains(i));
        if deviation <= SQUEEZE_GAIN_RAD || !sees_open {
            return way;
        }
        self.narrow(preferred, deviation).or(way)
    }

    /// The way toward the goal at the comfortable margin, on the `preferred` side unless the
    /// other deflects less by [`SIDE_HYSTERESIS_RAD`]: the side does not flip on noise.
    fn comfortable(&self, preferred: Side) -> Option<Way> {
        let search = |side: Side, sweep_rad: f64| {
            self.swept_from_goal(
                side,
                sweep_rad,
                self.pass_half_width_m,
                self.horizon_m,
                &self.steps.boundary,
            )
        };
        // The other side wins only by SIDE_HYSTERESIS_RAD, so it is searched no further than that.
        match search(preferred, GOAL_SWEEP_RAD) {
            Some(way) if way.deviation_rad <= SIDE_HYSTERESIS_RAD => Some(way),
            Some(way) => search(preferred.other(), way.deviation_rad - SIDE_HYSTERESIS_RAD).or(Some(way)),
            None => search(preferred.other(), GOAL_SWEEP_RAD),
        }
    }

    /// The narrow way, on either side, that deflects least and by at most `deviation` less
    /// [`SQUEEZE_GAIN_RAD`], if a beam sees through it.
    fn narrow(&self, preferred: Side, deviation: f64) -> Option<Way> {
        let sweep_rad = (deviation - SQUEEZE_GAIN_RAD).min(SQUEEZE_MAX_DEFLECTION_RAD);
        let search = |side: Side| {
            self.swept_from_goal(
                side,
                sweep_rad,
                self.squeeze_half_width_m,
                self.through_m,
                &self.steps.squeeze,
            )
        };
        search(preferred)
            .into_iter()
            .chain(search(preferred.other()))
            .min_by(|a, b| a.deviation_rad.total_cmp(&b.deviation_rad))
            .filter(|w| seen_open(self.at, w.angle_rad, self.open_m))
            .map(|w| Way { squeezed: true, ..w })
    }

    /// The first direction free for `needed_m` at `half_width_m`, swept from the goal's toward
    /// `side` through at most `max_sweep_rad`.
    fn swept_from_goal(
        &self,
        side: Side,
        max_sweep_rad: f64,
        half_width_m: f64,
        needed_m: f64,
        step: &SweepStep,
    ) -> Option<Way> {
        self.around
            .first_free_direction(self.goal_rad, side, max_sweep_rad, half_width_m, needed_m, step)
            .map(|angle_rad| Way {
                side,
                deviation_rad: wrap_angle(angle_rad - self.goal_rad).abs(),
                angle_rad,
                squeezed: false,
            })
    }
}

/// Whether a working beam within [`SQUEEZE_SEEN_RAD`] of `angle` (base frame) reads beyond
/// `range_m` this cycle: a narrow way is taken only while the robot sees through it, so the
/// mouth of a pocket whose far side is in view is not mistaken for a gap.
fn seen_open(at: &Situation<'_>, angle: f64, range_m: f64) -> bool {
    SENSOR_ANGLES_RAD.iter().zip(at.distances).enumerate().any(|(i, (sensor, &d))| {
        d >= range_m
            && !at.faulty.contains(i)
            && wrap_angle(at.pose.theta + sensor - angle).abs() <= SQUEEZE_SEEN_RAD
    })
}

fn unit(angle: f64) -> Vector2<f64> {
    Vector2::new(angle.cos(), angle.sin())
}

fn body_half_width(controller: &Controller, margin_m: f64) -> f64 {
    controller.config().robot.body_radius_m + margin_m
}

/// Translate along `angle` at up to `speed`, turning the lead sensor onto the direction of
/// travel (swayed by `sway_rad`), slower while the heading is far from it.
fn travel(
    controller: &Controller,
    s: &mut GuardedState,
    at: &Situation<'_>,
    mode: Mode,
    angle: f64,
    speed: f64,
) -> Intent {
    let g = &controller.config().avoidance.guarded;
    s.travel_rad = angle;
    s.lead = lead(at.nearest, angle, s.lead);
    let heading_error = wrap_angle(angle - s.lead.sensor_angle_rad(at.faulty) - at.pose.theta);
    let swayed = heading_error + at.sway.offset_rad;
    // The sway's own rate is fed forward: through the heading gain alone the heading would lag
    // the sway and swing through about half of it.
    let omega = (g.turn_gain_per_s * swayed + at.sway.rate_rad_s)
        .clamp(-g.max_turn_rate_rad_s, g.max_turn_rate_rad_s);
    let slow = (ZERO_SPEED_HEADING_ERROR_RAD - heading_error.abs())
        / (ZERO_SPEED_HEADING_ERROR_RAD - FULL_SPEED_HEADING_ERROR_RAD);
    let speed = speed * slow.clamp(MIN_TURNING_SPEED_FRACTION, 1.0);
    let nearest = at.nearest.map_or(f64::INFINITY, |q| q.norm()) - controller.config().robot.body_radius_m;
    let speed = if nearest < g.close_clearance_m { speed.min(g.close_speed_m_s) } else { speed };
    let target = if mode == Mode::GoToGoal {
        *at.goal
    } else {
        at.pose.position() + unit(angle) * g.follow_look_ahead_m
    };
    Intent { mode, velocity: unit(angle) * speed, omega, target }
}

/// The sensor to lead with along `angle`: the side of the nearest point within
/// [`SIDE_DECIDING_RANGE_M`]; the previous one while that point is ahead or behind.
fn lead(nearest: Option<Vector2<f64>>, angle: f64, previous: Lead) -> Lead {
    match nearest.filter(|q| q.norm() <= SIDE_DECIDING_RANGE_M) {
        None => Lead::Middle,
        Some(q) => {
            let bearing = wrap_angle(q.y.atan2(q.x) - angle);
            if (SIDE_ZONE_MIN_RAD..=PI - SIDE_ZONE_MIN_RAD).contains(&bearing) {
                Lead::ObstacleLeft
            } else if (-PI + SIDE_ZONE_MIN_RAD..=-SIDE_ZONE_MIN_RAD).contains(&bearing) {
                Lead::ObstacleRight
            } else {
                previous
            }
        }
    }
}

/// A point within this angle of straight ahead or behind is on neither side, radians.
const SIDE_ZONE_MIN_RAD: f64 = PI / 18.0;

/// No direction is free: back away from the nearest point, slowly, turning to look around.
fn escape(controller: &Controller, at: &Situation<'_>) -> Intent {
    let g = &controller.config().avoidance.guarded;
    let away = at.nearest.map_or(Vector2::zeros(), |q| -q.normalize());
    let free = moves_at_all(at.near, at.nearest, &away, controller.config().robot.body_radius_m);
    let velocity = if free { away * (ESCAPE_SPEED_FRACTION * g.max_speed_m_s) } else { Vector2::zeros() };
    Intent { mode: Mode::Escape, velocity, omega: g.max_turn_rate_rad_s, target: *at.goal }
}
