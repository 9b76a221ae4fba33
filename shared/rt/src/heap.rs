//! A counting global allocator, for tests that prove a code path never touches the heap.
//!
//! ```
//! #[global_allocator]
//! static HEAP: detour_rt::heap::CountingAllocator = detour_rt::heap::CountingAllocator;
//!
//! fn main() {
//!     let used = detour_rt::heap::heap_use_in(|| { std::hint::black_box([0u8; 16]); });
//!     assert_eq!(used.allocations, 0);
//!     let used = detour_rt::heap::heap_use_in(|| drop(std::hint::black_box(vec![0u8; 16])));
//!     assert_eq!(used.allocations, 1);
//! }
//! ```

use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;
use std::sync::atomic::{AtomicUsize, Ordering};

static ALLOCATIONS: AtomicUsize = AtomicUsize::new(0);
static FREES: AtomicUsize = AtomicUsize::new(0);
thread_local! {
    static WATCHED: Cell<bool> = const { Cell::new(false) };
}

/// The system allocator, counting the calls a watched thread makes (see [`heap_use_in`]).
pub struct CountingAllocator;

// SAFETY: every call is forwarded unchanged to the system allocator; the counting touches
// only atomics and a const-initialised thread-local, neither of which allocates.
unsafe impl GlobalAlloc for CountingAllocator {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        if WATCHED.with(Cell::get) {
            ALLOCATIONS.fetch_add(1, Ordering::Relaxed);
        }
        // SAFETY: the caller upholds `GlobalAlloc::alloc`'s contract, which is System's.
        unsafe { System.alloc(layout) }
    }

    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        if WATCHED.with(Cell::get) {
            FREES.fetch_add(1, Ordering::Relaxed);
        }
        // SAFETY: `ptr` came from `System.alloc` (through `alloc` above) with this layout.
        unsafe { System.dealloc(ptr, layout) }
    }
}

/// Heap calls made by one piece of code.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct HeapUse {
    pub allocations: usize,
    pub frees: usize,
}

/// Runs `f` and counts the allocations and frees it makes on this thread. Meaningful only in
/// a program whose `#[global_allocator]` is [`CountingAllocator`].
pub fn heap_use_in(f: impl FnOnce()) -> HeapUse {
    let before = (ALLOCATIONS.load(Ordering::Relaxed), FREES.load(Ordering::Relaxed));
    WATCHED.with(|w| w.set(true));
    f();
    WATCHED.with(|w| w.set(false));
    HeapUse {
        allocations: ALLOCATIONS.load(Ordering::Relaxed) - before.0,
        frees: FREES.load(Ordering::Relaxed) - before.1,
    }
}
