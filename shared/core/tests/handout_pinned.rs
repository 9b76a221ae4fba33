//! The handout's strategy is kept bit for bit: 10 000 deterministic, varied cycles fed back
//! through the state must hash to the recorded value.
//!
//! The inputs come from a fixed xorshift sequence: raw IR readings from far-range to blocked,
//! poses that follow the commanded wheel speeds (with occasional jumps), goals that change now
//! and then. Every output bit (wheels, next state, diagnostics) enters an FNV-1a hash.

mod common;

use common::XorShift;
use detour_core::avoidance::{Risk, Strategy};
use detour_core::config::CoreConfig;
use detour_core::controller::Direction;
use detour_core::cycle::{Controller, ControllerState, Mode, Step, step};
use detour_core::frames::Pose;
use nalgebra::Point2;

/// The hash of the 10 000 cycles. It differs from the lab's arithmetic in one place only: the
/// saturation clamps the largest wheel to the limit, where `w · (limit / peak)` alone could
/// leave it one rounding step above (15.000000000000002 rad/s). Without that clamp (and with
/// the final guard's limit widened by one rounding step) the hash is 0xcb8a_b9e1_3c20_b82b,
/// the value of commit 2a480f0.
const RECORDED: u64 = 0xf466_4fde_b860_ee4a;

struct Fnv(u64);

impl Fnv {
    fn bytes(&mut self, bytes: &[u8]) {
        for &b in bytes {
            self.0 ^= u64::from(b);
            self.0 = self.0.wrapping_mul(0x100_0000_01b3);
        }
    }
    fn f64(&mut self, value: f64) {
        self.bytes(&value.to_bits().to_le_bytes());
    }
    fn step(&mut self, out: &Step, s: &ControllerState) {
        out.wheels.iter().for_each(|&w| self.f64(w));
        self.bytes(&[
            matches!(s.risk, Risk::AtRisk) as u8,
            matches!(s.direction, Direction::Reverse) as u8,
            s.goal_reached as u8,
            s.temporary_goal.is_some() as u8,
        ]);
        if let Some(t) = s.temporary_goal {
            self.f64(t.x);
            self.f64(t.y);
        }
        let d = &out.diagnostics;
        self.bytes(&recorded_value(d.mode).to_le_bytes());
        d.distances.iter().for_each(|&x| self.f64(x));
        for x in [d.min_distance_m, d.error.rho, d.error.alpha, d.error.beta, d.goal_distance_m] {
            self.f64(x);
        }
        for x in [d.target.x, d.target.y, d.v, d.omega] {
            self.f64(x);
        }
        self.bytes(&[d.free_sensors]);
    }
}

/// One raw reading: mostly far-range, often near, sometimes blocked or at the 12-bit limit.
fn raw_reading(rng: &mut XorShift) -> u16 {
    match rng.next() % 8 {
        0..=2 => 76,
        3 => 2727,
        4 => 1084 + (rng.next() % 400) as u16,
        5 => 4095,
        _ => (rng.next() % 4096) as u16,
    }
}

/// The number each mode was hashed as when the hash was recorded: its value on the wire.
fn recorded_value(mode: Mode) -> u32 {
    match mode {
        Mode::Waiting => 0,
        Mode::GoToGoal => 1,
        Mode::Avoid => 2,
        Mode::Escape => 3,
        Mode::GoalReached => 4,
        Mode::InvalidInput => 6,
        Mode::FollowBoundary => 9,
        Mode::Scan => 10,
        Mode::Arrive => 11,
    }
}

/// The hash of the cycles and the modes they went through.
fn pinned_hash(config: CoreConfig) -> (u64, Vec<Mode>) {
    let controller = Controller::new(config).unwrap();
    let mut rng = XorShift(0x9e37_79b9_7f4a_7c15);
    let mut hash = Fnv(0xcbf2_9ce4_8422_2325);
    let mut state = ControllerState::default();
    let mut pose = Pose::default();
    let mut goal = Point2::new(0.7, 1.0);
    let dt = 0.01;
    let mut modes = Vec::new();
    for i in 0..10_000 {
        // Quiet runs with a goal nearby, so that goals are reached, then bursts of obstacles
        // with the pose jumping about.
        let quiet = (i / 400) % 2 == 0;
        if i % 400 == 0 {
            let reach = if quiet { 0.3 } else { 1.5 };
            goal = Point2::new(pose.x + rng.range(-reach, reach), pose.y + rng.range(-reach, reach));
        }
        if !quiet && i % 97 == 0 {
            pose = Pose::new(rng.range(-1.0, 1.0), rng.range(-1.0, 1.0), rng.range(-4.0, 4.0));
        }
        let raw = if quiet { [76; 6] } else { std::array::from_fn(|_| raw_reading(&mut rng)) };
        let goal_in = if i % 1000 < 5 { None } else { Some(&goal) };
        let out = step(&controller, &mut state, &raw, &pose, goal_in);
        hash.step(&out, &state);
        if !modes.contains(&out.diagnostics.mode) {
            modes.push(out.diagnostics.mode);
        }
        let rate = controller.kinematics().forward(&out.wheels, pose.theta);
        pose = Pose::new(pose.x + rate.x * dt, pose.y + rate.y * dt, pose.theta + rate.z * dt);
    }
    (hash.0, modes)
}

#[test]
fn the_handout_strategy_reproduces_the_recorded_cycles_bit_for_bit() {
    let mut config = CoreConfig::default();
    config.avoidance.strategy = Strategy::Handout;
    let (hash, modes) = pinned_hash(config);
    for mode in [Mode::Waiting, Mode::GoToGoal, Mode::Avoid, Mode::Escape, Mode::GoalReached] {
        assert!(modes.contains(&mode), "the inputs never reach {mode:?}: {modes:?}");
    }
    assert_eq!(hash, RECORDED, "recorded {RECORDED:#x}, got {hash:#x}");
}
