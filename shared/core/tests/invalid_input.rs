//! Whatever reaches the cycle, a raw reading outside the 12-bit range stops the robot.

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
