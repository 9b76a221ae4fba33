//! Behaviour of the whole cycle with the handout's strategy, closed around a kinematic model of
//! the robot.

use std::f64::consts::PI;

use detour_core::avoidance::Strategy;
use detour_core::config::CoreConfig;
use detour_core::cycle::{Controller, ControllerState, Mode, Step, step};
use detour_core::frames::{Pose, SENSOR_ANGLES_RAD};
use nalgebra::Point2;
use proptest::prelude::*;

const NOTHING_IN_RANGE: [u16; 6] = [0; 6];
const BLOCKED: u16 = 2727; // Table 4.2: 4 cm

fn controller() -> Controller {
    let mut config = CoreConfig::default();
    config.avoidance.strategy = Strategy::Handout;
    Controller::new(config).unwrap()
}

/// Drives the robot with the commanded wheel speeds, integrated by forward kinematics at
/// 100 Hz, until the goal is reached or `seconds` pass. No obstacles: the IR sees nothing.
fn drive(start: Pose, goal: Point2<f64>, seconds: f64) -> (Pose, Step) {
    let c = controller();
    let dt = 0.01;
    let (mut pose, mut state) = (start, ControllerState::default());
    let mut last = Step::hold(Mode::Waiting, &start);
    for _ in 0..(seconds / dt) as usize {
        last = step(&c, &mut state, &NOTHING_IN_RANGE, &pose, Some(&goal));
        if last.diagnostics.mode == Mode::GoalReached {
            break;
        }
        let rate = c.kinematics().forward(&last.wheels, pose.theta);
        pose = Pose::new(pose.x + rate.x * dt, pose.y + rate.y * dt, pose.theta + rate.z * dt);
    }
    (pose, last)
}

#[test]
fn demo_goal_is_reached_within_a_centimetre_without_obstacles() {
    let goal = Point2::new(0.7, 1.0);
    let (pose, last) = drive(Pose::default(), goal, 30.0);
    assert_eq!(last.diagnostics.mode, Mode::GoalReached);
    assert!((pose.x - 0.7).abs() < 0.01 && (pose.y - 1.0).abs() < 0.01, "{pose:?}");
}

#[test]
fn a_goal_behind_the_robot_is_still_reached() {
    for theta in [PI, 0.75 * PI, -0.75 * PI, PI / 2.0] {
        let goal = Point2::new(0.7, 1.0);
        let (pose, last) = drive(Pose::new(0.0, 0.0, theta + 1.0f64.atan2(0.7)), goal, 40.0);
        assert_eq!(last.diagnostics.mode, Mode::GoalReached, "start heading {theta}");
        assert!((pose.position() - goal).norm() < 0.01, "{pose:?}");
    }
}

#[test]
fn no_goal_means_a_zero_command() {
    let out = step(&controller(), &mut ControllerState::default(), &NOTHING_IN_RANGE, &Pose::default(), None);
    assert_eq!(out.diagnostics.mode, Mode::Waiting);
    assert_eq!(out.wheels, [0.0; 3]);
}

#[test]
fn a_raw_value_beyond_12_bits_stops_the_robot() {
    let raw = [0, 0, 0, 4096, 0, 0];
    let out = step(
        &controller(),
        &mut ControllerState::default(),
        &raw,
        &Pose::default(),
        Some(&Point2::new(1.0, 0.0)),
    );
    assert_eq!(out.diagnostics.mode, Mode::InvalidInput);
    assert_eq!(out.wheels, [0.0; 3]);
}

#[test]
fn goal_reached_holds_until_the_error_clearly_grows() {
    let c = controller();
    let goal = Point2::new(1.0, 0.0);
    // Each probe advances its own copy of the state it is given.
    let at = |x: f64, mut state: ControllerState| {
        step(&c, &mut state, &NOTHING_IN_RANGE, &Pose::new(x, 0.0, 0.0), Some(&goal))
    };
    let mut reached = ControllerState::default();
    let out = step(&c, &mut reached, &NOTHING_IN_RANGE, &Pose::new(0.999, 0.0, 0.0), Some(&goal));
    assert_eq!(out.diagnostics.mode, Mode::GoalReached);
    assert_eq!(out.wheels, [0.0; 3]);
    // 4 mm away: inside the 5 mm release distance, so it stays stopped…
    assert_eq!(at(0.996, reached).diagnostics.mode, Mode::GoalReached);
    // …but a fresh approach at 4 mm keeps driving (tolerance 2 mm).
    assert_eq!(at(0.996, ControllerState::default()).diagnostics.mode, Mode::GoToGoal);
    // 6 mm away after being pushed: it drives back.
    assert_eq!(at(0.994, reached).diagnostics.mode, Mode::GoToGoal);
}

