//! Micro-benchmark of the loop's critical path around the core: `cargo bench -p detour-control`.
//!
//! `ControlLoop::cycle` (receive, validate, `step`, command) with fresh samples every cycle,
//! and the status message, for both strategies. The guarded strategy's state holds its
//! obstacle memory (a fixed array of 256 points, 8 KiB whatever it holds), so what the loop
//! does with that state each cycle shows here and not in the core's `step` bench.

use detour_control::config::DaemonConfig;
use detour_control::control_loop::{ControlLoop, LoopSettings};
use detour_control::memory_ports::MemoryPorts;
use detour_core::avoidance::Strategy;
use detour_interface::messages::{IrSample, PoseSample};
use divan::black_box;
use nalgebra::Point2;

fn main() {
    divan::main();
}

/// An obstacle 4 cm from S_3 and S_4, far-range readings elsewhere.
const OBSTACLE: [u16; 6] = [76, 76, 900, 2727, 2727, 76];
const PERIOD_NS: u64 = 10_000_000;

/// A loop at 100 Hz and a feeder that hands it one fresh IR and pose sample per cycle.
fn running_loop(name: &str) -> (ControlLoop, MemoryPorts, impl FnMut(&mut MemoryPorts) -> u64) {
    let mut config = DaemonConfig::default();
    config.avoidance.strategy =
        Strategy::ALL.into_iter().find(|s| s.name() == name).expect("a strategy's name");
    let control = ControlLoop::new(
        config.controller().expect("the default configuration is valid"),
        LoopSettings::from_config(&config),
        Some(Point2::new(0.7, 1.0)),
    );
    let mut seq = 0;
    let feed = move |ports: &mut MemoryPorts| {
        seq += 1;
        let t = 1_000_000_000 + seq * PERIOD_NS;
        ports.ir.push(IrSample { seq, timestamp_ns: t, raw: OBSTACLE, reserved: 0 });
        ports.pose.push(PoseSample { seq, timestamp_ns: t, x: 0.2, y: 0.3, theta: 0.4 });
        t
    };
    (control, MemoryPorts::default(), feed)
}

const STRATEGIES: [&str; 2] = ["handout", "guarded"];

#[divan::bench(args = STRATEGIES)]
fn cycle(bencher: divan::Bencher, strategy: &str) {
    let (mut control, mut ports, mut feed) = running_loop(strategy);
    bencher.bench_local(|| {
        let now = feed(&mut ports);
        black_box(control.cycle(now, &mut ports))
    });
}

#[divan::bench(args = STRATEGIES)]
fn status(bencher: divan::Bencher, strategy: &str) {
    let (mut control, mut ports, mut feed) = running_loop(strategy);
    let now = feed(&mut ports);
    control.cycle(now, &mut ports);
    bencher.bench_local(|| black_box(control.status(now)));
}
