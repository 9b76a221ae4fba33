//! The world the robot lives in: obstacles, standing or moving, ray casting for the IR
//! sensors, and the clearance of the robot's circular body.
//!
//! A moving obstacle ([`Motion`]) walks a route at a constant speed; the world answers ray
//! casts and clearances where every obstacle is at the world's current time
//! ([`World::at_time`] for the undisturbed motion, [`World::advance`] step by step with the
//! reaction of a walker the robot bumped, [`World::bump`]).
//!
//! ```
//! use detour_sim::world::Obstacle;
//! use nalgebra::{Point2, Vector2};
//! let post = Obstacle::Circle { x: 1.0, y: 0.0, radius: 0.1 };
//! let hit = post.ray_cast(&Point2::origin(), &Vector2::x()).unwrap();
//! assert!((hit - 0.9).abs() < 1e-12);
//! assert!((post.distance(&Point2::origin()) - 0.9).abs() < 1e-12);
//! ```

use nalgebra::{Point2, Rotation2, Vector2};
use serde::{Deserialize, Serialize};

/// An obstacle of the scenario file, tagged by `shape`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(tag = "shape", rename_all = "lowercase", deny_unknown_fields)]
pub enum Obstacle {
    /// A disc: centre and radius, metres.
    Circle { x: f64, y: f64, radius: f64 },
    /// A rectangle: centre, full width (along its x) and height, rotation in radians.
    Box { x: f64, y: f64, width: f64, height: f64, angle: f64 },
    /// A segment of zero thickness from (x0, y0) to (x1, y1).
    Wall { x0: f64, y0: f64, x1: f64, y1: f64 },
}

/// An obstacle whose numbers make no sense.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum ObstacleError {
    #[error("{obstacle}: every number must be finite")]
    NotFinite { obstacle: String },
    #[error("{obstacle}: sizes must be positive")]
    NotPositive { obstacle: String },
}

impl Obstacle {
    /// Distance along the unit ray `origin + t·direction` to the obstacle's boundary, if hit
    /// at t ≥ 0. A ray starting inside a disc or box hits at 0.
    pub fn ray_cast(&self, origin: &Point2<f64>, direction: &Vector2<f64>) -> Option<f64> {
        match *self {
            Obstacle::Circle { x, y, radius } => {
                let to_origin = origin - Point2::new(x, y);
                let b = to_origin.dot(direction);
                let c = to_origin.norm_squared() - radius * radius;
                if c <= 0.0 {
                    return Some(0.0);
                }
                let disc = b * b - c;
                (disc >= 0.0 && -b - disc.sqrt() >= 0.0).then(|| -b - disc.sqrt())
            }
            Obstacle::Box { .. } => {
                if self.distance(origin) <= 0.0 {
                    return Some(0.0);
                }
                self.edges().iter().filter_map(|(a, b)| ray_segment(origin, direction, a, b)).reduce(f64::min)
            }
            Obstacle::Wall { x0, y0, x1, y1 } => {
                ray_segment(origin, direction, &Point2::new(x0, y0), &Point2::new(x1, y1))
            }
        }
    }

    /// Distance from `point` to the obstacle; negative inside a disc or box.
    pub fn distance(&self, point: &Point2<f64>) -> f64 {
        match *self {
            Obstacle::Circle { x, y, radius } => (point - Point2::new(x, y)).norm() - radius,
            Obstacle::Box { x, y, width, height, angle } => {
                let local = Rotation2::new(-angle) * (point - Point2::new(x, y));
                let q = Vector2::new(local.x.abs() - width / 2.0, local.y.abs() - height / 2.0);
                let outside = Vector2::new(q.x.max(0.0), q.y.max(0.0)).norm();
                outside + q.x.max(q.y).min(0.0)
            }
            Obstacle::Wall { x0, y0, x1, y1 } => {
                segment_distance(point, &Point2::new(x0, y0), &Point2::new(x1, y1))
            }
        }
    }

