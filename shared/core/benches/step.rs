//! Micro-benchmark of the control cycle: `cargo bench -p detour-core`.
//!
//! The handout's strategy, and the guarded one with its obstacle memory empty and full: every
//! point near enough to be checked by the direction search and the safety layer, in the order
//! generated or sorted by bearing; or along two walls, as a robot driving between them fills it.

use detour_core::avoidance::Strategy;
use detour_core::config::CoreConfig;
use detour_core::cycle::{Controller, ControllerState, step};
use detour_core::frames::Pose;
use detour_core::obstacle_memory::MEMORY_CAPACITY;
use divan::black_box;
use nalgebra::Point2;

fn main() {
    divan::main();
}

/// Far-range readings everywhere (go-to-goal), an obstacle 4 cm from S_3 and S_4 (avoid), and
/// every sensor 4 cm from an obstacle: no beam clears a remembered point, so a full memory stays
/// full and each of the cycle's 18 hits replaces one of its oldest points.
const READINGS: [(&str, [u16; 6]); 3] =
    [("free", [76u16; 6]), ("obstacle", [76, 76, 900, 2727, 2727, 76]), ("blocked", [2727; 6])];

fn controller(strategy: Strategy) -> Controller {
    let mut config = CoreConfig::default();
    config.avoidance.strategy = strategy;
    Controller::new(config).unwrap()
}

/// Where the robot is in every case.
fn robot_pose() -> Pose {
    Pose::new(0.2, 0.3, 0.4)
}

/// Each call advances a fresh copy of `state` (made outside the timed region), so that every
/// sample starts from the same state.
fn bench(bencher: divan::Bencher, controller: &Controller, state: &ControllerState, raw: [u16; 6]) {
    let goal = Point2::new(0.7, 1.0);
    let pose = robot_pose();
    bencher.with_inputs(|| *state).bench_local_refs(|state| {
        step(black_box(controller), black_box(state), black_box(&raw), black_box(&pose), Some(&goal))
    });
}

#[divan::bench(args = READINGS)]
fn handout(bencher: divan::Bencher, (_, raw): (&str, [u16; 6])) {
    bench(bencher, &controller(Strategy::Handout), &ControllerState::default(), raw);
}

#[divan::bench(args = READINGS)]
fn guarded_empty_memory(bencher: divan::Bencher, (_, raw): (&str, [u16; 6])) {
    bench(bencher, &controller(Strategy::Guarded), &ControllerState::default(), raw);
}

#[divan::bench(args = READINGS)]
fn guarded_full_memory(bencher: divan::Bencher, (_, raw): (&str, [u16; 6])) {
    bench(bencher, &controller(Strategy::Guarded), &full_memory(around(false)), raw);
}

/// The same points stored in order of bearing, as a robot passing along surfaces stores them:
/// a direction's blockers then sit together, far down the array for most directions.
#[divan::bench(args = READINGS)]
fn guarded_full_memory_by_bearing(bencher: divan::Bencher, (_, raw): (&str, [u16; 6])) {
    bench(bencher, &controller(Strategy::Guarded), &full_memory(around(true)), raw);
}

/// The memory as a robot leaves it after driving between two walls 0.5 m apart: points along
/// 1.5 m of each (the distance after which points are forgotten), from 1.2 m behind the robot
/// to 0.3 m ahead, about half of them within the beams' reach. The clutter sweep's fullest
/// memories are like this one: of 200 points or more, half within 0.5 m of the robot.
#[divan::bench(args = READINGS)]
fn guarded_full_memory_along_walls(bencher: divan::Bencher, (_, raw): (&str, [u16; 6])) {
    bench(bencher, &controller(Strategy::Guarded), &full_memory(along_walls()), raw);
}

/// Past the cold-start scan, with a full memory of `points`.
fn full_memory(points: Vec<Point2<f64>>) -> ControllerState {
    let mut state = ControllerState::default();
    state.guarded.phase = detour_core::guarded::Phase::GoToGoal;
    for point in points {
        state.memory.insert(point);
    }
    state
}

/// Points 12 to 30 cm from the robot, all around it, in the order they are generated or sorted
/// by bearing.
fn around(by_bearing: bool) -> Vec<Point2<f64>> {
    let mut points: Vec<(f64, f64)> =
        (0..MEMORY_CAPACITY).map(|k| (k as f64 * 0.37, 0.12 + 0.18 * (k % 7) as f64 / 6.0)).collect();
    if by_bearing {
        points.sort_by(|a, b| {
            a.0.rem_euclid(std::f64::consts::TAU).total_cmp(&b.0.rem_euclid(std::f64::consts::TAU))
        });
    }
    points
        .into_iter()
        .map(|(angle, range)| Point2::new(0.2 + range * angle.cos(), 0.3 + range * angle.sin()))
        .collect()
}

/// Points on the walls either side of the robot's heading, 0.25 m away, stored as it passed
/// them: the two walls' points alternate, from the farthest behind.
fn along_walls() -> Vec<Point2<f64>> {
    let pose = robot_pose();
    let per_wall = MEMORY_CAPACITY / 2;
    (0..MEMORY_CAPACITY)
        .map(|k| {
            let along = -1.2 + 1.5 * (k / 2) as f64 / per_wall as f64;
            let lateral = if k % 2 == 0 { 0.25 } else { -0.25 };
            pose.isometry() * Point2::new(along, lateral)
        })
        .collect()
}
