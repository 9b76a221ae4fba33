//! After start-up the loop thread does not touch the heap: a counting allocator watches the
//! real loop code, first with scripted ports and a fake clock, then with the record (its ports
//! copying into the ring, the writer thread writing it out), then over real iceoryx2 ports.
//!
//! iceoryx2 0.10 itself allocates one 48-byte reference-counted block per loaned sample
//! (`ChunkMutSharedState` in `Publisher::loan_uninit`) and frees it when the sample is sent;
//! the second part pins exactly that, so an iceoryx2 upgrade that changes it shows up here.

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};

use detour_control::config::DaemonConfig;
use detour_control::control_loop::{ControlLoop, LoopSettings};
use detour_control::memory_ports::MemoryPorts;
use detour_control::ports::Ports;
use detour_interface::messages::{IrSample, PoseSample};
use detour_record::reader::read_runs;
use detour_record::record::Record;
use detour_rt::heap::{CountingAllocator, heap_use_in};
use detour_testkit::fakes::{FakeClock, ScriptedPorts};
use detour_testkit::process::{Sandbox, TestSandbox};
use detourd::ports::IpcPorts;
use detourd::record_ring::RecordRing;
use detourd::record_writer::RecordWriter;
use detourd::recording_ports::{RecordingPorts, cycle_record};
use nalgebra::Point2;

#[global_allocator]
static HEAP: CountingAllocator = CountingAllocator;

fn control_loop(config: &DaemonConfig) -> ControlLoop {
    ControlLoop::new(
        config.controller().unwrap(),
        LoopSettings::from_config(config),
        Some(Point2::new(5.0, 0.0)),
    )
}

/// `cycles` cycles' worth of fake time, and ports that drive along x with an obstacle in view
/// every other cycle.
fn scripted(clock: &FakeClock, cycles: u64) -> ScriptedPorts<impl FnMut(u64, &mut MemoryPorts) + '_> {
    clock.charge(std::iter::repeat_n(20_000, cycles as usize));
    let mut ports = ScriptedPorts::new(|k, ports: &mut MemoryPorts| {
        let (seq, now) = (k + 1, clock.peek_ns());
        let raw = if k % 2 == 0 { [0, 0, 0, 2727, 2727, 0] } else { [0; 6] };
        ports.ir.push(IrSample { seq, timestamp_ns: now, raw, reserved: 0 });
        ports.pose.push(PoseSample { seq, timestamp_ns: now, x: k as f64 * 1e-4, y: 0.0, theta: 0.1 });
    });
    ports.commands.reserve(cycles as usize + 1);
    ports
}

/// Runs `control` on `ports` for `cycles` cycles, `after_cycle` after each; returns the
/// allocations made on this thread.
fn run(
    control: &mut ControlLoop,
    clock: &FakeClock,
    ports: &mut impl Ports,
    cycles: u64,
    mut after_cycle: impl FnMut(&ControlLoop),
) -> usize {
    let shutdown = AtomicBool::new(false);
    let mut ran = 0;
    let used = heap_use_in(|| {
        control.run(clock, ports, &shutdown, |c| {
            after_cycle(c);
            ran = c.monitor().cycles;
            if ran == cycles {
                shutdown.store(true, Ordering::Relaxed);
            }
        });
    });
    assert_eq!(ran, cycles);
    used.allocations
}

#[test]
fn the_loop_thread_does_not_allocate_after_start_up() {
    let config = DaemonConfig::parse("[loop]\nrate_hz = 1000.0\nstatus_rate_hz = 1000.0\n", "test").unwrap();
    const CYCLES: u64 = 20_000;

    // 1. The whole `run` — schedule, cycle, monitor, status.
    let clock = FakeClock::starting_at(1_000_000_000);
    let mut ports = scripted(&clock, CYCLES);
    let allocations = run(&mut control_loop(&config), &clock, &mut ports, CYCLES, |_| {});
    assert_eq!(allocations, 0, "allocations in {CYCLES} cycles of ControlLoop::run");
    assert!(ports.commands.iter().any(|c| c.wheel_rad_s != [0.0; 3]), "the robot drove");

    // 2. The same with the record, as the daemon runs it: the ports copy every sample,
    //    command and status into the ring, each cycle its record, and a writer thread writes
    //    them out (on the fake clock the loop may outrun it: the ring then drops and counts).
    let dir = std::env::temp_dir().join(format!("detour-no-alloc-record-{}", std::process::id()));
    let mut recorded = config.clone();
    recorded.record.directory = dir.display().to_string();
    let ring = Arc::new(RecordRing::new(RecordRing::CAPACITY));
    let writer = RecordWriter::start(&recorded, "alloc", None, Arc::clone(&ring));
    let clock = FakeClock::starting_at(1_000_000_000);
    let mut ports = RecordingPorts::new(scripted(&clock, CYCLES), Some(Arc::clone(&ring)));
    let allocations =
        run(&mut control_loop(&config), &clock, &mut ports, CYCLES, |c| ring.offer(cycle_record(c)));
    writer.stop();
    assert_eq!(allocations, 0, "allocations in {CYCLES} recorded cycles of ControlLoop::run");
    let runs = read_runs(&dir).unwrap().runs;
    let cycles = runs[0].records.iter().filter(|r| matches!(r, Record::Cycle(_))).count();
    assert!(cycles > 0, "the record holds the cycles the writer took");
    std::fs::remove_dir_all(&dir).unwrap();

    // 3. The cycle over real iceoryx2 ports, fed by publishers in this process.
    let sandbox = Sandbox::new("alloc");
    let daemon_link = sandbox.link("detourd");
    let (mut ports, _goal_intake) = IpcPorts::open(&daemon_link, &sandbox.ipc()).unwrap();
    let driver = sandbox.link("driver");
    let (ir, pose) = (driver.publisher::<IrSample>().unwrap(), driver.publisher::<PoseSample>().unwrap());
    let mut control = control_loop(&config);
    let now = detour_rt::monotonic_now_ns;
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
        let used = heap_use_in(|| {
            let command = control.cycle(now(), &mut ports);
            assert_eq!(command.ir_seq, k);
            let status = control.status(now());
            ports.publish_status(&status).unwrap();
        });
        (allocated, freed) = (allocated + used.allocations, freed + used.frees);
    }
    // Two samples loaned per cycle (command, status): one iceoryx2 block each, all freed again.
    assert_eq!(allocated, 2 * cycles as usize, "allocations in {cycles} cycles over iceoryx2");
    assert_eq!(freed, allocated, "the loop thread's heap must not grow");
}