#[test]
fn an_obstacle_ahead_switches_to_avoidance_and_never_drives_into_it() {
    let c = controller();
    // S_4 (30°) and S_5 (−30°) see something 4 cm ahead; the goal is straight ahead.
    let raw = [0, 0, 0, 0, BLOCKED, BLOCKED];
    let out = step(&c, &mut ControllerState::default(), &raw, &Pose::default(), Some(&Point2::new(1.0, 0.0)));
    assert_eq!(out.diagnostics.mode, Mode::Avoid);
    assert!(out.diagnostics.v <= 0.0, "must not move forward into the obstacle: v = {}", out.diagnostics.v);
    let rate = c.kinematics().forward(&out.wheels, 0.0);
    assert!(rate.x <= 1e-12, "base-frame velocity toward the obstacle: {rate}");
}

#[test]
fn surrounded_on_all_sides_the_robot_rotates_in_place_toward_the_widest_gap() {
    let c = controller();
    let mut raw = [BLOCKED; 6];
    raw[1] = 2000; // S_1 (150°) is the farthest, still under d_free
    let out = step(&c, &mut ControllerState::default(), &raw, &Pose::default(), Some(&Point2::new(1.0, 0.0)));
    assert_eq!(out.diagnostics.mode, Mode::Escape);
    let rate = c.kinematics().forward(&out.wheels, 0.0);
    assert!(rate.x.abs() < 1e-12 && rate.y.abs() < 1e-12, "no translation: {rate}");
    assert!(rate.z > 0.0, "turns counter-clockwise toward S_1 at {}", SENSOR_ANGLES_RAD[1]);
}

#[test]
fn avoidance_holds_its_temporary_goal_until_reached_and_clear() {
    let c = controller();
    let goal = Point2::new(1.0, 0.0);
    let mut state = ControllerState::default();
    let at_risk = step(&c, &mut state, &[0, 0, 0, 0, BLOCKED, 0], &Pose::default(), Some(&goal));
    assert_eq!(at_risk.diagnostics.mode, Mode::Avoid);
    let target = state.temporary_goal.expect("a temporary goal while avoiding");
    // 9 cm (between d_min and d_free), robot turned: the temporary goal stays put in F^0.
    let raw_9cm = (f64::ln(0.09 / c.config().ir.c1) / -c.config().ir.c2).powi(2).round() as u16;
    let turned = Pose::new(0.0, 0.0, 0.4);
    let between = step(&c, &mut state, &[0, 0, 0, 0, raw_9cm, 0], &turned, Some(&goal));
    assert_eq!(between.diagnostics.mode, Mode::Avoid, "d = {}", between.diagnostics.min_distance_m);
    assert_eq!(state.temporary_goal, Some(target));
    // Clear of the obstacle (Eq. 4.5) but not yet at the temporary goal: still avoiding.
    let clear = step(&c, &mut state, &NOTHING_IN_RANGE, &turned, Some(&goal));
    assert_eq!(clear.diagnostics.mode, Mode::Avoid);
    // At the temporary goal and clear: the final goal is restored.
    let there = Pose::new(target.x, target.y, 0.0);
    let restored = step(&c, &mut state, &NOTHING_IN_RANGE, &there, Some(&goal));
    assert_eq!(restored.diagnostics.mode, Mode::GoToGoal);
    assert_eq!(state.temporary_goal, None);
}

fn finite_step(out: &Step) -> bool {
    let d = &out.diagnostics;
    out.wheels.iter().all(|w| w.is_finite())
        && [d.min_distance_m, d.error.rho, d.error.alpha, d.error.beta, d.v, d.omega, d.target.x, d.target.y]
            .iter()
            .all(|x| x.is_finite())
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(2000))]
    #[test]
    fn every_finite_input_gives_a_finite_saturated_command(
        raw in proptest::array::uniform6(0u16..=4095),
        x in -1e3..1e3f64, y in -1e3..1e3f64, theta in -1e3..1e3f64,
        gx in -1e3..1e3f64, gy in -1e3..1e3f64,
        reached in any::<bool>(), at_risk in any::<bool>(), reverse in any::<bool>(),
    ) {
        let c = controller();
        let mut state = ControllerState {
            risk: if at_risk { detour_core::avoidance::Risk::AtRisk } else { Default::default() },
            direction: if reverse { detour_core::controller::Direction::Reverse } else { Default::default() },
            goal_reached: reached,
            temporary_goal: at_risk.then(|| Point2::new(gx * 0.5, gy * 0.5)),
            ..Default::default()
        };
        let out = step(&c, &mut state, &raw, &Pose::new(x, y, theta), Some(&Point2::new(gx, gy)));
        prop_assert!(finite_step(&out), "{out:?}");
        let limit = c.config().robot.max_wheel_speed_rad_s;
        prop_assert!(out.wheels.iter().all(|w| w.abs() <= limit + 1e-9));
    }
}
