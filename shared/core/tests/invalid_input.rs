//! Whatever reaches the cycle, a raw reading outside the 12-bit range stops the robot; input the
//! cycle cannot use leaves its state as it was, and a cycle whose result would not be finite
//! leaves a cold start.

use detour_core::config::CoreConfig;
use detour_core::cycle::{Controller, ControllerState, Mode, step};
use detour_core::frames::Pose;
use nalgebra::Point2;
use proptest::prelude::*;

fn any_f64() -> impl Strategy<Value = f64> {
    prop_oneof![any::<f64>(), Just(f64::NAN), Just(f64::INFINITY), Just(f64::NEG_INFINITY), -1e3..1e3f64]
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(5_000))]
    #[test]
    fn the_cycle_never_moves_on_invalid_input(raw in prop::array::uniform6(4096u16..), x in any_f64(), gx in any_f64()) {
        let controller = Controller::new(CoreConfig::default()).unwrap();
        let out = step(&controller, &mut ControllerState::default(), &raw, &Pose::new(x, 0.0, 0.0), Some(&Point2::new(gx, 0.0)));
        prop_assert_eq!(out.wheels, [0.0; 3]);
        prop_assert_eq!(out.diagnostics.mode, Mode::InvalidInput);
    }
}

/// A state with something in it: a remembered point, a temporary goal, the goal reached.
fn seasoned() -> ControllerState {
    let mut state = ControllerState {
        temporary_goal: Some(Point2::new(0.5, 0.5)),
        goal_reached: true,
        ..Default::default()
    };
    state.memory.insert(Point2::new(0.3, 0.1));
    state
}

#[test]
fn input_the_cycle_cannot_use_leaves_the_state_as_it_was() {
    let controller = Controller::new(CoreConfig::default()).unwrap();
    let goal = Point2::new(0.7, 1.0);
    let unusable = [
        (&[4096u16, 0, 0, 0, 0, 0], Pose::default(), Some(&goal), Mode::InvalidInput),
        (&[0; 6], Pose::new(f64::NAN, 0.0, 0.0), Some(&goal), Mode::InvalidInput),
        (&[0; 6], Pose::default(), None, Mode::Waiting),
    ];
    for (raw, pose, goal, mode) in unusable {
        let mut state = seasoned();
        let out = step(&controller, &mut state, raw, &pose, goal);
        assert_eq!((out.diagnostics.mode, out.wheels), (mode, [0.0; 3]));
        assert_eq!(state, seasoned(), "{mode:?}");
    }
}

#[test]
fn a_cycle_whose_result_would_not_be_finite_leaves_a_cold_start() {
    // Finite inputs whose distance overflows: ρ = ∞.
    let controller = Controller::new(CoreConfig::default()).unwrap();
    let mut state = seasoned();
    let out =
        step(&controller, &mut state, &[0; 6], &Pose::new(1e308, 0.0, 0.0), Some(&Point2::new(-1e308, 0.0)));
    assert_eq!((out.diagnostics.mode, out.wheels), (Mode::InvalidInput, [0.0; 3]));
    assert_eq!(state, ControllerState::default());
}
