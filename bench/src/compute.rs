//! Figure 1: compute time of the core's `step` on realistic inputs, against the cost of the
//! two clock reads that time it; and along the runs of the shipped clutter sweep, each call
//! against the same call repeated at once.

use detour_control::config::DaemonConfig;
use detour_core::avoidance::Strategy;
use detour_core::config::CoreConfig;
use detour_core::cycle::{Controller, ControllerState, step};
use detour_core::frames::Pose;
use detour_rt::monotonic_now_ns;
use nalgebra::Point2;
use serde::Serialize;

use super::{Figure, Ratio};
use crate::stats::Distribution;
use detour_sim::simulation::Simulation;
use detour_sim::sweep::{Percentiles, SweepConfig};

/// The shipped sweep with the densest obstacles, whose runs the second figure drives through.
const CLUTTER_SWEEP: &str = include_str!("../../scenarios/sweeps/clutter.toml");

/// The time of one call of `f`, nanoseconds, by two clock reads.
fn timed<T>(f: impl FnOnce() -> T) -> (T, f64) {
    let start = monotonic_now_ns();
    let value = f();
    std::hint::black_box(&value);
    let end = monotonic_now_ns();
    (value, (end - start) as f64)
}

/// Times `samples` calls of `f`, one by one.
fn time_each<T>(samples: usize, mut f: impl FnMut(usize) -> T) -> Distribution {
    Distribution::from_samples((0..samples).map(|i| timed(|| f(i)).1).collect())
}

pub fn measure(samples: usize) -> Vec<Figure> {
    let controller = Controller::new(CoreConfig::default()).expect("default configuration is valid");
    let goal = Point2::new(0.7, 1.0);
    let clock_pair = time_each(samples, |_| ());
    let cases = [("free", [76u16; 6]), ("obstacle in view", [76, 76, 900, 2727, 2727, 76])];
    cases
        .into_iter()
        .map(|(name, raw)| {
            let mut state = ControllerState::default();
            let value = time_each(samples, |i| {
                let pose = Pose::new(1e-5 * i as f64, 0.0, 0.3);
                step(&controller, &mut state, &raw, &pose, Some(&goal))
            });
            Figure::new(
                "compute",
                format!("step, {name}"),
                "one call timed by two CLOCK_MONOTONIC reads",
                value,
            )
            .with_baseline(
                "empty timed region (clock reads only)",
                clock_pair.clone(),
                Ratio::ValueOverBaseline,
            )
        })
        .collect()
}

/// Beside `step` along the clutter sweep: how many runs, and how full the memory was.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ClutterExtra {
    pub runs: usize,
    pub remembered_points: Percentiles,
}

/// `step` in each cycle of the first `runs` runs of the clutter sweep, with `strategy`: the
/// states, readings and poses a robot meets among 2–6 obstacles, the simulated physics and
/// sensors running between calls as the rest of a loop's work does (the sweep's sensors report
/// at the loop's rate, so each cycle reads fresh ones). The baseline is the same call repeated
/// at once, on a fresh copy of the state it started from (the same inputs, so the same result,
/// on warm caches): the ratio is what the caches left cold by the work between cycles cost.
/// Extra: how full the memory was.
pub fn along_clutter_sweep(runs: usize, strategy: Strategy) -> Figure {
    let sweep =
        SweepConfig::parse(CLUTTER_SWEEP, "scenarios/sweeps/clutter.toml").expect("the shipped sweep parses");
    let mut daemon = DaemonConfig::default();
    daemon.avoidance.strategy = strategy;
    let controller = daemon.controller().expect("default configuration is valid");
    let (mut in_loop, mut repeated, mut remembered) = (Vec::new(), Vec::new(), Vec::new());
    for index in 0..runs {
        let scenario = sweep.scenario(sweep.run_seed(index));
        let mut sim = Simulation::new(&scenario, daemon.robot).expect("validated geometry");
        let ticks_per_cycle =
            (scenario.physics.rate_hz / daemon.control_loop.rate_hz).round().max(1.0) as usize;
        let dt = 1.0 / scenario.physics.rate_hz;
        let goal = sim.goal();
        let mut state = ControllerState::default();
        // The state a cycle starts from, for its repeat: copied after the previous cycle's step,
        // so that the simulation runs between the copy and the timed call.
        let mut before = state;
        'run: loop {
            let (raw, pose) = (sim.read_ir(), sim.measured_pose());
            let (out, first) = timed(|| step(&controller, &mut state, &raw, &pose, Some(&goal)));
            let mut warm = before;
            let (_, again) = timed(|| step(&controller, &mut warm, &raw, &pose, Some(&goal)));
            std::hint::black_box(&warm);
            in_loop.push(first);
            repeated.push(again);
            remembered.push(state.memory.points().len() as f64);
            before = state;
            for _ in 0..ticks_per_cycle {
                if sim.advance(&out.wheels, dt).is_some() {
                    break 'run;
                }
            }
        }
    }
    let settings = "every cycle of the runs, one call timed by two CLOCK_MONOTONIC reads, \
                    the simulation run between calls";
    let name = format!("step along {runs} clutter-sweep runs, {}", strategy.name());
    Figure::new("compute", name, settings, Distribution::from_samples(in_loop))
        .with_baseline(
            "the same call repeated at once (warm caches)",
            Distribution::from_samples(repeated),
            Ratio::ValueOverBaseline,
        )
        .with_extra(ClutterExtra { runs, remembered_points: Percentiles::of(remembered) })
}
