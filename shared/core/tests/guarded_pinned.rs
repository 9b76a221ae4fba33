//! The guarded strategy's cycles are pinned bit for bit, so that work on its speed cannot change
//! what it does: the 1000-run sweeps of docs/robustness.md stay valid only as long as every
//! output of `step` is the same.
//!
//! Closed-loop runs in worlds of random walls and posts (the test world of `common`), started
//! anywhere, with goals beside, behind and inside clutter, drive the obstacle memory full and the
//! strategy through every phase; now and then a pose jump, a burst of random readings or a goal
//! change is injected. Every output bit (wheels, diagnostics, the whole next state with every
//! remembered point) enters an FNV-1a hash: the points by their bits, the rest through `Debug`,
//! which prints each `f64` in its shortest round-trip form, so two values hash alike only if
//! they are the same bits.

mod common;

use std::fmt::Write;

use common::{STEPS_PER_CYCLE, XorShift, advance, readings, wall};
use detour_core::config::CoreConfig;
use detour_core::cycle::{Controller, ControllerState, Mode, Step, step};
use detour_core::frames::Pose;
use detour_core::obstacle_memory::MEMORY_CAPACITY;
use nalgebra::{Point2, Vector2};

/// The hash of every cycle of every run: work on the strategy's speed keeps it; a change of
/// what the strategy does or holds records it anew, and its commit says why.
const RECORDED: u64 = 0x7b20_0c31_fa20_cb90;

/// FNV-1a over the `Debug` text of each cycle's output and the bits of every remembered point.
struct Fnv {
    hash: u64,
    text: String,
}

impl Fnv {
    fn step(&mut self, out: &Step, s: &ControllerState) {
        self.text.clear();
        write!(
            self.text,
            "{:?}{:?}{:?}{:?}{:?}{:?}{:?}{}{:?}",
            out.wheels,
            out.diagnostics,
            s.risk,
            s.temporary_goal,
            s.direction,
            s.goal_reached,
            s.guarded,
            s.memory.cycle(),
            s.memory.odometer_m(),
        )
        .unwrap();
        let text = std::mem::take(&mut self.text);
        self.bytes(text.as_bytes());
        self.text = text;
        for p in s.memory.points() {
            self.bytes(&p.seen_cycle.to_le_bytes());
            self.bytes(&[p.seen_by.bits()]);
            for x in [p.position.x, p.position.y, p.seen_odometer_m] {
                self.bytes(&x.to_bits().to_le_bytes());
            }
        }
    }

    fn bytes(&mut self, bytes: &[u8]) {
        for &b in bytes {
            self.hash ^= u64::from(b);
            self.hash = self.hash.wrapping_mul(0x100_0000_01b3);
        }
    }
}

/// A world of walls and posts (posts as rings of points) within 1.2 m of the origin, every
/// other one inside a room.
fn world(rng: &mut XorShift) -> Vec<Point2<f64>> {
    let mut points = Vec::new();
    if rng.next().is_multiple_of(2) {
        let corners = [(-1.4, -1.4), (1.4, -1.4), (1.4, 1.4), (-1.4, 1.4), (-1.4, -1.4)]
            .map(|(x, y)| Point2::new(x, y));
        corners.windows(2).for_each(|c| points.extend(wall(c[0], c[1])));
    }
    for _ in 0..(2 + rng.next() % 8) {
        let centre = Point2::new(rng.range(-1.2, 1.2), rng.range(-1.2, 1.2));
        if rng.next().is_multiple_of(2) {
            let angle = rng.range(0.0, std::f64::consts::PI);
            let half = Vector2::new(angle.cos(), angle.sin()) * rng.range(0.1, 0.5);
            points.extend(wall(centre - half, centre + half));
        } else {
            let r = rng.range(0.02, 0.12);
            let n = (r / 0.01).ceil() as usize * 6;
            points.extend((0..n).map(|k| {
                let a = k as f64 * std::f64::consts::TAU / n as f64;
                centre + Vector2::new(a.cos(), a.sin()) * r
            }));
        }
    }
    points
}

