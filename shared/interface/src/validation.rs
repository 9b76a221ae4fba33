//! Every sample from a driver is untrusted input: these checks decide, without a clock of
//! their own, whether a sample may be used.
//!
//! ```
//! use detour_interface::validation::{Rejection, StreamGate};
//! let mut gate = StreamGate::default();
//! let limits = detour_interface::validation::Limits { stale_after_ns: 50_000_000, future_tolerance_ns: 1_000_000 };
//! assert_eq!(gate.admit(1, 1_000, 2_000, &limits), Ok(()));
//! assert_eq!(gate.admit(1, 1_000, 3_000, &limits), Err(Rejection::SequenceNotIncreasing { previous: 1, received: 1 }));
//! ```

use crate::messages::{Goal, IrSample, PoseSample};
use detour_core::ir_calibration::RAW_MAX;

/// The largest |x| and |y| of a pose or goal, metres. Finite is not valid: a goal of 1e300
/// overflows ρ to infinity. 10 km is beyond any floor a lab robot drives on, and at 1e4 m an
/// f64 still resolves 2e-12 m, far below the 1 cm goal tolerance.
pub const POSITION_LIMIT_M: f64 = 1e4;

/// The largest |θ| of a pose, radians (about 159 000 turns). A driver should wrap θ; an
/// unwrapped odometry angle stays exact to 1e-10 rad up to this bound, while at 1e16 rad one
/// f64 step is a whole radian and the heading is meaningless.
pub const HEADING_LIMIT_RAD: f64 = 1e6;

/// Why a sample was rejected.
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
pub enum Rejection {
    #[error("a value is NaN or infinite")]
    NonFinite,
    #[error("{field} = {value} is outside ±{limit}")]
    OutOfRange { field: &'static str, value: f64, limit: f64 },
    #[error("reserved field is {value:#x}, must be zero (a peer with another layout?)")]
    ReservedNotZero { value: u32 },
    #[error("raw value {raw} of sensor S_{sensor} exceeds the 12-bit ADC range 0..={RAW_MAX}")]
    RawOutOfRange { sensor: usize, raw: u16 },
    #[error("sequence number {received} does not follow {previous}")]
    SequenceNotIncreasing { previous: u64, received: u64 },
    #[error("timestamp is {ahead_ns} ns in the future of this host's CLOCK_MONOTONIC")]
    FromTheFuture { ahead_ns: u64 },
}

/// How old and how far in the future a sample may be, nanoseconds.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Limits {
    /// A stream whose newest sample is older than this is stale.
    pub stale_after_ns: u64,
    /// Timestamps ahead of the reader's clock by more than this are rejected.
    pub future_tolerance_ns: u64,
}

/// Tracks one stream's sequence numbers.
///
/// A sequence number must increase. The one exception is a producer that restarted: once the
/// stream has been stale (no sample newer than `stale_after_ns`), any sequence number starts it
/// afresh, so a new driver is picked up without restarting the daemon.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct StreamGate {
    last: Option<(u64, u64)>, // (seq, timestamp_ns) of the last admitted sample
}

impl StreamGate {
    pub fn admit(
        &mut self,
        seq: u64,
        timestamp_ns: u64,
        now_ns: u64,
        limits: &Limits,
    ) -> Result<(), Rejection> {
        if timestamp_ns > now_ns.saturating_add(limits.future_tolerance_ns) {
            return Err(Rejection::FromTheFuture { ahead_ns: timestamp_ns - now_ns });
        }
        if let Some((previous, last_ns)) = self.last {
            let restarted = now_ns.saturating_sub(last_ns) > limits.stale_after_ns;
            if seq <= previous && !restarted {
                return Err(Rejection::SequenceNotIncreasing { previous, received: seq });
            }
        }
        self.last = Some((seq, timestamp_ns));
        Ok(())
    }
}

/// Content checks of an IR sample. A non-zero `reserved` is rejected rather than ignored: the
/// contract says it is zero, so anything else is a peer writing another layout (or
/// uninitialised memory), and rejecting it now keeps the bytes free for a later version.
pub fn check_ir(sample: &IrSample) -> Result<(), Rejection> {
    if let Some(sensor) = sample.raw.iter().position(|&raw| raw > RAW_MAX) {
        return Err(Rejection::RawOutOfRange { sensor, raw: sample.raw[sensor] });
    }
    match sample.reserved {
        0 => Ok(()),
        value => Err(Rejection::ReservedNotZero { value }),
    }
}

