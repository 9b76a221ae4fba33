//! Whatever the input — any f64 at all, huge finite values included — the cycle emits a finite
//! command within the wheel-speed limit and finite diagnostics, and leaves a state from which an
//! ordinary cycle runs normally.

use detour_core::config::CoreConfig;
use detour_core::controller::ControllerConfig;
use detour_core::cycle::{Controller, ControllerState, Mode, Step, step};
use detour_core::frames::Pose;
use nalgebra::Point2;
use proptest::prelude::*;

/// The whole f64 range, weighted toward the values that overflow products and squares.
fn any_f64() -> impl Strategy<Value = f64> {
    prop_oneof![
        any::<f64>(),
        prop::num::f64::NORMAL,
        Just(1e300),
        Just(-1e300),
        Just(1e154),
        Just(f64::MAX),
        Just(f64::MIN),
        Just(f64::MIN_POSITIVE),
        -1e3..1e3f64,
        -1e160..1e160f64,
    ]
}

fn any_state() -> impl Strategy<Value = ControllerState> {
    (prop::option::of((any_f64(), any_f64())), any::<bool>()).prop_map(|(t, goal_reached)| ControllerState {
        temporary_goal: t.map(|(x, y)| Point2::new(x, y)),
        goal_reached,
        ..Default::default()
    })
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(20_000))]
    #[test]
    fn the_cycle_emits_only_finite_saturated_commands_whatever_the_input(
        raw in prop::array::uniform6(0u16..=4095),
        (x, y, theta) in (any_f64(), any_f64(), any_f64()),
        (gx, gy) in (any_f64(), any_f64()),
        mut state in any_state(),
    ) {
        let controller = Controller::new(CoreConfig::default()).unwrap();
        let finite = |out: &Step| {
            let d = out.diagnostics;
            let diagnostics = [d.min_distance_m, d.error.rho, d.error.alpha, d.error.beta, d.goal_distance_m, d.v, d.omega, d.target.x, d.target.y];
            out.wheels.iter().all(|w| w.is_finite() && w.abs() <= 15.0) && diagnostics.iter().all(|v| v.is_finite())
        };
        let out = step(&controller, &mut state, &raw, &Pose::new(x, y, theta), Some(&Point2::new(gx, gy)));
        prop_assert!(finite(&out), "{out:?}");
        // Whatever that cycle left in the state, an ordinary cycle from it runs (the fall-back
        // to a zero command would make it finite whatever the state) and is finite.
        let next = step(&controller, &mut state, &[76; 6], &Pose::new(0.1, 0.2, 0.3), Some(&Point2::new(0.7, 1.0)));
        prop_assert!(finite(&next) && next.diagnostics.mode != Mode::InvalidInput, "{next:?}");
    }

    #[test]
    fn the_largest_accepted_gains_never_produce_a_non_finite_command(
        k_rho in 1e-3..=1e3f64,
        k_beta in -1e3..-1e-3f64,
        (x, y, theta) in (any_f64(), any_f64(), any_f64()),
        (gx, gy) in (any_f64(), any_f64()),
    ) {
        let gains = ControllerConfig { k_rho, k_beta, k_alpha: 1e3, ..Default::default() };
        let Ok(controller) = Controller::new(CoreConfig { controller: gains, ..Default::default() }) else {
            return Ok(());
        };
        let out = step(&controller, &mut ControllerState::default(), &[0; 6], &Pose::new(x, y, theta), Some(&Point2::new(gx, gy)));
        prop_assert!(out.wheels.iter().all(|w| w.is_finite() && w.abs() <= 15.0), "{:?}", out.wheels);
    }
}

#[test]
fn gains_beyond_the_limit_are_a_configuration_error() {
    for (k_rho, k_alpha, k_beta, key) in [
        (1e300, 3.0, -1.0, "controller.k_rho"),
        (1.0, 1e300, -1.0, "controller.k_alpha"),
        (1.0, 3.0, -1e300, "controller.k_beta"),
    ] {
        let controller = ControllerConfig { k_rho, k_alpha, k_beta, ..Default::default() };
        let err = Controller::new(CoreConfig { controller, ..Default::default() }).unwrap_err();
        assert_eq!(err.key, key);
    }
}