    /// A short description for error messages, e.g. `circle at (0.35, 0.50)`.
    pub fn describe(&self) -> String {
        match *self {
            Obstacle::Circle { x, y, .. } => format!("circle at ({x:.2}, {y:.2})"),
            Obstacle::Box { x, y, .. } => format!("box at ({x:.2}, {y:.2})"),
            Obstacle::Wall { x0, y0, x1, y1 } => format!("wall ({x0:.2}, {y0:.2})–({x1:.2}, {y1:.2})"),
        }
    }

    /// Whether the dimensions make sense (positive sizes, finite numbers).
    pub fn validate(&self) -> Result<(), ObstacleError> {
        let (values, sizes): (Vec<f64>, Vec<f64>) = match *self {
            Obstacle::Circle { x, y, radius } => (vec![x, y, radius], vec![radius]),
            Obstacle::Box { x, y, width, height, angle } => {
                (vec![x, y, width, height, angle], vec![width, height])
            }
            Obstacle::Wall { x0, y0, x1, y1 } => (vec![x0, y0, x1, y1], vec![(x1 - x0).hypot(y1 - y0)]),
        };
        if values.iter().any(|v| !v.is_finite()) {
            return Err(ObstacleError::NotFinite { obstacle: self.describe() });
        }
        if sizes.iter().any(|s| *s <= 0.0) {
            return Err(ObstacleError::NotPositive { obstacle: self.describe() });
        }
        Ok(())
    }

    /// The corners of a box, counter-clockwise (empty for other shapes).
    pub fn corners(&self) -> Vec<Point2<f64>> {
        match *self {
            Obstacle::Box { x, y, width, height, angle } => {
                let r = Rotation2::new(angle);
                [(1.0, 1.0), (-1.0, 1.0), (-1.0, -1.0), (1.0, -1.0)]
                    .map(|(sx, sy)| Point2::new(x, y) + r * Vector2::new(sx * width / 2.0, sy * height / 2.0))
                    .to_vec()
            }
            _ => Vec::new(),
        }
    }

    /// The point a motion moves along its route: a disc's or a box's centre, a wall's midpoint.
    pub fn reference(&self) -> Point2<f64> {
        match *self {
            Obstacle::Circle { x, y, .. } | Obstacle::Box { x, y, .. } => Point2::new(x, y),
            Obstacle::Wall { x0, y0, x1, y1 } => Point2::new(0.5 * (x0 + x1), 0.5 * (y0 + y1)),
        }
    }

    /// The same shape moved by `offset`.
    pub fn translated(&self, offset: Vector2<f64>) -> Obstacle {
        let (dx, dy) = (offset.x, offset.y);
        match *self {
            Obstacle::Circle { x, y, radius } => Obstacle::Circle { x: x + dx, y: y + dy, radius },
            Obstacle::Box { x, y, width, height, angle } => {
                Obstacle::Box { x: x + dx, y: y + dy, width, height, angle }
            }
            Obstacle::Wall { x0, y0, x1, y1 } => {
                Obstacle::Wall { x0: x0 + dx, y0: y0 + dy, x1: x1 + dx, y1: y1 + dy }
            }
        }
    }

    /// The unit direction from `point` toward the obstacle's nearest point: minus the gradient
    /// of [`Self::distance`], by central differences (any shape; `point` outside it).
    pub fn direction_from(&self, point: &Point2<f64>) -> Vector2<f64> {
        const H: f64 = 1e-7;
        let d = |dx: f64, dy: f64| self.distance(&(point + Vector2::new(dx, dy)));
        let gradient = Vector2::new(d(H, 0.0) - d(-H, 0.0), d(0.0, H) - d(0.0, -H)) / (2.0 * H);
        -gradient.try_normalize(1e-12).unwrap_or_else(Vector2::zeros)
    }

    fn edges(&self) -> Vec<(Point2<f64>, Point2<f64>)> {
        let c = self.corners();
        (0..c.len()).map(|i| (c[i], c[(i + 1) % c.len()])).collect()
    }
}

