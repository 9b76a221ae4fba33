//! Figure 6: what the record costs the loop thread. The real `ControlLoop::run` with the
//! monotonic clock, its ports copying every sample, command and status into the ring, each
//! cycle's record copied after it, and the writer thread writing it all to disk; beside the
//! same loop on the same ports passing everything through unrecorded, in the same run. And the
//! copies alone: one cycle's five items offered to the ring while the writer drains it. The
//! daemon's writer CPU and the record's size per hour are [`super::daemons::record_cost`]'s.

use std::path::Path;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};

use detour_control::clock::MonotonicClock;
use detour_control::config::DaemonConfig;
use detour_control::control_loop::{ControlLoop, CycleTiming, LoopSettings};
use detour_interface::messages::{DaemonStatus, IrSample, PoseSample, WheelCommand};
use detour_interface::mode::Mode;
use detour_record::record::{CycleRecord, Record};
use detour_rt::monotonic_now_ns;
use detourd::record_ring::RecordRing;
use detourd::record_writer::RecordWriter;
use detourd::recording_ports::{RecordingPorts, cycle_record};
use nalgebra::Point2;

use super::loop_timing::FreshPorts;
use super::stats::Distribution;
use super::{Figure, Ratio};

/// Cycles left out of the figure: the first cycles fault in the ring and the writer's buffers.
const SETTLE_CYCLES: usize = 200;

/// The loop thread's time per cycle at `rate_hz` over `cycles` cycles, recording into `dir`,
/// beside the same without recording.
pub fn loop_figure(rate_hz: f64, cycles: u64, dir: &Path, stop: &AtomicBool) -> Figure {
    let unrecorded = busy_per_cycle(rate_hz, cycles, None, stop);
    let recorded = busy_per_cycle(rate_hz, cycles, Some(dir), stop);
    let settings = format!(
        "{rate_hz} Hz, SCHED_OTHER, fresh samples every cycle, status every cycle; from the cycle's wake-up to the end of its after-cycle hook; {cycles} cycles after {SETTLE_CYCLES}"
    );
    Figure::new("record", format!("loop thread per cycle, recording, {rate_hz} Hz"), settings, recorded)
        .with_baseline("the same loop, not recording", unrecorded, Ratio::ValueOverBaseline)
}

/// One cycle's copies, timed `cycles` times: the five items a cycle hands the ring (IR, pose,
/// command, status, cycle), the writer thread draining it; beside two clock reads, the timer's
/// own cost, which each sample includes.
pub fn copies_figure(cycles: u64, dir: &Path) -> Figure {
    let mut config = DaemonConfig::default();
    config.record.directory = dir.display().to_string();
    let ring = Arc::new(RecordRing::new(RecordRing::CAPACITY));
    let writer = RecordWriter::start(&config, "bench-copies", None, Arc::clone(&ring));
    let items = [
        Record::Ir { received_ns: 1, sample: IrSample::default() },
        Record::Pose { received_ns: 1, sample: PoseSample::default() },
        Record::Command(WheelCommand::default()),
        Record::Status(DaemonStatus::default()),
        Record::Cycle(CycleRecord { timing: CycleTiming::default(), mode: Mode::GoToGoal, safety: None }),
    ];
    let (mut copies, mut clock) = (Vec::with_capacity(cycles as usize), Vec::with_capacity(cycles as usize));
    for _ in 0..cycles {
        let start = monotonic_now_ns();
        items.iter().for_each(|item| ring.offer(*item));
        copies.push(monotonic_now_ns() - start);
        let start = monotonic_now_ns();
        clock.push(monotonic_now_ns() - start);
        // A cycle's worth of time for the writer, as at 10 kHz.
        detour_rt::sleep_until_ns(monotonic_now_ns() + 100_000).ok();
    }
    writer.stop();
    let settings = format!("{cycles} cycles' copies, one every 100 µs, the writer draining the ring");
    Figure::new(
        "record",
        "one cycle's copies into the ring (5 items)",
        settings,
        Distribution::from_u64(copies),
    )
    .with_baseline("two clock reads", Distribution::from_u64(clock), Ratio::ValueOverBaseline)
}

/// Each cycle's busy time: from its wake-up to the end of the daemon's after-cycle hook (which
/// copies the cycle's record when recording).
fn busy_per_cycle(rate_hz: f64, cycles: u64, dir: Option<&Path>, stop: &AtomicBool) -> Distribution {
    let toml = format!("[loop]\nrate_hz = {rate_hz}\nstatus_rate_hz = {rate_hz}\nphase_lock = \"off\"\n");
    let mut config = DaemonConfig::parse(&toml, "bench").expect("valid rate");
    let ring = dir.map(|dir| {
        config.record.directory = dir.display().to_string();
        Arc::new(RecordRing::new(RecordRing::CAPACITY))
    });
    let writer = ring.as_ref().map(|ring| RecordWriter::start(&config, "bench", None, Arc::clone(ring)));
    let controller = config.controller().expect("valid");
    let mut control =
        ControlLoop::new(controller, LoopSettings::from_config(&config), Some(Point2::new(5.0, 5.0)));
    let mut ports = RecordingPorts::new(FreshPorts::new(None), ring.clone());
    let total = cycles as usize + SETTLE_CYCLES;
    let mut busy = Vec::with_capacity(total);
    let shutdown = AtomicBool::new(false);
    control.run(&MonotonicClock, &mut ports, &shutdown, |c| {
        if let Some(ring) = &ring {
            ring.offer(cycle_record(c));
        }
        busy.push(monotonic_now_ns() - c.last_timing().wake_ns);
        if busy.len() >= total || stop.load(Ordering::Relaxed) {
            shutdown.store(true, Ordering::Relaxed);
        }
    });
    if let Some(writer) = writer {
        writer.stop();
    }
    Distribution::from_u64(busy.into_iter().skip(SETTLE_CYCLES))
}
