//! After start-up the loop thread does not touch the heap: a counting allocator watches the
//! real loop code, first with scripted ports and a fake clock, then over real iceoryx2 ports.
//!
//! iceoryx2 0.10 itself allocates one 48-byte reference-counted block per loaned sample
//! (`ChunkMutSharedState` in `Publisher::loan_uninit`) and frees it when the sample is sent;
//! the second part pins exactly that, so an iceoryx2 upgrade that changes it shows up here.

use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};

use detour_core::messages::{DaemonStatus, Goal, IrSample, PoseSample, WheelCommand};
use detourd::app::IpcPorts;
use detourd::config::DaemonConfig;
use detourd::control_loop::{Clock, ControlLoop, LoopSettings, Ports};
use detourd::ipc::{IpcConfig, IpcError, Link};
use nalgebra::Point2;

struct Counting;
static ALLOCATIONS: AtomicUsize = AtomicUsize::new(0);
static FREES: AtomicUsize = AtomicUsize::new(0);
thread_local! {
    static WATCHED: Cell<bool> = const { Cell::new(false) };
}

// SAFETY: forwards every call unchanged to the system allocator; only counts.
unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        if WATCHED.with(Cell::get) {
            ALLOCATIONS.fetch_add(1, Ordering::Relaxed);
        }
        // SAFETY: same contract as the caller's.
        unsafe { System.alloc(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        if WATCHED.with(Cell::get) {
            FREES.fetch_add(1, Ordering::Relaxed);
        }
        // SAFETY: `ptr` came from `System.alloc` with this layout.
        unsafe { System.dealloc(ptr, layout) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

/// Counts the allocations and frees `f` makes on this thread.
fn heap_use_in(f: impl FnOnce()) -> (usize, usize) {
    let before = (ALLOCATIONS.load(Ordering::Relaxed), FREES.load(Ordering::Relaxed));
    WATCHED.with(|w| w.set(true));
    f();
    WATCHED.with(|w| w.set(false));
    (ALLOCATIONS.load(Ordering::Relaxed) - before.0, FREES.load(Ordering::Relaxed) - before.1)
}

/// Virtual time: sleeping jumps to the deadline, each reading advances 20 µs.
struct FakeClock(Cell<u64>);

impl Clock for FakeClock {
    fn now_ns(&self) -> u64 {
        self.0.set(self.0.get() + 20_000);
        self.0.get()
    }
    fn sleep_until_ns(&self, deadline_ns: u64) {
        self.0.set(self.0.get().max(deadline_ns));
    }
}

/// A robot that drives along x toward a goal with an obstacle in view every other cycle.
struct ScriptedPorts<'a> {
    clock: &'a FakeClock,
    seq: u64,
}

impl Ports for ScriptedPorts<'_> {
    fn receive_ir(&mut self, accept: &mut dyn FnMut(IrSample)) -> Result<(), IpcError> {
        self.seq += 1;
        let raw = if self.seq.is_multiple_of(2) { [0, 0, 0, 2727, 2727, 0] } else { [0; 6] };
        accept(IrSample { seq: self.seq, timestamp_ns: self.clock.0.get(), raw, reserved: 0 });
        Ok(())
    }
    fn receive_pose(&mut self, accept: &mut dyn FnMut(PoseSample)) -> Result<(), IpcError> {
        let x = self.seq as f64 * 1e-4;
        accept(PoseSample { seq: self.seq, timestamp_ns: self.clock.0.get(), x, y: 0.0, theta: 0.1 });
        Ok(())
    }
    fn receive_goal(&mut self, _: &mut dyn FnMut(Goal)) -> Result<(), IpcError> {
        Ok(())
    }
    fn publish_command(&mut self, command: &WheelCommand) -> Result<(), IpcError> {
        std::hint::black_box(command);
        Ok(())
    }
    fn publish_status(&mut self, status: &DaemonStatus) -> Result<(), IpcError> {
        std::hint::black_box(status);
        Ok(())
    }
}

fn control_loop(config: &DaemonConfig) -> ControlLoop {
    ControlLoop::new(
        config.controller().unwrap(),
        LoopSettings::from_config(config),
        Some(Point2::new(5.0, 0.0)),
    )
}

#[test]
fn the_loop_thread_does_not_allocate_after_start_up() {
    let config = DaemonConfig::parse("[loop]\nrate_hz = 1000.0\nstatus_rate_hz = 1000.0\n", "test").unwrap();

    // 1. The whole `run` — schedule, cycle, monitor, status — with scripted inputs.
    let clock = FakeClock(Cell::new(1_000_000_000));
    let mut ports = ScriptedPorts { clock: &clock, seq: 0 };
    let mut control = control_loop(&config);
    let shutdown = AtomicBool::new(false);
    let mut cycles = 0u64;
    let (allocated, _) = heap_use_in(|| {
        control.run(&clock, &mut ports, &shutdown, |c| {
            cycles = c.monitor().cycles;
            if cycles == 20_000 {
                shutdown.store(true, Ordering::Relaxed);
            }
        })
    });
    assert_eq!(cycles, 20_000);
    assert_eq!(allocated, 0, "allocations in 20 000 cycles of ControlLoop::run");

    // 2. The cycle over real iceoryx2 ports, fed by publishers in this process.
    let root = format!("/tmp/dt-alloc-{}/", std::process::id());
    let ipc = IpcConfig {
        namespace: None,
        root_path: Some(root.clone()),
        prefix: Some(format!("dtalloc{}_", std::process::id())),
    };
    let daemon_link = Link::attach(&ipc, "alloc", "detourd").unwrap();
    let mut ports = IpcPorts::open(&daemon_link).unwrap();
    let driver = Link::attach(&ipc, "alloc", "driver").unwrap();
    let (ir, pose) = (driver.publisher::<IrSample>().unwrap(), driver.publisher::<PoseSample>().unwrap());
    let mut control = control_loop(&config);
    let now = detourd::rt::monotonic_now_ns;
    let feed = |k: u64| {
        ir.send(IrSample { seq: k, timestamp_ns: now(), raw: [0; 6], reserved: 0 }).unwrap();
        pose.send(PoseSample { seq: k, timestamp_ns: now(), x: k as f64 * 1e-4, y: 0.0, theta: 0.0 })
            .unwrap();
    };
    for k in 1..=100 {
        feed(k);
        control.cycle(now(), &mut ports);
    }
    let (mut allocated, mut freed) = (0, 0);
    let cycles = 4_900;
    for k in 101..=100 + cycles {
        feed(k);
        let (a, f) = heap_use_in(|| {
            let command = control.cycle(now(), &mut ports);
            assert_eq!(command.ir_seq, k);
            let status = control.status(now());
            ports.publish_status(&status).unwrap();
        });
        (allocated, freed) = (allocated + a, freed + f);
    }
    // Two samples loaned per cycle (command, status): one iceoryx2 block each, all freed again.
    assert_eq!(allocated, 2 * cycles as usize, "allocations in {cycles} cycles over iceoryx2");
    assert_eq!(freed, allocated, "the loop thread's heap must not grow");
    drop((ports, daemon_link, ir, pose, driver));
    let _ = std::fs::remove_dir_all(&root);
    for entry in std::fs::read_dir("/dev/shm").unwrap().flatten() {
        if entry.file_name().to_string_lossy().starts_with(&format!("dtalloc{}_", std::process::id())) {
            let _ = std::fs::remove_file(entry.path());
        }
    }
}