/// Ray–segment intersection distance (t ≥ 0), by Cramer's rule on origin + t·d = a + s·(b − a).
fn ray_segment(origin: &Point2<f64>, d: &Vector2<f64>, a: &Point2<f64>, b: &Point2<f64>) -> Option<f64> {
    let e = b - a;
    let denominator = d.perp(&e);
    if denominator.abs() < 1e-15 {
        return None; // parallel
    }
    let w = a - origin;
    let t = w.perp(&e) / denominator;
    let s = w.perp(d) / denominator;
    (t >= 0.0 && (0.0..=1.0).contains(&s)).then_some(t)
}

fn segment_distance(p: &Point2<f64>, a: &Point2<f64>, b: &Point2<f64>) -> f64 {
    let e = b - a;
    let s = ((p - a).dot(&e) / e.norm_squared()).clamp(0.0, 1.0);
    (p - (a + e * s)).norm()
}

/// The fastest a scenario's obstacle may move, m/s (a brisk walk is about 1.5 m/s).
pub const MAX_OBSTACLE_SPEED_M_S: f64 = 2.0;

/// How far a bumped walker steps back at most before it waits, metres.
pub const MAX_STEP_BACK_M: f64 = 0.5;

/// What a moving obstacle does at the end of its route.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum MotionMode {
    /// From the last waypoint straight back to the start, and round again.
    Loop,
    /// Back along the route to the start, and out again.
    #[default]
    BackAndForth,
}

/// `[obstacles.motion]`: the route an obstacle walks. The route starts where the obstacle
/// stands (its [`Obstacle::reference`] point) and runs through `waypoints`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Motion {
    /// The points the obstacle's reference point walks through after its start, metres: one
    /// for a straight walk between two end points, more for a polyline.
    pub waypoints: Vec<[f64; 2]>,
    /// Walking speed, m/s (0 < speed ≤ [`MAX_OBSTACLE_SPEED_M_S`]).
    pub speed_m_s: f64,
    /// `loop` or `back-and-forth` (default).
    #[serde(default)]
    pub mode: MotionMode,
    /// It stands still at its start for this long, s (default 0).
    #[serde(default)]
    pub start_delay_s: f64,
    /// After it bumped the robot, it steps back along its route until this far from the body,
    /// metres (default 0.05) ...
    #[serde(default = "default_step_back_clearance_m")]
    pub step_back_clearance_m: f64,
    /// ... then waits this long before it walks on, s (default 2).
    #[serde(default = "default_bump_wait_s")]
    pub bump_wait_s: f64,
}

fn default_step_back_clearance_m() -> f64 {
    0.05
}

fn default_bump_wait_s() -> f64 {
    2.0
}

impl Motion {
    /// A walk with the defaults but for the route and the speed, which the caller sets.
    pub fn walking() -> Self {
        Self {
            waypoints: Vec::new(),
            speed_m_s: 0.0,
            mode: MotionMode::default(),
            start_delay_s: 0.0,
            step_back_clearance_m: default_step_back_clearance_m(),
            bump_wait_s: default_bump_wait_s(),
        }
    }

