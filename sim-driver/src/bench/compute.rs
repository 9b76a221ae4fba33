//! Figure 1: compute time of the core's `step` on realistic inputs, against the cost of the
//! two clock reads that time it.

use detour_core::config::CoreConfig;
use detour_core::cycle::{Controller, ControllerState, step};
use detour_core::frames::Pose;
use detour_rt::monotonic_now_ns;
use nalgebra::Point2;

use super::{Figure, Ratio};
use crate::bench::stats::Distribution;

/// Times `samples` calls of `f`, one by one.
fn time_each(samples: usize, mut f: impl FnMut(usize)) -> Distribution {
    let mut ns = Vec::with_capacity(samples);
    for i in 0..samples {
        let start = monotonic_now_ns();
        f(i);
        ns.push((monotonic_now_ns() - start) as f64);
    }
    Distribution::from_samples(ns)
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
                state = std::hint::black_box(step(&controller, &state, &raw, &pose, Some(&goal))).state;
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
