//! Micro-benchmark of the control cycle: `cargo bench -p detour-core`.

use detour_core::config::CoreConfig;
use detour_core::cycle::{Controller, ControllerState, step};
use detour_core::frames::Pose;
use divan::black_box;
use nalgebra::Point2;

fn main() {
    divan::main();
}

/// Far-range readings everywhere (go-to-goal) and an obstacle 4 cm from S_3 and S_4 (avoid).
#[divan::bench(args = [("free", [76u16; 6]), ("obstacle", [76, 76, 900, 2727, 2727, 76])])]
fn step_once(bencher: divan::Bencher, (_, raw): (&str, [u16; 6])) {
    let controller = Controller::new(CoreConfig::default()).unwrap();
    let goal = Point2::new(0.7, 1.0);
    let pose = Pose::new(0.2, 0.3, 0.4);
    let state = ControllerState::default();
    bencher.bench_local(|| {
        step(black_box(&controller), black_box(&state), black_box(&raw), black_box(&pose), Some(&goal))
    });
}