/// A point at least `clear_m` from every obstacle point, near `around`.
fn free_spot(rng: &mut XorShift, points: &[Point2<f64>], around: Point2<f64>, clear_m: f64) -> Point2<f64> {
    loop {
        let p = around + Vector2::new(rng.range(-0.8, 0.8), rng.range(-0.8, 0.8));
        if points.iter().all(|q| (q - p).norm() > clear_m) {
            return p;
        }
    }
}

/// Runs `runs` closed-loop episodes of `cycles` control cycles each and hashes every output.
fn pinned_hash(runs: usize, cycles: usize) -> (u64, Vec<Mode>, usize) {
    let controller = Controller::new(CoreConfig::default()).unwrap();
    let body = controller.config().robot.body_radius_m;
    let mut rng = XorShift(0x2545_f491_4f6c_dd1d);
    let mut hash = Fnv { hash: 0xcbf2_9ce4_8422_2325, text: String::new() };
    let mut modes = Vec::new();
    let mut fullest = 0;
    let mut in_range = Vec::new();
    for _ in 0..runs {
        let points = world(&mut rng);
        let start = free_spot(&mut rng, &points, Point2::origin(), body + 0.02);
        let goal = free_spot(&mut rng, &points, start, body + 0.01);
        let mut goal = Point2::new(goal.x, goal.y);
        let mut pose = Pose::new(start.x, start.y, rng.range(-4.0, 4.0));
        let (mut state, mut wheels) = (ControllerState::default(), [0.0; 3]);
        for cycle in 0..cycles {
            // Beyond 0.5 m of the centre a point is past the sensors' range (0.4 m from a ring
            // of 0.1 m): leaving it out changes no reading, and keeps the test quick.
            in_range.clear();
            in_range.extend(points.iter().filter(|p| (*p - pose.position()).norm() < 0.5));
            let mut raw = readings(&in_range, &pose, controller.frames(), &controller.config().ir);
            match rng.next() % 200 {
                0 => raw = std::array::from_fn(|_| (rng.next() % 4096) as u16),
                1 => {
                    pose = Pose::new(
                        pose.x + rng.range(-0.04, 0.04),
                        pose.y + rng.range(-0.04, 0.04),
                        pose.theta,
                    )
                }
                2 if cycle % 3 == 0 => goal = free_spot(&mut rng, &points, pose.position(), body + 0.01),
                // Everything within 0.5 m as if seen before: a memory full to its capacity.
                3 => points
                    .iter()
                    .filter(|p| (*p - pose.position()).norm() < 0.5)
                    .for_each(|p| state.memory.insert(*p)),
                _ => {}
            }
            let out = step(&controller, &mut state, &raw, &pose, Some(&goal));
            hash.step(&out, &state);
            if !modes.contains(&out.diagnostics.mode) {
                modes.push(out.diagnostics.mode);
            }
            fullest = fullest.max(state.memory.points().len());
            for _ in 0..STEPS_PER_CYCLE {
                advance(&controller, &mut pose, &mut wheels, &out.wheels);
            }
        }
    }
    (hash.hash, modes, fullest)
}

#[test]
fn the_guarded_strategy_reproduces_the_recorded_cycles_bit_for_bit() {
    let (hash, modes, fullest) = pinned_hash(100, 1000);
    for mode in
        [Mode::Scan, Mode::GoToGoal, Mode::FollowBoundary, Mode::Arrive, Mode::GoalReached, Mode::Escape]
    {
        assert!(modes.contains(&mode), "the runs never reach {mode:?}: {modes:?}");
    }
    assert_eq!(fullest, MEMORY_CAPACITY, "the runs never fill the obstacle memory");
    assert_eq!(hash, RECORDED, "recorded {RECORDED:#x}, got {hash:#x}");
}
