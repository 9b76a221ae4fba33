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

mod common;

use std::f64::consts::PI;

use common::{PHYSICS_DT_S, SECONDS, STEPS_PER_CYCLE, advance, clearance, in_beam, readings};

use detour_core::config::CoreConfig;
use detour_core::cycle::{Controller, ControllerState, step};
use detour_core::frames::{Pose, SENSOR_COUNT};
use detour_core::safety::{SafetyConfig, limit};
use nalgebra::{Point2, Vector2};
use proptest::prelude::*;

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
                commanded = step(&controller, &mut state, &raw, &pose, Some(&goal)).wheels;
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
                let velocity = wanted * limit(&offsets, &wanted, body, f64::INFINITY, &cfg);
                let robot = nalgebra::Rotation2::new(-pose.theta) * velocity;
                commanded = k.saturate(k.robot_wheels(robot.x, robot.y, turn));
            }
            advance(&controller, &mut pose, &mut wheels, &commanded);
            let c = clearance(points.iter(), &pose, body);
            prop_assert!(c > 0.0, "the body reached a point at t = {:.3} s: clearance {c}", tick as f64 * PHYSICS_DT_S);
        }
    }
}