    /// The route's legs: from `start` through the waypoints (and back to `start` for a loop).
    fn legs(&self, start: Point2<f64>) -> impl Iterator<Item = (Point2<f64>, Point2<f64>)> + '_ {
        let closing = (self.mode == MotionMode::Loop).then_some(start);
        let corners = std::iter::once(start)
            .chain(self.waypoints.iter().map(|&[x, y]| Point2::new(x, y)))
            .chain(closing);
        corners.clone().zip(corners.skip(1))
    }

    /// The length of one pass of the route from `start`, metres (a loop's includes the way back).
    pub fn route_length_m(&self, start: Point2<f64>) -> f64 {
        self.legs(start).map(|(a, b)| (b - a).norm()).sum()
    }

    /// Where the reference point is after walking `progress_m` along the route from `start`.
    pub fn position(&self, start: Point2<f64>, progress_m: f64) -> Point2<f64> {
        let length = self.route_length_m(start);
        if length <= 0.0 {
            return start;
        }
        let mut s = match self.mode {
            MotionMode::Loop => progress_m.rem_euclid(length),
            MotionMode::BackAndForth => {
                let s = progress_m.rem_euclid(2.0 * length);
                if s > length { 2.0 * length - s } else { s }
            }
        };
        let mut end = start;
        for (a, b) in self.legs(start) {
            let leg = (b - a).norm();
            if s <= leg && leg > 0.0 {
                return a + (b - a) * (s / leg);
            }
            s -= leg;
            end = b;
        }
        end
    }

    /// How far the undisturbed walker has come at `time_s`, metres.
    pub fn progress_at(&self, time_s: f64) -> f64 {
        self.speed_m_s * (time_s - self.start_delay_s).max(0.0)
    }

    /// The first key (below `[obstacles.motion]`) whose value makes no sense, and why.
    pub fn validate(&self, start: Point2<f64>) -> Result<(), (&'static str, String)> {
        if self.waypoints.is_empty() || self.waypoints.iter().flatten().any(|v| !v.is_finite()) {
            return Err(("waypoints", "must list at least one [x, y] point of finite numbers".into()));
        }
        if self.route_length_m(start) <= 0.0 {
            return Err((
                "waypoints",
                "the route has no length: a waypoint must differ from the start".into(),
            ));
        }
        if !(self.speed_m_s > 0.0 && self.speed_m_s <= MAX_OBSTACLE_SPEED_M_S) {
            let reason = format!("must be in (0, {MAX_OBSTACLE_SPEED_M_S}] m/s, got {}", self.speed_m_s);
            return Err(("speed_m_s", reason));
        }
        for (key, v) in [
            ("start_delay_s", self.start_delay_s),
            ("step_back_clearance_m", self.step_back_clearance_m),
            ("bump_wait_s", self.bump_wait_s),
        ] {
            if !(v >= 0.0 && v.is_finite()) {
                return Err((key, format!("must be zero or positive, got {v}")));
            }
        }
        Ok(())
    }
}

/// One `[[obstacles]]` entry of a scenario: a shape, how bright it looks to the IR sensors,
/// and how it moves (standing still without `motion`).
///
/// In the file, `reflectivity` and `[obstacles.motion]` sit beside the shape's own keys.
#[derive(Debug, Clone, PartialEq)]
pub struct WorldObstacle {
    /// The shape, where it stands at the start.
    pub shape: Obstacle,
    /// The fraction of the IR light it returns, relative to the surface Table 4.2 was measured
    /// on (0 < reflectivity ≤ 1, default 1). It reads at d/√reflectivity (see [`World::ray_cast`]).
    pub reflectivity: f64,
    pub motion: Option<Motion>,
}

impl From<Obstacle> for WorldObstacle {
    fn from(shape: Obstacle) -> Self {
        Self { shape, reflectivity: 1.0, motion: None }
    }
}

impl WorldObstacle {
    /// The first key (below this `[[obstacles]]` entry) whose value makes no sense, and why.
    pub fn validate(&self) -> Result<(), (String, String)> {
        self.shape.validate().map_err(|e| (String::new(), e.to_string()))?;
        if !(self.reflectivity > 0.0 && self.reflectivity <= 1.0) {
            return Err(("reflectivity".into(), format!("must be in (0, 1], got {}", self.reflectivity)));
        }
        if let Some(motion) = &self.motion {
            motion
                .validate(self.shape.reference())
                .map_err(|(key, reason)| (format!("motion.{key}"), reason))?;
        }
        Ok(())
    }

    /// The shape where the undisturbed motion has it at `time_s`.
    pub fn at_time(&self, time_s: f64) -> Obstacle {
        match &self.motion {
            Some(m) => self.placed(m.progress_at(time_s)),
            None => self.shape,
        }
    }

    /// The shape after walking `progress_m` along its route.
    fn placed(&self, progress_m: f64) -> Obstacle {
        match &self.motion {
            Some(m) => {
                let start = self.shape.reference();
                self.shape.translated(m.position(start, progress_m) - start)
            }
            None => self.shape,
        }
    }
}

impl Serialize for WorldObstacle {
    fn serialize<S: serde::Serializer>(&self, serializer: S) -> Result<S::Ok, S::Error> {
        use serde::ser::Error;
        let mut table = toml::Table::try_from(self.shape).map_err(S::Error::custom)?;
        if self.reflectivity != 1.0 {
            table.insert("reflectivity".into(), toml::Value::Float(self.reflectivity));
        }
        if let Some(motion) = &self.motion {
            table.insert("motion".into(), toml::Value::try_from(motion).map_err(S::Error::custom)?);
        }
        table.serialize(serializer)
    }
}

