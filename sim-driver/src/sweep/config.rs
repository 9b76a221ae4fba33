//! The sweep file: the ranges each run's scenario is drawn from, and the drawing, which is
//! deterministic for a run seed whatever thread draws it.

use std::f64::consts::PI;
use std::path::Path;

use nalgebra::{Point2, Rotation2, Vector2};
use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};
use serde::{Deserialize, Serialize};

use crate::scenario::{GoalPoint, PhysicsSettings, Scenario, SensorSettings, Start};
use crate::sensors::IrFault;
use crate::world::{Motion, MotionMode, Obstacle, World, WorldObstacle};

/// Why a sweep file cannot be used.
#[derive(Debug, thiserror::Error)]
pub enum SweepFileError {
    #[error("cannot read the sweep file {path}: {source}; check the path given with --sweep")]
    Read { path: String, source: std::io::Error },
    #[error("sweep file {origin}: {message}; docs/robustness.md lists its keys")]
    Parse { origin: String, message: String },
    #[error("sweep file {origin}: {problem}")]
    Invalid { origin: String, problem: Invalid },
}

/// A sweep file's value that parses but makes no sense; the message says what to write.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum Invalid {
    #[error("`{key}` must be [low, high] with 0 < low <= high")]
    PositiveRange { key: &'static str },
    #[error("`{key}` must be [low, high] with 0 <= low <= high")]
    NonNegativeRange { key: &'static str },
    #[error("`obstacle_count` must be [low, high] with low <= high")]
    ObstacleCount,
    #[error("`shapes`: unknown shape {shape:?}; use {}", SHAPES.join(", "))]
    UnknownShape { shape: String },
    #[error("`shapes` must name at least one shape")]
    NoShapes,
    #[error("`{key}` must be [low, high] with {low} <= low <= high <= {high}")]
    Within { key: &'static str, low: f64, high: f64 },
    #[error("`{key}` must be [low, high] with low <= high")]
    Count { key: &'static str },
    #[error("`{key}`: unknown {what} {name:?}; use {}", choices.join(", "))]
    Unknown { key: &'static str, what: &'static str, name: String, choices: &'static [&'static str] },
}

/// An inclusive range `[low, high]` to draw from uniformly.
pub type Range = [f64; 2];

/// The sweep file: ranges to draw each run's scenario from. Every key is optional.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SweepConfig {
    /// Number of runs (default 500; `--runs` overrides).
    pub runs: usize,
    /// Seed of the whole sweep (default 1); run i uses seed `seed · 1 000 003 + i`.
    pub seed: u64,
    /// Simulated seconds before a run is a timeout (default 60).
    pub timeout_s: f64,
    /// Number of obstacles, inclusive (default [1, 3]).
    pub obstacle_count: [usize; 2],
    /// Shapes to draw from (default the three primitives: `circle`, `box`, `wall`). Two composite
    /// shapes may be added: `u`, three walls open toward the start (a trap), and `gap`, two walls
    /// across the way with a gap between them.
    pub shapes: Vec<String>,
    /// Circle radius, metres (default [0.03, 0.15]).
    pub circle_radius_m: Range,
    /// Box side lengths, metres (default [0.05, 0.30]).
    pub box_side_m: Range,
    /// Wall length, metres (default [0.2, 0.6]).
    pub wall_length_m: Range,
    /// Obstacle centre: fraction of the way from start to goal (default [0.25, 0.75]).
    pub along: Range,
    /// Obstacle centre: offset across the start-to-goal line, metres (default [-0.2, 0.2]).
    pub across_m: Range,
    /// Start heading, radians (default [-π, π]).
    pub start_theta_rad: Range,
    /// Goal distance from the start (the origin), metres (default [0.8, 1.5]).
    pub goal_distance_m: Range,
    /// Goal bearing from the start, radians (default [0, π/2]).
    pub goal_bearing_rad: Range,
    /// IR noise, raw counts (default [0, 10]).
    pub noise_raw: Range,
    /// IR beam half-angle, degrees (default [8, 12]; [10, 10] is a fixed ±10° beam). Drawn
    /// from a stream of its own, so the obstacles stay those of a fixed beam.
    pub beam_half_angle_deg: Range,
    /// Pose noise on x and y, standard deviation, metres (default [0, 0]).
    pub pose_noise_m: Range,
    /// Pose noise on θ, standard deviation, radians (default [0, 0]).
    pub pose_noise_rad: Range,
    /// Inner width of a `u`, metres (default [0.30, 0.50]).
    pub u_width_m: Range,
    /// Depth of a `u`, metres (default [0.25, 0.45]).
    pub u_depth_m: Range,
    /// Angle between a `u`'s opening and the direction to the start, radians (default [-0.5, 0.5]).
    pub u_opening_rad: Range,
    /// Width of a `gap`, metres (default [0.28, 0.40]: the body's diameter plus 8 to 20 cm).
    pub gap_width_m: Range,
    /// Length of each wall beside a `gap`, metres (default [0.3, 0.6]).
    pub gap_wall_length_m: Range,
    /// Angle of a `gap`'s walls from square across the start-to-goal line, radians
    /// (default [-0.3, 0.3]).
    pub gap_angle_rad: Range,
    /// Number of walkers, moving discs, inclusive (default [0, 0]: none).
    pub walker_count: [usize; 2],
    /// Routes a walker may take (default both): `crossing`, across the start-to-goal line and
    /// on beyond it, or `along`, beside the line (`walker_beside_m`) between the two fractions
    /// of the way of `walker_along`, toward the goal or toward the start; each back and forth.
    pub walker_routes: Vec<String>,
    /// Walker radius, metres (default [0.05, 0.12]).
    pub walker_radius_m: Range,
    /// Walker speed, m/s (default [0.05, 0.25]).
    pub walker_speed_m_s: Range,
    /// Where a crossing walker crosses the line, drawn from this range, and where an `along`
    /// walker's route ends: fractions of the way from start to goal (default [0.2, 0.8]).
    pub walker_along: Range,
    /// How far from the line a crossing walker starts, and goes on beyond it, metres
    /// (default [0.4, 0.8]).
    pub walker_offset_m: Range,
    /// A crossing walker's angle from square across the line, radians (default [-0.5, 0.5]).
    pub walker_angle_rad: Range,
    /// How far beside the line an `along` walker walks, metres (default [-0.1, 0.1]).
    pub walker_beside_m: Range,
    /// How long a walker stands before it sets off, s (default [0, 8]).
    pub walker_delay_s: Range,
    /// Each wheel's radius error: true radius over nominal, less 1 (default [0, 0]; e.g.
    /// [-0.03, 0.03] for ±3 %).
    pub wheel_scale_error: Range,
    /// Each wheel's mean slip, fraction of its rotation (default [0, 0]).
    pub wheel_slip: Range,
    /// Fault kinds to draw from, one sensor per run (default none): `dead`, `stuck`, `dropout`.
    pub sensor_faults: Vec<String>,
    /// When the fault starts, s (default [0, 0]: from the start).
    pub fault_from_s: Range,
    /// A stuck sensor's raw value (default [100, 2000]).
    pub stuck_raw: Range,
    /// Dropout bursts a second, mean (default [0.2, 1.0]).
    pub dropout_rate_hz: Range,
    /// The range each dropout burst's length is drawn from, s (default [0.05, 0.5]; passed on
    /// as the fault's `burst_s`).
    pub dropout_burst_s: Range,
}

/// Every route a walker may take.
pub const WALKER_ROUTES: [&str; 2] = ["crossing", "along"];

/// Every fault kind a sweep may draw.
pub const FAULT_KINDS: [&str; 3] = ["dead", "stuck", "dropout"];

impl Default for SweepConfig {
    fn default() -> Self {
        Self {
            runs: 500,
            seed: 1,
            timeout_s: 60.0,
            obstacle_count: [1, 3],
            shapes: vec!["circle".into(), "box".into(), "wall".into()],
            circle_radius_m: [0.03, 0.15],
            box_side_m: [0.05, 0.30],
            wall_length_m: [0.2, 0.6],
            along: [0.25, 0.75],
            across_m: [-0.2, 0.2],
            start_theta_rad: [-PI, PI],
            goal_distance_m: [0.8, 1.5],
            goal_bearing_rad: [0.0, PI / 2.0],
            noise_raw: [0.0, 10.0],
            beam_half_angle_deg: [8.0, 12.0],
            pose_noise_m: [0.0, 0.0],
            pose_noise_rad: [0.0, 0.0],
            u_width_m: [0.30, 0.50],
            u_depth_m: [0.25, 0.45],
            u_opening_rad: [-0.5, 0.5],
            gap_width_m: [0.28, 0.40],
            gap_wall_length_m: [0.3, 0.6],
            gap_angle_rad: [-0.3, 0.3],
            walker_count: [0, 0],
            walker_routes: WALKER_ROUTES.map(String::from).to_vec(),
            walker_radius_m: [0.05, 0.12],
            walker_speed_m_s: [0.05, 0.25],
            walker_along: [0.2, 0.8],
            walker_offset_m: [0.4, 0.8],
            walker_angle_rad: [-0.5, 0.5],
            walker_beside_m: [-0.1, 0.1],
            walker_delay_s: [0.0, 8.0],
            wheel_scale_error: [0.0, 0.0],
            wheel_slip: [0.0, 0.0],
            sensor_faults: Vec::new(),
            fault_from_s: [0.0, 0.0],
            stuck_raw: [100.0, 2000.0],
            dropout_rate_hz: [0.2, 1.0],
            dropout_burst_s: [0.05, 0.5],
        }
    }
}

impl SweepConfig {
    pub fn load(path: &Path) -> Result<Self, SweepFileError> {
        let text = std::fs::read_to_string(path)
            .map_err(|source| SweepFileError::Read { path: path.display().to_string(), source })?;
        Self::parse(&text, &path.display().to_string())
    }

    /// A sweep file's text; `origin` names it in errors.
    pub fn parse(text: &str, origin: &str) -> Result<Self, SweepFileError> {
        let config: SweepConfig = toml::from_str(text)
            .map_err(|e| SweepFileError::Parse { origin: origin.into(), message: e.to_string() })?;
        config.validate().map_err(|problem| SweepFileError::Invalid { origin: origin.into(), problem })?;
        Ok(config)
    }

    fn validate(&self) -> Result<(), Invalid> {
        let ranges = [
            ("circle_radius_m", self.circle_radius_m),
            ("box_side_m", self.box_side_m),
            ("wall_length_m", self.wall_length_m),
            ("goal_distance_m", self.goal_distance_m),
            ("u_width_m", self.u_width_m),
            ("u_depth_m", self.u_depth_m),
            ("gap_width_m", self.gap_width_m),
            ("gap_wall_length_m", self.gap_wall_length_m),
            ("walker_radius_m", self.walker_radius_m),
            ("walker_offset_m", self.walker_offset_m),
            ("dropout_rate_hz", self.dropout_rate_hz),
            ("dropout_burst_s", self.dropout_burst_s),
        ];
        if let Some((key, _)) = ranges.iter().find(|(_, [lo, hi])| !(*lo > 0.0 && lo <= hi)) {
            return Err(Invalid::PositiveRange { key });
        }
        let ranges = [
            ("noise_raw", self.noise_raw),
            ("beam_half_angle_deg", self.beam_half_angle_deg),
            ("pose_noise_m", self.pose_noise_m),
            ("pose_noise_rad", self.pose_noise_rad),
            ("walker_delay_s", self.walker_delay_s),
            ("fault_from_s", self.fault_from_s),
        ];
        if let Some((key, _)) = ranges.iter().find(|(_, [lo, hi])| !(*lo >= 0.0 && lo <= hi)) {
            return Err(Invalid::NonNegativeRange { key });
        }
        if self.obstacle_count[0] > self.obstacle_count[1] {
            return Err(Invalid::ObstacleCount);
        }
        let within = [
            (
                "walker_speed_m_s",
                self.walker_speed_m_s,
                f64::MIN_POSITIVE,
                crate::world::MAX_OBSTACLE_SPEED_M_S,
            ),
            ("walker_along", self.walker_along, 0.0, 1.0),
            ("walker_angle_rad", self.walker_angle_rad, -1.2, 1.2),
            ("wheel_scale_error", self.wheel_scale_error, -0.5, 0.5),
            ("wheel_slip", self.wheel_slip, 0.0, 0.5),
            ("stuck_raw", self.stuck_raw, 0.0, f64::from(detour_core::ir_calibration::RAW_MAX)),
        ];
        if let Some(&(key, _, low, high)) =
            within.iter().find(|(_, [lo, hi], low, high)| !(lo >= low && lo <= hi && hi <= high))
        {
            return Err(Invalid::Within { key, low, high });
        }
        if self.walker_count[0] > self.walker_count[1] {
            return Err(Invalid::Count { key: "walker_count" });
        }
        if let Some(bad) = self.walker_routes.iter().find(|s| !WALKER_ROUTES.contains(&s.as_str())) {
            let name = bad.clone();
            return Err(Invalid::Unknown {
                key: "walker_routes",
                what: "route",
                name,
                choices: &WALKER_ROUTES,
            });
        }
        if self.walker_routes.is_empty() && self.walker_count[1] > 0 {
            let name = String::new();
            return Err(Invalid::Unknown {
                key: "walker_routes",
                what: "route",
                name,
                choices: &WALKER_ROUTES,
            });
        }
        if let Some(bad) = self.sensor_faults.iter().find(|s| !FAULT_KINDS.contains(&s.as_str())) {
            let name = bad.clone();
            return Err(Invalid::Unknown {
                key: "sensor_faults",
                what: "fault",
                name,
                choices: &FAULT_KINDS,
            });
        }
        if let Some(bad) = self.shapes.iter().find(|s| !SHAPES.contains(&s.as_str())) {
            return Err(Invalid::UnknownShape { shape: bad.clone() });
        }
        if self.shapes.is_empty() && self.obstacle_count[1] > 0 {
            return Err(Invalid::NoShapes);
        }
        Ok(())
    }

    /// The seed of run `index`.
    pub fn run_seed(&self, index: usize) -> u64 {
        self.seed.wrapping_mul(1_000_003).wrapping_add(index as u64)
    }

    /// The scenario of a run seed: deterministic, whatever thread draws it.
    pub fn scenario(&self, run_seed: u64) -> Scenario {
        let mut rng = StdRng::seed_from_u64(run_seed);
        let mut draw = |[lo, hi]: Range| if hi > lo { rng.random_range(lo..=hi) } else { lo };
        let bearing = draw(self.goal_bearing_rad);
        let goal = Point2::from(Rotation2::new(bearing) * Vector2::new(draw(self.goal_distance_m), 0.0));
        let start_theta = draw(self.start_theta_rad);
        let sensors = SensorSettings {
            noise_raw: draw(self.noise_raw),
            beam_half_angle_deg: draw_from(&mut stream(run_seed, BEAM_STREAM), self.beam_half_angle_deg),
            pose_noise_m: draw(self.pose_noise_m),
            pose_noise_rad: draw(self.pose_noise_rad),
            seed: run_seed,
            faults: self.faults(&mut stream(run_seed, FAULT_STREAM)),
            ..SensorSettings::default()
        };
        let mut obstacles = Vec::new();
        let count = rng.random_range(self.obstacle_count[0]..=self.obstacle_count[1]);
        let keep_clear = [Point2::origin(), goal];
        let mut attempts = 0;
        let mut count_placed = 0;
        while count_placed < count && attempts < 100 {
            attempts += 1;
            let candidate = self.obstacle(&mut rng, &goal);
            // Start and goal at least d_free (10 cm) from every obstacle: not already at risk.
            let world = World::fixed(candidate.clone());
            if keep_clear.iter().all(|p| world.clearance(p, 0.20) > 0.0) {
                count_placed += 1;
                obstacles.extend(candidate);
            }
        }
        let walkers = self.walkers(&mut stream(run_seed, WALKER_STREAM), &goal, &obstacles);
        let mut physics = PhysicsSettings::default();
        let mut drift_rng = stream(run_seed, DRIFT_STREAM);
        for wheel in 0..3 {
            physics.wheel_scale[wheel] = 1.0 + draw_from(&mut drift_rng, self.wheel_scale_error);
            physics.wheel_slip[wheel] = draw_from(&mut drift_rng, self.wheel_slip);
        }
        Scenario {
            name: format!("sweep-{run_seed}"),
            timeout_s: self.timeout_s,
            start: Start { x: 0.0, y: 0.0, theta: start_theta },
            goal: GoalPoint { x: goal.x, y: goal.y },
            obstacles: obstacles.into_iter().map(WorldObstacle::from).chain(walkers).collect(),
            sensors,
            physics,
        }
    }

    /// The walkers of a run: discs crossing the start-to-goal line or walking along it, their
    /// start clear of the robot's start as every obstacle's (they may walk through the goal:
    /// a robot waiting there may be struck), their route 2 cm clear of the
    /// standing obstacles where 50 attempts find one (else the last route drawn with a clear
    /// start: a walker passes through standing obstacles).
    fn walkers(&self, rng: &mut StdRng, goal: &Point2<f64>, standing: &[Obstacle]) -> Vec<WorldObstacle> {
        if self.walker_count[1] == 0 {
            return Vec::new();
        }
        let count = rng.random_range(self.walker_count[0]..=self.walker_count[1]);
        let clutter = World::fixed(standing.to_vec());
        let line = goal.coords.normalize();
        let across = Vector2::new(-line.y, line.x);
        let mut walkers = Vec::new();
        const ATTEMPTS: usize = 50;
        for _ in 0..count {
            for attempt in 0..ATTEMPTS {
                let route = self.walker_routes[rng.random_range(0..self.walker_routes.len())].as_str();
                let radius = draw_from(rng, self.walker_radius_m);
                let speed_m_s = draw_from(rng, self.walker_speed_m_s);
                let start_delay_s = draw_from(rng, self.walker_delay_s);
                let side = if rng.random::<bool>() { 1.0 } else { -1.0 };
                let (from, to) = if route == "crossing" {
                    let crossing = Point2::from(goal.coords * draw_from(rng, self.walker_along));
                    let direction = Rotation2::new(draw_from(rng, self.walker_angle_rad)) * across * side;
                    let offset = draw_from(rng, self.walker_offset_m);
                    (crossing + direction * offset, crossing - direction * offset)
                } else {
                    let beside = across * draw_from(rng, self.walker_beside_m);
                    let [near, far] = self.walker_along.map(|f| Point2::from(goal.coords * f + beside));
                    // Toward the goal or toward the start, from an end clear of the start.
                    let clear = |p: &Point2<f64>| p.coords.norm() - radius > 0.20;
                    if (side > 0.0 && clear(&near)) || !clear(&far) { (near, far) } else { (far, near) }
                };
                // Not on the robot at the start: d_free (10 cm) from its body, as every obstacle.
                let start_clear = from.coords.norm() - radius > 0.20;
                let steps = ((to - from).norm() / 0.02).ceil().max(1.0) as usize;
                let route_clear = (0..=steps)
                    .map(|k| from + (to - from) * (k as f64 / steps as f64))
                    .all(|p| clutter.clearance(&p, radius) > 0.02);
                if start_clear && (route_clear || attempt + 1 == ATTEMPTS) {
                    walkers.push(WorldObstacle {
                        shape: Obstacle::Circle { x: from.x, y: from.y, radius },
                        reflectivity: 1.0,
                        motion: Some(Motion {
                            waypoints: vec![[to.x, to.y]],
                            speed_m_s,
                            mode: MotionMode::BackAndForth,
                            start_delay_s,
                            ..Motion::walking()
                        }),
                    });
                    break;
                }
            }
        }
        walkers
    }

    /// The run's sensor fault: one sensor, of a kind drawn from `sensor_faults` (none without).
    fn faults(&self, rng: &mut StdRng) -> Vec<IrFault> {
        if self.sensor_faults.is_empty() {
            return Vec::new();
        }
        let sensor = rng.random_range(0..detour_core::frames::SENSOR_COUNT);
        let kind = self.sensor_faults[rng.random_range(0..self.sensor_faults.len())].as_str();
        let from_s = draw_from(rng, self.fault_from_s);
        vec![match kind {
            "dead" => IrFault::Dead { sensor, from_s },
            "stuck" => IrFault::Stuck { sensor, raw: draw_from(rng, self.stuck_raw).round() as u16, from_s },
            _ => IrFault::Dropout {
                sensor,
                rate_hz: draw_from(rng, self.dropout_rate_hz),
                burst_s: self.dropout_burst_s,
                from_s,
            },
        }]
    }

    /// One obstacle drawn from the ranges: a primitive, or the walls of a composite shape.
    fn obstacle(&self, rng: &mut StdRng, goal: &Point2<f64>) -> Vec<Obstacle> {
        let mut draw = |[lo, hi]: Range| if hi > lo { rng.random_range(lo..=hi) } else { lo };
        let along_line = goal.coords * draw(self.along);
        let across = Vector2::new(-goal.y, goal.x).normalize() * draw(self.across_m);
        let centre = along_line + across;
        let angle = draw([-PI, PI]);
        let shape = self.shapes[rng.random_range(0..self.shapes.len())].as_str();
        let mut draw = |[lo, hi]: Range| if hi > lo { rng.random_range(lo..=hi) } else { lo };
        let centre = Point2::from(centre);
        // The direction from the obstacle back to the start (the origin).
        let to_start = (-centre.coords).y.atan2(-centre.coords.x);
        match shape {
            "circle" => {
                vec![Obstacle::Circle { x: centre.x, y: centre.y, radius: draw(self.circle_radius_m) }]
            }
            "box" => vec![Obstacle::Box {
                x: centre.x,
                y: centre.y,
                width: draw(self.box_side_m),
                height: draw(self.box_side_m),
                angle,
            }],
            "u" => {
                // Open toward the start: the robot drives into it on its way to the goal.
                let frame = Rotation2::new(to_start + draw(self.u_opening_rad));
                let (half_width, depth) = (draw(self.u_width_m) / 2.0, draw(self.u_depth_m));
                let corner = |x: f64, y: f64| centre + frame * Vector2::new(x, y);
                let (back_left, back_right) =
                    (corner(-depth / 2.0, half_width), corner(-depth / 2.0, -half_width));
                let (open_left, open_right) =
                    (corner(depth / 2.0, half_width), corner(depth / 2.0, -half_width));
                vec![wall(back_left, back_right), wall(back_left, open_left), wall(back_right, open_right)]
            }
            "gap" => {
                let across = Rotation2::new(to_start + PI / 2.0 + draw(self.gap_angle_rad)) * Vector2::x();
                let half_gap = draw(self.gap_width_m) / 2.0;
                let (left, right) = (draw(self.gap_wall_length_m), draw(self.gap_wall_length_m));
                vec![
                    wall(centre + across * half_gap, centre + across * (half_gap + left)),
                    wall(centre - across * half_gap, centre - across * (half_gap + right)),
                ]
            }
            _ => {
                let half = Rotation2::new(angle) * Vector2::new(draw(self.wall_length_m) / 2.0, 0.0);
                vec![wall(centre - half, centre + half)]
            }
        }
    }
}

/// The random streams of a run besides the main one (start, goal, standing obstacles, noise):
/// each drawn from a generator of its own, so a sweep without walkers, drift or faults draws
/// what it always did, and one with them has the same standing obstacles.
const BEAM_STREAM: u64 = 0xbea3;
const WALKER_STREAM: u64 = 0x3a1c;
const DRIFT_STREAM: u64 = 0xd21f;
const FAULT_STREAM: u64 = 0xfa17;

fn stream(run_seed: u64, stream: u64) -> StdRng {
    StdRng::seed_from_u64(run_seed ^ (stream << 48))
}

/// A value drawn uniformly from `[lo, hi]`: `lo` without a draw when the range is a point.
fn draw_from(rng: &mut StdRng, [lo, hi]: Range) -> f64 {
    if hi > lo { rng.random_range(lo..=hi) } else { lo }
}

/// Every shape a sweep file may name.
pub const SHAPES: [&str; 5] = ["circle", "box", "wall", "u", "gap"];

fn wall(a: Point2<f64>, b: Point2<f64>) -> Obstacle {
    Obstacle::Wall { x0: a.x, y0: a.y, x1: b.x, y1: b.y }
}

/// The size of an obstacle for binning: a circle's diameter, a box's longer side, a wall's length.
pub fn obstacle_size_m(o: &WorldObstacle) -> f64 {
    match o.shape {
        Obstacle::Circle { radius, .. } => 2.0 * radius,
        Obstacle::Box { width, height, .. } => width.max(height),
        Obstacle::Wall { x0, y0, x1, y1 } => (x1 - x0).hypot(y1 - y0),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_run_seed_always_draws_the_same_scenario() {
        let config = SweepConfig::default();
        assert_eq!(config.scenario(config.run_seed(7)), config.scenario(config.run_seed(7)));
        assert_ne!(config.scenario(config.run_seed(7)), config.scenario(config.run_seed(8)));
    }

    #[test]
    fn drawn_scenarios_respect_the_ranges_and_leave_start_and_goal_clear() {
        let config = SweepConfig::default();
        for i in 0..200 {
            let s = config.scenario(config.run_seed(i));
            assert!(s.obstacles.len() <= 3);
            let goal = Point2::new(s.goal.x, s.goal.y);
            let d = goal.coords.norm();
            assert!((0.8..=1.5).contains(&d), "{d}");
            assert!((0.0..=10.0).contains(&s.sensors.noise_raw));
            let world = s.world();
            assert!(world.clearance(&Point2::origin(), 0.1) > 0.0 && world.clearance(&goal, 0.1) > 0.0);
            // The generated file parses back to the same scenario.
            assert_eq!(Scenario::parse(&s.to_toml(), "roundtrip").unwrap(), s);
        }
    }

    #[test]
    fn a_bad_sweep_file_names_the_key() {
        let err = toml::from_str::<SweepConfig>("runs = 5\nbogus = 1\n").unwrap_err().to_string();
        assert!(err.contains("bogus"), "{err}");
        let bad = SweepConfig { circle_radius_m: [0.2, 0.1], ..Default::default() };
        assert!(bad.validate().unwrap_err().to_string().contains("circle_radius_m"));
    }

    fn shipped(name: &str) -> SweepConfig {
        let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../scenarios/sweeps").join(name);
        SweepConfig::load(&path).unwrap()
    }

    #[test]
    fn the_walkers_sweep_draws_one_to_three_discs_crossing_or_walking_along_the_line() {
        let config = shipped("walkers.toml");
        let (mut crossing, mut along) = (0, 0);
        for i in 0..300 {
            let s = config.scenario(config.run_seed(i));
            assert_eq!(s, config.scenario(config.run_seed(i)), "deterministic per seed");
            let walkers: Vec<_> = s.obstacles.iter().filter(|o| o.motion.is_some()).collect();
            assert!((1..=3).contains(&walkers.len()), "{i}: {} walkers", walkers.len());
            assert!((8.0..=12.0).contains(&s.sensors.beam_half_angle_deg));
            let goal = Vector2::new(s.goal.x, s.goal.y);
            let across = Vector2::new(-goal.y, goal.x).normalize();
            for w in walkers {
                let Obstacle::Circle { x, y, radius } = w.shape else { panic!("a walker is a disc") };
                let m = w.motion.as_ref().unwrap();
                assert!((0.05..=0.12).contains(&radius) && (0.05..=0.25).contains(&m.speed_m_s));
                assert!((0.0..=8.0).contains(&m.start_delay_s));
                let (from, [tx, ty]) = (Vector2::new(x, y), m.waypoints[0]);
                let to = Vector2::new(tx, ty);
                let (side_from, side_to) = (from.dot(&across), to.dot(&across));
                if side_from * side_to < 0.0 {
                    crossing += 1; // from one side of the line to the other, within the way
                    let t = side_from / (side_from - side_to);
                    let at = (from + (to - from) * t).dot(&goal) / goal.norm_squared();
                    assert!((0.2 - 1e-9..=0.8 + 1e-9).contains(&at), "crosses at {at}");
                } else {
                    along += 1; // beside the line, from 20 % to 80 % or back
                    assert!((side_from - side_to).abs() < 1e-9 && side_from.abs() <= 0.1 + 1e-9);
                    let ends = [from.dot(&goal), to.dot(&goal)].map(|v| v / goal.norm_squared());
                    assert!(
                        ends.iter().all(|e| (e - 0.2).abs() < 1e-9 || (e - 0.8).abs() < 1e-9),
                        "{ends:?}"
                    );
                }
                assert!(from.norm() - radius > 0.2, "clear of the robot at the start");
            }
            // The standing clutter is the same sweep's without walkers.
            let still = SweepConfig { walker_count: [0, 0], ..config.clone() }.scenario(config.run_seed(i));
            let standing: Vec<_> = s.obstacles.iter().filter(|o| o.motion.is_none()).cloned().collect();
            assert_eq!(standing, still.obstacles);
            assert!((1..=3).contains(&standing.len()) || standing.is_empty());
        }
        assert!(crossing > 100 && along > 100, "{crossing} crossing, {along} along");
    }

    #[test]
    fn the_drift_sweep_draws_each_wheels_scale_error_and_slip_from_its_ranges() {
        let config = shipped("drift.toml");
        let mut largest: f64 = 0.0;
        for i in 0..300 {
            let s = config.scenario(config.run_seed(i));
            assert_eq!(s, config.scenario(config.run_seed(i)));
            for k in 0..3 {
                let error = s.physics.wheel_scale[k] - 1.0;
                assert!((-0.03..=0.03).contains(&error) && (0.0..=0.02).contains(&s.physics.wheel_slip[k]));
                largest = largest.max(error.abs());
            }
            assert!(s.physics.wheel_scale[0] != s.physics.wheel_scale[1], "each wheel its own");
            assert!(s.obstacles.len() >= 2 && s.obstacles.iter().all(|o| o.motion.is_none()));
            assert!(s.sensors.faults.is_empty());
        }
        assert!(largest > 0.029, "{largest}");
    }

    #[test]
    fn the_faulty_sensors_sweep_fails_one_sensor_a_run_in_every_kind() {
        let config = shipped("faulty-sensors.toml");
        let mut kinds = std::collections::BTreeMap::new();
        for i in 0..300 {
            let s = config.scenario(config.run_seed(i));
            assert_eq!(s, config.scenario(config.run_seed(i)));
            let [fault] = &s.sensors.faults[..] else { panic!("one fault a run: {:?}", s.sensors.faults) };
            assert!(fault.sensor() < 6 && (0.0..=5.0).contains(&fault.from_s()));
            match *fault {
                IrFault::Stuck { raw, .. } => assert!((100..=2000).contains(&raw)),
                IrFault::Dropout { rate_hz, burst_s, .. } => {
                    assert!((0.2..=1.0).contains(&rate_hz) && burst_s == [0.05, 0.5])
                }
                IrFault::Dead { .. } => {}
            }
            *kinds.entry(fault.kind()).or_insert(0) += 1;
            assert_eq!(s.physics, PhysicsSettings::default());
            assert!(Scenario::parse(&s.to_toml(), "roundtrip").unwrap() == s);
        }
        assert_eq!(kinds.len(), 3, "{kinds:?}");
    }

    #[test]
    fn without_the_new_keys_a_sweep_draws_no_walker_drift_or_fault_and_a_fixed_beam_keeps_its_draws() {
        let fixed = SweepConfig { beam_half_angle_deg: [10.0, 10.0], ..SweepConfig::default() };
        let ranged = SweepConfig::default();
        assert_eq!(ranged.beam_half_angle_deg, [8.0, 12.0]);
        for i in 0..100 {
            let (a, b) = (fixed.scenario(fixed.run_seed(i)), ranged.scenario(ranged.run_seed(i)));
            assert!(a.obstacles.iter().all(|o| o.motion.is_none() && o.reflectivity == 1.0));
            assert!(a.sensors.faults.is_empty() && a.physics == PhysicsSettings::default());
            assert_eq!(a.sensors.beam_half_angle_deg, 10.0);
            // The beam is drawn apart: the same world, start, goal and noise with either beam.
            assert_eq!(
                (&a.obstacles, a.goal, a.start, a.sensors.noise_raw),
                (&b.obstacles, b.goal, b.start, b.sensors.noise_raw)
            );
            assert!((8.0..=12.0).contains(&b.sensors.beam_half_angle_deg));
        }
    }

    #[test]
    fn a_bad_new_sweep_key_is_named() {
        for (text, key) in [
            ("walker_speed_m_s = [0.1, 3.0]", "walker_speed_m_s"),
            ("walker_count = [3, 1]", "walker_count"),
            ("walker_routes = [\"zigzag\"]", "walker_routes"),
            ("wheel_scale_error = [0.03, -0.03]", "wheel_scale_error"),
            ("wheel_slip = [-0.1, 0.0]", "wheel_slip"),
            ("sensor_faults = [\"melted\"]", "sensor_faults"),
            ("stuck_raw = [100.0, 5000.0]", "stuck_raw"),
            ("dropout_burst_s = [0.0, 0.1]", "dropout_burst_s"),
            ("beam_half_angle_deg = [12.0, 8.0]", "beam_half_angle_deg"),
        ] {
            let err = SweepConfig::parse(text, "t").unwrap_err().to_string();
            assert!(err.contains(&format!("`{key}`")), "{text}: {err}");
        }
    }
}
