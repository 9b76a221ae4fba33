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

/// Why a sample was rejected.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
pub enum Rejection {
    #[error("a value is NaN or infinite")]
    NonFinite,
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

/// Content checks of an IR sample.
pub fn check_ir(sample: &IrSample) -> Result<(), Rejection> {
    match sample.raw.iter().position(|&raw| raw > RAW_MAX) {
        Some(sensor) => Err(Rejection::RawOutOfRange { sensor, raw: sample.raw[sensor] }),
        None => Ok(()),
    }
}

/// Content checks of a pose sample.
pub fn check_pose(sample: &PoseSample) -> Result<(), Rejection> {
    finite(&[sample.x, sample.y, sample.theta])
}

/// Content checks of a goal.
pub fn check_goal(goal: &Goal) -> Result<(), Rejection> {
    finite(&[goal.x, goal.y])
}

fn finite(values: &[f64]) -> Result<(), Rejection> {
    if values.iter().all(|v| v.is_finite()) { Ok(()) } else { Err(Rejection::NonFinite) }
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
}
