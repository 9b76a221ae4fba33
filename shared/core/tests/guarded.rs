//! Behaviour of the guarded strategy in closed loop: cold start, traps, gaps, a goal by a wall.

mod common;

use common::{PHYSICS_DT_S, STEPS_PER_CYCLE, advance, clearance, readings, wall};
use detour_core::config::CoreConfig;
use detour_core::cycle::{Controller, ControllerState, Mode, step};
use detour_core::frames::Pose;
use detour_core::kinematics::{RobotGeometry, WheelSpeeds};
use nalgebra::{Point2, Vector2};

/// One closed-loop run: the pose and mode at every control cycle, the commands, and the closest
/// approach.
struct Run {
    trace: Vec<(Pose, Mode)>,
    commands: Vec<WheelSpeeds>,
    min_clearance_m: f64,
}

fn run(points: &[Point2<f64>], start: Pose, goal: Point2<f64>, seconds: f64) -> Run {
    run_with(CoreConfig::default(), points, start, goal, seconds)
}

fn run_with(config: CoreConfig, points: &[Point2<f64>], start: Pose, goal: Point2<f64>, seconds: f64) -> Run {
    let controller = Controller::new(config).unwrap();
    let body = controller.config().robot.body_radius_m;
    let (mut state, mut pose, mut wheels, mut commanded) =
        (ControllerState::default(), start, [0.0; 3], [0.0; 3]);
    let (mut trace, mut commands) = (Vec::new(), Vec::new());
    let mut min_clearance_m = f64::INFINITY;
    for tick in 0..(seconds / PHYSICS_DT_S) as usize {
        if tick % STEPS_PER_CYCLE == 0 {
            let raw = readings(points, &pose, controller.frames(), &controller.config().ir);
            let out = step(&controller, &mut state, &raw, &pose, Some(&goal));
            commanded = out.wheels;
            trace.push((pose, out.diagnostics.mode));
            commands.push(out.wheels);
        }
        advance(&controller, &mut pose, &mut wheels, &commanded);
        min_clearance_m = min_clearance_m.min(clearance(points.iter(), &pose, body));
    }
    Run { trace, commands, min_clearance_m }
}

/// Whether the run ends held within ±1 cm of `goal` for its last `hold_s` seconds.
fn held_at(run: &Run, goal: &Point2<f64>, hold_s: f64) -> bool {
    let cycles = (hold_s / (PHYSICS_DT_S * STEPS_PER_CYCLE as f64)) as usize;
    run.trace[run.trace.len() - cycles..]
        .iter()
        .all(|(p, _)| (p.x - goal.x).abs() <= 0.01 && (p.y - goal.y).abs() <= 0.01)
}

#[test]
fn a_cold_start_turns_in_place_before_it_translates() {
    let controller = Controller::new(CoreConfig::default()).unwrap();
    let out = step(
        &controller,
        &mut ControllerState::default(),
        &[76; 6],
        &Pose::default(),
        Some(&Point2::new(1.0, 0.0)),
    );
    assert_eq!(out.diagnostics.mode, Mode::Scan);
    let rate = controller.kinematics().forward(&out.wheels, 0.0);
    assert!(rate.xy().norm() < 1e-12 && rate.z.abs() > 1.0, "turning in place: {rate}");
    // The scan is short: translating within half a second.
    let r = run(&[], Pose::default(), Point2::new(1.0, 0.0), 0.6);
    assert!(r.trace.iter().any(|(_, m)| *m == Mode::GoToGoal));
}

#[test]
fn a_goal_closer_to_a_wall_than_d_min_is_reached_within_a_centimetre_and_held() {
    // A wall along y = 0.5; the goal leaves 4 cm between the body and the wall (d_min is 8 cm).
    let points = wall(Point2::new(-0.5, 0.5), Point2::new(1.5, 0.5));
    let goal = Point2::new(0.5, 0.5 - 0.10 - 0.04);
    let r = run(&points, Pose::new(0.0, -0.3, 0.0), goal, 12.0);
    assert!(r.min_clearance_m > 0.0, "touched the wall: {}", r.min_clearance_m);
    assert!(held_at(&r, &goal, 2.0), "last pose {:?}", r.trace.last());
}

