//! The guarded strategy never drives its body into a point it has seen or remembers: random
//! layouts of obstacle points, the closed loop simulated here (step at 100 Hz → first-order motor
//! lag → forward kinematics at 1 kHz), and the body's clearance to every point that is
//! remembered, or has been inside a beam within the stored range, checked at every physics step.
//! (A point no beam ever saw is out of the property: with a 60° gap between S_4 and S_5 nothing
//! could promise it.)
//!
//! The IR readings come from the same points: each sensor reports the nearest point inside its
//! ±10° cone (the obstacle memory's own beam model), so what the robot sees is consistent with
//! what it remembers and no reading clears a point that is there.

use std::f64::consts::PI;

use detour_core::config::CoreConfig;
use detour_core::cycle::{Controller, ControllerState, step};
use detour_core::frames::{Pose, SENSOR_ANGLES_RAD, SENSOR_COUNT, SensorFrames};
use detour_core::ir_calibration::IrCalibration;
use detour_core::kinematics::WheelSpeeds;
use detour_core::safety::{SafetyConfig, limit};
use nalgebra::{Point2, Vector2};
use proptest::prelude::*;

const PHYSICS_DT_S: f64 = 0.001;
const STEPS_PER_CYCLE: usize = 10;
const BEAM_HALF_ANGLE_RAD: f64 = 10.0 * PI / 180.0;
/// Shorter than the memory's 5 s age limit: every point stays remembered for the whole run.
const SECONDS: f64 = 4.0;

/// Whether `point` is inside sensor `i`'s cone, and its distance from the sensor.
fn in_beam(point: &Point2<f64>, i: usize, pose: &Pose, frames: &SensorFrames) -> Option<f64> {
    let w = point - pose.isometry() * frames.origin(i);
    let axis = pose.theta + SENSOR_ANGLES_RAD[i];
    let axis = Vector2::new(axis.cos(), axis.sin());
    (w.dot(&axis) > 0.0 && w.perp(&axis).abs() <= w.dot(&axis) * BEAM_HALF_ANGLE_RAD.tan()).then(|| w.norm())
}

/// The raw reading each sensor gives for a world of bare points.
fn readings(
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
fn advance(controller: &Controller, pose: &mut Pose, wheels: &mut WheelSpeeds, commanded: &WheelSpeeds) {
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

fn layout() -> impl Strategy<Value = Vec<Point2<f64>>> {
    // Points from 3 cm to 0.8 m of clearance around a robot at the origin, in clusters so that
    // walls and gaps appear as well as isolated posts.
    prop::collection::vec((0.13..0.9f64, -PI..PI, 0usize..6, -PI..PI), 1..12).prop_map(|clusters| {
        clusters
            .into_iter()
            .flat_map(|(r, bearing, n, along)| {
                let centre = Point2::new(r * bearing.cos(), r * bearing.sin());
                let direction = Vector2::new(along.cos(), along.sin());
                (0..=n).map(move |k| centre + direction * (0.02 * k as f64))
            })
            .filter(|p| p.coords.norm() > 0.13)
            .collect()
    })
}

fn clearance<'a>(points: impl Iterator<Item = &'a Point2<f64>>, pose: &Pose, body: f64) -> f64 {
    points.map(|p| (p - pose.position()).norm() - body).fold(f64::INFINITY, f64::min)
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(64))]

    #[test]
    fn the_guarded_closed_loop_never_touches_a_remembered_point(
        points in layout(),
        goal_range in 0.3..1.5f64, goal_bearing in -PI..PI, theta in -PI..PI, remembered in any::<bool>(),
    ) {
        let controller = Controller::new(CoreConfig::default()).unwrap();
        let body = controller.config().robot.body_radius_m;
        let goal = Point2::new(goal_range * goal_bearing.cos(), goal_range * goal_bearing.sin());
        let mut state = ControllerState::default();
        if remembered {
            points.iter().for_each(|p| state.memory.insert(*p));
        }
        let stored_range = controller.config().avoidance.memory.max_hit_distance_m;
        let mut seen = vec![remembered; points.len()];
        let (mut pose, mut wheels, mut commanded) = (Pose::new(0.0, 0.0, theta), [0.0; 3], [0.0; 3]);
        for tick in 0..(SECONDS / PHYSICS_DT_S) as usize {
            if tick % STEPS_PER_CYCLE == 0 {
                let frames = controller.frames();
                for (p, seen) in points.iter().zip(seen.iter_mut()) {
                    *seen |= (0..SENSOR_COUNT).any(|i| in_beam(p, i, &pose, frames).is_some_and(|d| d < stored_range));
                }
                let raw = readings(&points, &pose, frames, &controller.config().ir);
                let out = step(&controller, &state, &raw, &pose, Some(&goal));
                (state, commanded) = (out.state, out.wheels);
            }
            advance(&controller, &mut pose, &mut wheels, &commanded);
            let c = clearance(points.iter().zip(&seen).filter(|(_, s)| **s).map(|(p, _)| p), &pose, body);
            prop_assert!(c > 0.0, "the body reached a point at t = {:.3} s: clearance {c}, pose {pose:?}", tick as f64 * PHYSICS_DT_S);
        }
    }

    #[test]
    fn the_safety_layer_alone_stops_any_command_short_of_every_point(
        points in layout(), speed in 0.05..0.6f64, bearing in -PI..PI, turn in -4.0..4.0f64,
    ) {
        // A reckless strategy: full speed in a fixed direction of the base frame, whatever lies
        // there; only `safety::limit` stands between it and the points.
        let controller = Controller::new(CoreConfig::default()).unwrap();
        let k = controller.kinematics();
        let body = controller.config().robot.body_radius_m;
        let cfg = SafetyConfig::default();
        let wanted = Vector2::new(bearing.cos(), bearing.sin()) * speed;
        let (mut pose, mut wheels, mut commanded) = (Pose::default(), [0.0; 3], [0.0; 3]);
        for tick in 0..(SECONDS / PHYSICS_DT_S) as usize {
            if tick % STEPS_PER_CYCLE == 0 {
                let offsets: Vec<Vector2<f64>> = points.iter().map(|p| p - pose.position()).collect();
                let velocity = wanted * limit(&offsets, &wanted, body, &cfg).scale;
                let robot = nalgebra::Rotation2::new(-pose.theta) * velocity;
                commanded = k.saturate(k.robot_wheels(robot.x, robot.y, turn));
            }
            advance(&controller, &mut pose, &mut wheels, &commanded);
            let c = clearance(points.iter(), &pose, body);
            prop_assert!(c > 0.0, "the body reached a point at t = {:.3} s: clearance {c}", tick as f64 * PHYSICS_DT_S);
        }
    }
}
