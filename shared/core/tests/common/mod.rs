//! A closed loop for tests: a world of bare obstacle points, IR readings from them with the
//! obstacle memory's own beam model, a first-order motor lag and forward kinematics at 1 kHz.

#![allow(dead_code)] // each test file uses its own part

use std::f64::consts::PI;

use detour_core::cycle::Controller;
use detour_core::frames::{Pose, SENSOR_ANGLES_RAD, SENSOR_COUNT, SensorFrames};
use detour_core::ir_calibration::IrCalibration;
use detour_core::kinematics::WheelSpeeds;
use nalgebra::{Point2, Vector2};

pub const PHYSICS_DT_S: f64 = 0.001;
pub const STEPS_PER_CYCLE: usize = 10;
pub const BEAM_HALF_ANGLE_RAD: f64 = 10.0 * PI / 180.0;
/// Shorter than the memory's 5 s age limit: every point stays remembered for the whole run.
pub const SECONDS: f64 = 4.0;

/// Whether `point` is inside sensor `i`'s cone, and its distance from the sensor.
pub fn in_beam(point: &Point2<f64>, i: usize, pose: &Pose, frames: &SensorFrames) -> Option<f64> {
    let w = point - pose.isometry() * frames.origin(i);
    let axis = pose.theta + SENSOR_ANGLES_RAD[i];
    let axis = Vector2::new(axis.cos(), axis.sin());
    (w.dot(&axis) > 0.0 && w.perp(&axis).abs() <= w.dot(&axis) * BEAM_HALF_ANGLE_RAD.tan()).then(|| w.norm())
}

/// The raw reading each sensor gives for a world of bare points.
pub fn readings(
    points: &[Point2<f64>],
    pose: &Pose,
    frames: &SensorFrames,
    ir: &IrCalibration,
) -> [u16; SENSOR_COUNT] {
    std::array::from_fn(|i| {
        let nearest = points.iter().filter_map(|p| in_beam(p, i, pose, frames)).fold(f64::INFINITY, f64::min);
        // Invert Eq. (4.15): V_raw = (ln(c1 / d) / c2)²; nothing in range reads far.
        let d = nearest.clamp(ir.min_distance_m, ir.max_distance_m);
        ((ir.c1 / d).ln() / ir.c2).powi(2).round().clamp(0.0, 4095.0) as u16
    })
}

/// First-order lag toward the command (exact for a constant command), then forward kinematics.
pub fn advance(controller: &Controller, pose: &mut Pose, wheels: &mut WheelSpeeds, commanded: &WheelSpeeds) {
    let blend = 1.0 - (-PHYSICS_DT_S / 0.03f64).exp();
    for (actual, target) in wheels.iter_mut().zip(commanded) {
        *actual += (target - *actual) * blend;
    }
    let rate = controller.kinematics().forward(wheels, pose.theta);
    *pose = Pose::new(
        pose.x + rate.x * PHYSICS_DT_S,
        pose.y + rate.y * PHYSICS_DT_S,
        pose.theta + rate.z * PHYSICS_DT_S,
    );
}

pub fn clearance<'a>(points: impl Iterator<Item = &'a Point2<f64>>, pose: &Pose, body: f64) -> f64 {
    points.map(|p| (p - pose.position()).norm() - body).fold(f64::INFINITY, f64::min)
}

/// Points every 1 cm along the segment from `a` to `b`.
pub fn wall(a: Point2<f64>, b: Point2<f64>) -> Vec<Point2<f64>> {
    let n = ((b - a).norm() / 0.01).ceil() as usize;
    (0..=n).map(|k| a + (b - a) * (k as f64 / n as f64)).collect()
}

/// A small, seedable generator for the pinned tests: the same draws on every machine.
pub struct XorShift(pub u64);

impl XorShift {
    pub fn next(&mut self) -> u64 {
        self.0 ^= self.0 << 13;
        self.0 ^= self.0 >> 7;
        self.0 ^= self.0 << 17;
        self.0
    }
    pub fn unit(&mut self) -> f64 {
        (self.next() >> 11) as f64 / (1u64 << 53) as f64
    }
    pub fn range(&mut self, lo: f64, hi: f64) -> f64 {
        lo + (hi - lo) * self.unit()
    }
}