#[test]
fn a_u_shaped_trap_open_toward_the_start_is_left_for_the_goal_behind_it() {
    // The U's inside is 40 cm wide and 30 cm deep, straight on the way to the goal.
    let points: Vec<_> = [
        wall(Point2::new(0.75, -0.2), Point2::new(0.75, 0.2)),
        wall(Point2::new(0.45, 0.2), Point2::new(0.75, 0.2)),
        wall(Point2::new(0.45, -0.2), Point2::new(0.75, -0.2)),
    ]
    .concat();
    let goal = Point2::new(1.2, 0.0);
    let r = run(&points, Pose::default(), goal, 40.0);
    assert!(r.min_clearance_m > 0.0, "touched the U: {}", r.min_clearance_m);
    assert!(r.trace.iter().any(|(_, m)| *m == Mode::FollowBoundary), "it had to follow the boundary");
    assert!(held_at(&r, &goal, 1.0), "last pose {:?}", r.trace.last());
}

/// Two long walls across the way at x = 0.5 with a gap of `width` centred on it.
fn gap(width: f64) -> Vec<Point2<f64>> {
    let half = width / 2.0;
    [
        wall(Point2::new(0.5, half), Point2::new(0.5, 1.0)),
        wall(Point2::new(0.5, -half), Point2::new(0.5, -1.0)),
    ]
    .concat()
}

#[test]
fn a_gap_sixteen_centimetres_wider_than_the_body_is_driven_through() {
    let (points, goal) = (gap(0.36), Point2::new(1.0, 0.0));
    let r = run(&points, Pose::default(), goal, 20.0);
    assert!(r.min_clearance_m > 0.0, "touched a wall: {}", r.min_clearance_m);
    assert!(held_at(&r, &goal, 1.0), "last pose {:?}", r.trace.last());
    let crossing =
        r.trace.windows(2).find(|w| w[0].0.x < 0.5 && w[1].0.x >= 0.5).expect("it crosses x = 0.5");
    assert!(crossing[1].0.y.abs() < 0.18, "through the gap, not around the walls: {:?}", crossing[1].0);
}

#[test]
fn a_gap_eight_centimetres_wider_than_the_body_is_driven_through_when_it_is_the_way() {
    // 4 cm each side of the body: the way to the goal, straight ahead.
    let (points, goal) = (gap(0.28), Point2::new(1.0, 0.0));
    let r = run(&points, Pose::default(), goal, 20.0);
    assert!(r.min_clearance_m > 0.0, "touched a wall: {}", r.min_clearance_m);
    assert!(held_at(&r, &goal, 1.0), "last pose {:?}", r.trace.last());
    let crossing =
        r.trace.windows(2).find(|w| w[0].0.x < 0.5 && w[1].0.x >= 0.5).expect("it crosses x = 0.5");
    assert!(crossing[1].0.y.abs() < 0.14, "through the gap, not around the walls: {:?}", crossing[1].0);
}

#[test]
fn a_wall_end_a_few_centimetres_beside_the_way_is_seen_and_passed() {
    // The end sits 4 to 7 cm right of the straight line to the goal and the wall recedes to the
    // right: without the sway the end stays between S_3's cone and S_4's all the way in, and the
    // body runs into it (sweep seed 1000243).
    for (beside, recede_rad) in [(0.04, -0.2), (0.05, -0.2), (0.05, -0.4), (0.07, -0.4)] {
        let end = Point2::new(0.5, -beside);
        let points = wall(end, end + Vector2::new(f64::cos(recede_rad), f64::sin(recede_rad)) * 0.4);
        let goal = Point2::new(1.2, 0.0);
        let r = run(&points, Pose::new(0.0, 0.0, -std::f64::consts::FRAC_PI_3), goal, 15.0);
        assert!(r.min_clearance_m > 0.0, "{beside} m beside: touched the wall's end, {}", r.min_clearance_m);
        assert!(held_at(&r, &goal, 1.0), "{beside} m beside: last pose {:?}", r.trace.last());
    }
}

#[test]
fn with_an_acceleration_limit_no_command_changes_faster_and_the_gap_is_still_driven_through() {
    // 40 rad/s² on a wheel of 2.4 cm: the body can always slow at 0.96 m/s².
    let robot = RobotGeometry { max_wheel_accel_rad_s2: Some(40.0), ..Default::default() };
    let (points, goal) = (gap(0.36), Point2::new(1.0, 0.0));
    let r = run_with(CoreConfig { robot, ..Default::default() }, &points, Pose::default(), goal, 20.0);
    let steps = std::iter::once([0.0; 3]).chain(r.commands.iter().copied()).collect::<Vec<_>>();
    for pair in steps.windows(2) {
        let change = (0..3).map(|i| (pair[1][i] - pair[0][i]).abs()).fold(0.0, f64::max);
        assert!(change <= 40.0 * 0.01 + 1e-12, "a wheel changed by {change} rad/s in a cycle: {pair:?}");
    }
    assert!(r.min_clearance_m > 0.0, "touched a wall: {}", r.min_clearance_m);
    assert!(held_at(&r, &goal, 1.0), "last pose {:?}", r.trace.last());
}