impl<'de> Deserialize<'de> for WorldObstacle {
    fn deserialize<D: serde::Deserializer<'de>>(deserializer: D) -> Result<Self, D::Error> {
        use serde::de::Error;
        let mut table = toml::Table::deserialize(deserializer)?;
        let reflectivity = match table.remove("reflectivity") {
            Some(v) => v
                .as_float()
                .or_else(|| v.as_integer().map(|i| i as f64))
                .ok_or_else(|| D::Error::custom("`reflectivity` must be a number"))?,
            None => 1.0,
        };
        let motion = match table.remove("motion") {
            Some(v) => Some(
                v.try_into::<Motion>()
                    .map_err(|e| D::Error::custom(format!("in `motion`: {}", e.message())))?,
            ),
            None => None,
        };
        let shape =
            toml::Value::Table(table).try_into::<Obstacle>().map_err(|e| D::Error::custom(e.message()))?;
        Ok(Self { shape, reflectivity, motion })
    }
}

/// What a moving obstacle is doing.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Phase {
    /// On its route (or standing at its start before its delay).
    Walking,
    /// It bumped the robot and steps back along its route; it has stepped back this far, m.
    SteppingBack { stepped_m: f64 },
    /// It stepped back and waits until this time, s.
    Waiting { until_s: f64 },
}

/// One obstacle of the world, where it is now.
#[derive(Debug, Clone, PartialEq)]
struct Item {
    spec: WorldObstacle,
    /// The shape where it is now.
    now: Obstacle,
    /// 1/√reflectivity: a hit at d reads at d · this.
    range_scale: f64,
    /// How far along its route it has walked, m.
    progress_m: f64,
    phase: Phase,
}

impl Item {
    fn new(spec: WorldObstacle) -> Self {
        Self {
            now: spec.shape,
            range_scale: 1.0 / spec.reflectivity.sqrt(),
            spec,
            progress_m: 0.0,
            phase: Phase::Walking,
        }
    }
}

/// The obstacles of a scenario, at the world's current time.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct World {
    items: Vec<Item>,
}

impl World {
    /// The world of `obstacles` at time 0.
    pub fn new(obstacles: &[WorldObstacle]) -> Self {
        Self { items: obstacles.iter().cloned().map(Item::new).collect() }
    }

    /// A world of obstacles that stand still and reflect as Table 4.2's surface.
    pub fn fixed(shapes: Vec<Obstacle>) -> Self {
        Self { items: shapes.into_iter().map(|s| Item::new(s.into())).collect() }
    }

    /// How many obstacles it holds.
    pub fn len(&self) -> usize {
        self.items.len()
    }

    pub fn is_empty(&self) -> bool {
        self.items.is_empty()
    }

    /// Obstacle `i` where it is now.
    pub fn shape(&self, i: usize) -> &Obstacle {
        &self.items[i].now
    }

    /// Whether obstacle `i` has a motion.
    pub fn is_moving(&self, i: usize) -> bool {
        self.items[i].spec.motion.is_some()
    }

    /// Every obstacle where it is now, in scenario order.
    pub fn shapes(&self) -> impl Iterator<Item = &Obstacle> {
        self.items.iter().map(|item| &item.now)
    }

    /// Places every obstacle where its undisturbed motion has it at `time_s`.
    pub fn at_time(&mut self, time_s: f64) {
        for item in &mut self.items {
            if let Some(m) = &item.spec.motion {
                item.progress_m = m.progress_at(time_s);
                item.phase = Phase::Walking;
                item.now = item.spec.placed(item.progress_m);
            }
        }
    }

