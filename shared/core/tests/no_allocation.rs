//! The control cycle must not touch the heap: a counting global allocator proves it.

use detour_core::config::CoreConfig;
use detour_core::cycle::{Controller, ControllerState, step};
use detour_core::frames::Pose;
use detour_rt::heap::{CountingAllocator, heap_use_in};
use nalgebra::Point2;

#[global_allocator]
static HEAP: CountingAllocator = CountingAllocator;

#[test]
fn step_does_not_allocate_in_any_mode() {
    let controller = Controller::new(CoreConfig::default()).unwrap();
    let goal = Point2::new(0.7, 1.0);
    let inputs: [([u16; 6], Option<&Point2<f64>>); 5] = [
        ([0; 6], Some(&goal)),                   // go to goal
        ([0, 0, 0, 2727, 2727, 0], Some(&goal)), // avoid
        ([2727; 6], Some(&goal)),                // escape
        ([0; 6], None),                          // waiting
        ([4096, 0, 0, 0, 0, 0], Some(&goal)),    // invalid input
    ];
    let mut state = ControllerState::default();
    let used = heap_use_in(|| {
        for i in 0..10_000 {
            let (raw, goal) = &inputs[i % inputs.len()];
            let pose = Pose::new(0.001 * i as f64, 0.0, 0.01 * i as f64);
            state = std::hint::black_box(step(&controller, &state, raw, &pose, *goal)).state;
        }
    });
    assert_eq!(used.allocations, 0);
}
