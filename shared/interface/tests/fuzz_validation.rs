//! Sample validation never panics and never lets a bad value through, on any input.

use detour_interface::messages::{Goal, IrSample, PoseSample};
use detour_interface::validation::{
    HEADING_LIMIT_RAD, Limits, POSITION_LIMIT_M, StreamGate, check_goal, check_ir, check_pose,
};
use proptest::prelude::*;

fn any_f64() -> impl Strategy<Value = f64> {
    prop_oneof![
        any::<f64>(),
        Just(f64::NAN),
        Just(f64::INFINITY),
        Just(f64::NEG_INFINITY),
        Just(1e300),
        -1e3..1e3f64,
        -2e4..2e4f64,
        -2e6..2e6f64
    ]
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(20_000))]
    #[test]
    fn ir_validation_accepts_exactly_the_12_bit_samples_with_zero_reserved(
        raw in prop::array::uniform6(any::<u16>()),
        seq in any::<u64>(),
        ts in any::<u64>(),
        reserved in prop_oneof![Just(0u32), any::<u32>()],
    ) {
        let sample = IrSample { seq, timestamp_ns: ts, raw, reserved };
        prop_assert_eq!(check_ir(&sample).is_ok(), raw.iter().all(|&r| r <= 4095) && reserved == 0);
    }

    #[test]
    fn pose_and_goal_validation_accept_exactly_the_bounded_ones(x in any_f64(), y in any_f64(), theta in any_f64()) {
        let within = |v: f64, limit: f64| v.abs() <= limit; // false for NaN
        let pose = PoseSample { seq: 1, timestamp_ns: 1, x, y, theta };
        let position_ok = within(x, POSITION_LIMIT_M) && within(y, POSITION_LIMIT_M);
        prop_assert_eq!(check_pose(&pose).is_ok(), position_ok && within(theta, HEADING_LIMIT_RAD));
        prop_assert_eq!(check_goal(&Goal { seq: 1, timestamp_ns: 1, x, y }).is_ok(), position_ok);
    }

    #[test]
    fn the_gate_never_admits_a_decreasing_sequence_on_a_live_stream(
        samples in prop::collection::vec((any::<u64>(), 0u64..1_000_000_000), 1..50),
        stale in 1u64..100_000_000,
    ) {
        let limits = Limits { stale_after_ns: stale, future_tolerance_ns: 1_000_000 };
        let mut gate = StreamGate::default();
        let mut last: Option<(u64, u64)> = None;
        let mut now = 0u64;
        for (seq, dt) in samples {
            now = now.saturating_add(dt);
            let admitted = gate.admit(seq, now, now, &limits).is_ok();
            if let Some((prev_seq, prev_ts)) = last
                && seq <= prev_seq
                && now - prev_ts <= stale
            {
                prop_assert!(!admitted);
            }
            if admitted {
                last = Some((seq, now));
            }
        }
    }
}