    /// Moves every moving obstacle through the step of `dt` that ends at `now_s`: walking, or
    /// stepping back from (and then waiting beside) the robot's body, the disc of `body_radius_m`
    /// at `body`, after a [`Self::bump`].
    pub fn advance(&mut self, now_s: f64, dt: f64, body: &Point2<f64>, body_radius_m: f64) {
        for item in &mut self.items {
            let Some(m) = &item.spec.motion else { continue };
            match item.phase {
                Phase::Walking => {
                    item.progress_m += m.speed_m_s * (now_s - m.start_delay_s).clamp(0.0, dt);
                }
                Phase::SteppingBack { stepped_m } => {
                    let back = (m.speed_m_s * dt).min(item.progress_m);
                    item.progress_m -= back;
                    let stepped_m = stepped_m + back;
                    let clear = item.spec.placed(item.progress_m).distance(body) - body_radius_m;
                    item.phase = if clear >= m.step_back_clearance_m
                        || stepped_m >= MAX_STEP_BACK_M
                        || item.progress_m <= 0.0
                    {
                        Phase::Waiting { until_s: now_s + m.bump_wait_s }
                    } else {
                        Phase::SteppingBack { stepped_m }
                    };
                }
                Phase::Waiting { until_s } => {
                    if now_s >= until_s {
                        item.phase = Phase::Walking;
                    }
                }
            }
            item.now = item.spec.placed(item.progress_m);
        }
    }

    /// Obstacle `i` bumped the robot: a moving one steps back along its route until it is
    /// `step_back_clearance_m` from the body (at most [`MAX_STEP_BACK_M`], or to its start),
    /// waits `bump_wait_s`, then walks on. A standing one does nothing.
    pub fn bump(&mut self, i: usize) {
        let item = &mut self.items[i];
        if item.spec.motion.is_some() {
            item.phase = Phase::SteppingBack { stepped_m: 0.0 };
        }
    }

    /// Whether obstacle `i` is stepping back or waiting after a bump.
    pub fn is_yielding(&self, i: usize) -> bool {
        self.items[i].phase != Phase::Walking
    }

    /// The distance at which the IR sensors see the nearest obstacle along a ray, or `None`
    /// within `max_range`. It is the geometric distance d to the surface hit, scaled by
    /// 1/√reflectivity: the returned intensity falls as reflectivity/d², and the sensor reads
    /// the distance at which Table 4.2's surface would return as much (a surface of
    /// reflectivity 1 reads its true distance, exactly).
    pub fn ray_cast(&self, origin: &Point2<f64>, direction: &Vector2<f64>, max_range: f64) -> Option<f64> {
        self.items
            .iter()
            .filter_map(|item| item.now.ray_cast(origin, direction).map(|t| t * item.range_scale))
            .filter(|&t| t <= max_range)
            .reduce(f64::min)
    }

    /// Clearance between a disc of `radius` at `centre` and the nearest obstacle (negative:
    /// overlap). Infinite in an empty world.
    pub fn clearance(&self, centre: &Point2<f64>, radius: f64) -> f64 {
        self.shapes().map(|o| o.distance(centre) - radius).fold(f64::INFINITY, f64::min)
    }

