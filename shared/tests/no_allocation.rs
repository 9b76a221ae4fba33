//! The control cycle must not touch the heap: a counting global allocator proves it.

use std::alloc::{GlobalAlloc, Layout, System};
use std::sync::atomic::{AtomicUsize, Ordering};

use detour_core::config::CoreConfig;
use detour_core::cycle::{Controller, ControllerState, step};
use detour_core::frames::Pose;
use nalgebra::Point2;

struct Counting;
static ALLOCATIONS: AtomicUsize = AtomicUsize::new(0);

// SAFETY: forwards every call unchanged to the system allocator; only counts.
unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        ALLOCATIONS.fetch_add(1, Ordering::Relaxed);
        // SAFETY: same contract as the caller's.
        unsafe { System.alloc(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        // SAFETY: `ptr` came from `System.alloc` with this layout.
        unsafe { System.dealloc(ptr, layout) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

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
    let before = ALLOCATIONS.load(Ordering::Relaxed);
    for i in 0..10_000 {
        let (raw, goal) = &inputs[i % inputs.len()];
        let pose = Pose::new(0.001 * i as f64, 0.0, 0.01 * i as f64);
        state = std::hint::black_box(step(&controller, &state, raw, &pose, *goal)).state;
    }
    assert_eq!(ALLOCATIONS.load(Ordering::Relaxed) - before, 0);
}
