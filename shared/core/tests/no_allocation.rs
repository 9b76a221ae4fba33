//! The control cycle must not touch the heap: a counting global allocator proves it.

use detour_core::avoidance::Strategy;
use detour_core::config::CoreConfig;
use detour_core::cycle::{Controller, ControllerState, step};
use detour_core::frames::Pose;
use detour_core::obstacle_memory::MEMORY_CAPACITY;
use detour_rt::heap::{CountingAllocator, heap_use_in};
use nalgebra::Point2;

#[global_allocator]
static HEAP: CountingAllocator = CountingAllocator;

/// Cycles through go-to-goal, avoidance, escape, waiting and invalid input, 10 000 times.
fn count_allocations(controller: &Controller, mut state: ControllerState) -> usize {
    let goal = Point2::new(0.7, 1.0);
    let inputs: [([u16; 6], Option<&Point2<f64>>); 5] = [
        ([0; 6], Some(&goal)),                   // go to goal
        ([0, 0, 0, 2727, 2727, 0], Some(&goal)), // avoid, or follow a boundary
        ([2727; 6], Some(&goal)),                // escape
        ([0; 6], None),                          // waiting
        ([4096, 0, 0, 0, 0, 0], Some(&goal)),    // invalid input
    ];
    heap_use_in(|| {
        for i in 0..10_000 {
            let (raw, goal) = &inputs[i % inputs.len()];
            let pose = Pose::new(0.001 * i as f64, 0.0, 0.01 * i as f64);
            std::hint::black_box(step(controller, &mut state, raw, &pose, *goal));
        }
    })
    .allocations
}

#[test]
fn step_does_not_allocate_in_any_mode() {
    let mut handout = CoreConfig::default();
    handout.avoidance.strategy = Strategy::Handout;
    assert_eq!(count_allocations(&Controller::new(handout).unwrap(), ControllerState::default()), 0);

    // The guarded strategy with its obstacle memory full: every point within reach of the robot.
    let guarded = Controller::new(CoreConfig::default()).unwrap();
    let mut full = ControllerState::default();
    for k in 0..MEMORY_CAPACITY {
        let angle = k as f64 * 0.37;
        full.memory.insert(Point2::new(0.25 * angle.cos(), 0.25 * angle.sin()));
    }
    assert_eq!(full.memory.points().len(), MEMORY_CAPACITY);
    assert_eq!(count_allocations(&guarded, full), 0);
}