/// Content checks of a pose sample: finite, |x|, |y| ≤ [`POSITION_LIMIT_M`], |θ| ≤
/// [`HEADING_LIMIT_RAD`].
pub fn check_pose(sample: &PoseSample) -> Result<(), Rejection> {
    bounded(&[
        ("pose.x", sample.x, POSITION_LIMIT_M),
        ("pose.y", sample.y, POSITION_LIMIT_M),
        ("pose.theta", sample.theta, HEADING_LIMIT_RAD),
    ])
}

/// Content checks of a goal: finite, |x|, |y| ≤ [`POSITION_LIMIT_M`].
pub fn check_goal(goal: &Goal) -> Result<(), Rejection> {
    check_goal_position(goal.x, goal.y)
}

/// The goal checks on a bare position: the daemon's `[goal]` and `detourctl goal` use them too.
pub fn check_goal_position(x: f64, y: f64) -> Result<(), Rejection> {
    bounded(&[("goal.x", x, POSITION_LIMIT_M), ("goal.y", y, POSITION_LIMIT_M)])
}

fn bounded(values: &[(&'static str, f64, f64)]) -> Result<(), Rejection> {
    for &(field, value, limit) in values {
        if !value.is_finite() {
            return Err(Rejection::NonFinite);
        }
        if value.abs() > limit {
            return Err(Rejection::OutOfRange { field, value, limit });
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    const LIMITS: Limits = Limits { stale_after_ns: 50_000_000, future_tolerance_ns: 1_000_000 };

    #[test]
    fn sequence_going_backwards_is_rejected_while_the_stream_is_live() {
        let mut gate = StreamGate::default();
        assert!(gate.admit(5, 100, 200, &LIMITS).is_ok());
        assert_eq!(
            gate.admit(4, 150, 300, &LIMITS),
            Err(Rejection::SequenceNotIncreasing { previous: 5, received: 4 })
        );
        assert!(gate.admit(6, 160, 300, &LIMITS).is_ok());
    }

    #[test]
    fn a_restarted_producer_is_accepted_after_the_stream_went_stale() {
        let mut gate = StreamGate::default();
        assert!(gate.admit(900, 1_000, 1_000, &LIMITS).is_ok());
        let later = 1_000 + LIMITS.stale_after_ns + 1;
        assert!(gate.admit(1, later, later, &LIMITS).is_ok());
    }

    #[test]
    fn timestamps_from_the_future_are_rejected() {
        let mut gate = StreamGate::default();
        assert_eq!(
            gate.admit(1, 3_000_000, 1_000_000, &LIMITS),
            Err(Rejection::FromTheFuture { ahead_ns: 2_000_000 })
        );
        assert!(gate.admit(1, 1_500_000, 1_000_000, &LIMITS).is_ok(), "within tolerance");
    }

    #[test]
    fn content_checks_reject_out_of_range_and_non_finite_values() {
        let ir = IrSample { raw: [0, 4095, 4096, 0, 0, 0], ..Default::default() };
        assert_eq!(check_ir(&ir), Err(Rejection::RawOutOfRange { sensor: 2, raw: 4096 }));
        assert_eq!(
            check_pose(&PoseSample { theta: f64::NAN, ..Default::default() }),
            Err(Rejection::NonFinite)
        );
        assert_eq!(check_goal(&Goal { x: f64::INFINITY, ..Default::default() }), Err(Rejection::NonFinite));
        assert!(check_pose(&PoseSample::default()).is_ok());
    }

    #[test]
    fn huge_finite_poses_and_goals_are_rejected_as_out_of_range() {
        let far = |x: f64| PoseSample { x, ..Default::default() };
        assert!(check_pose(&far(POSITION_LIMIT_M)).is_ok());
        for x in [1e200, -1e300, POSITION_LIMIT_M * 1.0001] {
            assert!(matches!(check_pose(&far(x)), Err(Rejection::OutOfRange { field: "pose.x", .. })), "{x}");
        }
        let spun = PoseSample { theta: 1e16, ..Default::default() };
        assert!(matches!(check_pose(&spun), Err(Rejection::OutOfRange { field: "pose.theta", .. })));
        for (x, y) in [(1e300, 1e300), (0.0, 1e154), (-2e4, 0.0)] {
            assert!(matches!(
                check_goal(&Goal { x, y, ..Default::default() }),
                Err(Rejection::OutOfRange { .. })
            ));
        }
    }

    #[test]
    fn a_non_zero_reserved_field_rejects_the_ir_sample() {
        let ir = IrSample { reserved: 1, ..Default::default() };
        assert_eq!(check_ir(&ir), Err(Rejection::ReservedNotZero { value: 1 }));
    }
}
