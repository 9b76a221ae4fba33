//! The world the robot lives in: obstacles, ray casting for the IR sensors, and the clearance
//! of the robot's circular body.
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
    pub fn validate(&self) -> Result<(), String> {
        let (values, sizes): (Vec<f64>, Vec<f64>) = match *self {
            Obstacle::Circle { x, y, radius } => (vec![x, y, radius], vec![radius]),
            Obstacle::Box { x, y, width, height, angle } => {
                (vec![x, y, width, height, angle], vec![width, height])
            }
            Obstacle::Wall { x0, y0, x1, y1 } => (vec![x0, y0, x1, y1], vec![(x1 - x0).hypot(y1 - y0)]),
        };
        if values.iter().any(|v| !v.is_finite()) {
            return Err(format!("{}: every number must be finite", self.describe()));
        }
        if sizes.iter().any(|s| *s <= 0.0) {
            return Err(format!("{}: sizes must be positive", self.describe()));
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

/// The obstacles of a scenario.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct World {
    pub obstacles: Vec<Obstacle>,
}

impl World {
    /// The nearest hit along a ray, or `None` within `max_range`.
    pub fn ray_cast(&self, origin: &Point2<f64>, direction: &Vector2<f64>, max_range: f64) -> Option<f64> {
        self.obstacles
            .iter()
            .filter_map(|o| o.ray_cast(origin, direction))
            .filter(|&t| t <= max_range)
            .reduce(f64::min)
    }

    /// Clearance between a disc of `radius` at `centre` and the nearest obstacle (negative:
    /// overlap). Infinite in an empty world.
    pub fn clearance(&self, centre: &Point2<f64>, radius: f64) -> f64 {
        self.obstacles.iter().map(|o| o.distance(centre) - radius).fold(f64::INFINITY, f64::min)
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
        let world = World { obstacles: vec![Obstacle::Circle { x: 1.0, y: 0.0, radius: 0.1 }] };
        assert!((world.clearance(&Point2::origin(), 0.1) - 0.8).abs() < 1e-12);
    }
}
