//! Figure 6: what the record costs the loop thread. The real `ControlLoop::run` with the
//! monotonic clock, its ports copying every sample, command and status into the ring, each
//! cycle's record copied after it, and the writer thread writing it all to disk; beside the
//! same loop on the same ports passing everything through unrecorded, in the same run. The
//! daemon's writer CPU and the record's size per hour are [`super::daemons::record_cost`]'s.

use std::path::Path;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};

use detour_control::clock::MonotonicClock;
use detour_control::config::DaemonConfig;
use detour_control::control_loop::{ControlLoop, LoopSettings};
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