    /// The reference point of each moving obstacle now, in scenario order.
    pub fn moving_positions(&self) -> Vec<Point2<f64>> {
        self.items.iter().filter(|item| item.spec.motion.is_some()).map(|item| item.now.reference()).collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rays_hit_each_shape_at_the_hand_computed_distance() {
        let o = Point2::origin();
        let boxed = Obstacle::Box { x: 1.0, y: 0.0, width: 0.2, height: 1.0, angle: 0.0 };
        assert!((boxed.ray_cast(&o, &Vector2::x()).unwrap() - 0.9).abs() < 1e-12);
        let wall = Obstacle::Wall { x0: -1.0, y0: 0.5, x1: 1.0, y1: 0.5 };
        let diagonal = Vector2::new(1.0, 1.0).normalize();
        assert!((wall.ray_cast(&o, &diagonal).unwrap() - 0.5 * 2f64.sqrt()).abs() < 1e-12);
        assert_eq!(wall.ray_cast(&o, &-Vector2::y()), None);
        let rotated =
            Obstacle::Box { x: 0.0, y: 1.0, width: 0.2, height: 0.2, angle: std::f64::consts::FRAC_PI_4 };
        // A diamond: its lower corner is at y = 1 − 0.1·√2.
        assert!((rotated.ray_cast(&o, &Vector2::y()).unwrap() - (1.0 - 0.1 * 2f64.sqrt())).abs() < 1e-12);
    }

    #[test]
    fn box_distance_is_signed() {
        let b = Obstacle::Box { x: 0.0, y: 0.0, width: 2.0, height: 1.0, angle: 0.0 };
        assert!((b.distance(&Point2::new(2.0, 0.0)) - 1.0).abs() < 1e-12);
        assert!((b.distance(&Point2::new(0.0, 0.25)) + 0.25).abs() < 1e-12);
        assert!((b.distance(&Point2::new(4.0, 4.5)) - 5.0).abs() < 1e-12); // corner (1, 0.5): 3-4-5
    }

    #[test]
    fn clearance_of_the_body_is_the_gap_to_the_nearest_obstacle() {
        let world = World::fixed(vec![Obstacle::Circle { x: 1.0, y: 0.0, radius: 0.1 }]);
        assert!((world.clearance(&Point2::origin(), 0.1) - 0.8).abs() < 1e-12);
    }

    fn walker(mode: MotionMode, waypoints: Vec<[f64; 2]>, start_delay_s: f64) -> WorldObstacle {
        WorldObstacle {
            shape: Obstacle::Circle { x: 0.0, y: 0.0, radius: 0.1 },
            reflectivity: 1.0,
            motion: Some(Motion { waypoints, speed_m_s: 0.5, mode, start_delay_s, ..Motion::walking() }),
        }
    }

    fn centre_at(o: &WorldObstacle, t: f64) -> (f64, f64) {
        let p = o.at_time(t).reference();
        ((p.x * 1e9).round() / 1e9, (p.y * 1e9).round() / 1e9)
    }

    #[test]
    fn a_walker_goes_round_a_polyline_in_a_loop_and_retraces_it_back_and_forth() {
        // An L: (0, 0) → (1, 0) → (1, 1), at 0.5 m/s, after 2 s standing.
        let route = vec![[1.0, 0.0], [1.0, 1.0]];
        let looped = walker(MotionMode::Loop, route.clone(), 2.0);
        let there_and_back = walker(MotionMode::BackAndForth, route, 2.0);
        for o in [&looped, &there_and_back] {
            assert_eq!(centre_at(o, 0.0), (0.0, 0.0));
            assert_eq!(centre_at(o, 2.0), (0.0, 0.0), "it stands until its delay is over");
            assert_eq!(centre_at(o, 3.0), (0.5, 0.0));
            assert_eq!(centre_at(o, 5.0), (1.0, 0.5), "round the corner");
            assert_eq!(centre_at(o, 6.0), (1.0, 1.0));
        }
        // The loop closes along the diagonal back to the start (√2 long) ...
        let diagonal = ((1.0 - 0.5 / 2f64.sqrt()) * 1e9).round() / 1e9;
        assert_eq!(centre_at(&looped, 7.0), (diagonal, diagonal));
        assert_eq!(centre_at(&looped, 6.0 + 2.0 * 2f64.sqrt()), (0.0, 0.0));
        assert_eq!(centre_at(&looped, 7.0 + 2.0 * 2f64.sqrt()), (0.5, 0.0), "and round again");
        // ... the other retraces its steps.
        assert_eq!(centre_at(&there_and_back, 7.0), (1.0, 0.5));
        assert_eq!(centre_at(&there_and_back, 9.0), (0.5, 0.0));
        assert_eq!(centre_at(&there_and_back, 10.0), (0.0, 0.0));
        assert_eq!(centre_at(&there_and_back, 11.0), (0.5, 0.0), "and out again");
        // Step by step, the world walks it the same way.
        let mut world = World::new(std::slice::from_ref(&there_and_back));
        let far = Point2::new(50.0, 50.0);
        for k in 1..=5000 {
            world.advance(k as f64 * 0.001, 0.001, &far, 0.1);
        }
        assert!((world.shape(0).reference() - Point2::new(1.0, 0.5)).norm() < 1e-9);
    }

    #[test]
    fn rays_and_clearance_see_a_moving_obstacle_where_it_is_at_that_time() {
        // A post walking from (1, -1) up to (1, 1) at 0.5 m/s, crossing the x axis at t = 2 s.
        let post = WorldObstacle {
            shape: Obstacle::Circle { x: 1.0, y: -1.0, radius: 0.1 },
            reflectivity: 1.0,
            motion: Some(Motion { waypoints: vec![[1.0, 1.0]], speed_m_s: 0.5, ..Motion::walking() }),
        };
        let mut world = World::new(&[post]);
        let (o, x) = (Point2::origin(), Vector2::x());
        assert_eq!(world.ray_cast(&o, &x, 5.0), None, "at t = 0 it is off the ray");
        world.at_time(2.0);
        assert!((world.ray_cast(&o, &x, 5.0).unwrap() - 0.9).abs() < 1e-12);
        assert!((world.clearance(&o, 0.1) - 0.8).abs() < 1e-12);
        world.at_time(3.0);
        assert_eq!(world.ray_cast(&o, &x, 5.0), None, "gone past");
        assert!((world.clearance(&Point2::new(1.0, 0.0), 0.1) - 0.3).abs() < 1e-12);
        assert_eq!(world.moving_positions(), vec![Point2::new(1.0, 0.5)]);
    }

    #[test]
    fn a_bumped_walker_steps_back_out_of_contact_waits_and_walks_on() {
        // Walking along +x from (0, 0) at 0.5 m/s toward a body of radius 0.1 at (1, 0).
        let o = walker(MotionMode::BackAndForth, vec![[3.0, 0.0]], 0.0);
        let mut world = World::new(&[o]);
        let (body, radius, dt) = (Point2::new(1.0, 0.0), 0.1, 0.001);
        let mut t = 0.0;
        let gap = |w: &World| w.shape(0).distance(&body) - radius;
        while gap(&world) >= 0.0 {
            t += dt;
            world.advance(t, dt, &body, radius);
        }
        assert!((t - 1.6).abs() < 0.002, "touches when its centre is 0.2 m short: {t}");
        world.bump(0);
        assert!(world.is_yielding(0));
        // It steps back at its speed until 5 cm clear: 0.1 s.
        while matches!(world.items[0].phase, Phase::SteppingBack { .. }) {
            t += dt;
            world.advance(t, dt, &body, radius);
        }
        assert!((gap(&world) - 0.05).abs() < 0.001, "{}", gap(&world));
        let waiting_from = t;
        let stood = world.shape(0).reference();
        while world.is_yielding(0) {
            t += dt;
            world.advance(t, dt, &body, radius);
            if world.is_yielding(0) {
                assert_eq!(world.shape(0).reference(), stood, "it waits where it stepped back to");
            }
        }
        assert!((t - waiting_from - 2.0).abs() < 0.002, "it waits bump_wait_s: {}", t - waiting_from);
        t += dt;
        world.advance(t, dt, &body, radius);
        assert!(world.shape(0).reference().x > stood.x, "then walks on toward the body again");
    }

    #[test]
    fn a_dark_surface_reads_farther_by_the_root_of_its_reflectivity() {
        let post = Obstacle::Circle { x: 0.3, y: 0.0, radius: 0.1 };
        let (o, x) = (Point2::origin(), Vector2::x());
        let bright = World::new(&[post.into()]);
        assert_eq!(bright.ray_cast(&o, &x, 5.0), post.ray_cast(&o, &x), "reflectivity 1: the true distance");
        // Intensity ∝ ρ/d²: a quarter of the light reads at twice the distance.
        let dark = World::new(&[WorldObstacle { reflectivity: 0.25, ..post.into() }]);
        assert!((dark.ray_cast(&o, &x, 5.0).unwrap() - 0.4).abs() < 1e-12);
        assert_eq!(dark.ray_cast(&o, &x, 0.3), None, "beyond the range once it reads farther");
        assert_eq!(
            dark.clearance(&o, 0.1),
            bright.clearance(&o, 0.1),
            "the body still touches it where it is"
        );
    }
}
