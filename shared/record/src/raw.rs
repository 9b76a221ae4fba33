//! The record's raw channels: each item's exact bytes, from which a replay rebuilds it bit for
//! bit. Samples, commands and statuses are their IPC payloads (`#[repr(C)]`, little-endian,
//! `docs/interface.md`); a cycle is [`CYCLE_BYTES`] of little-endian fields; the start is JSON.
//! The log time of a sample is when the loop received it, of everything else when it was made.

use detour_control::control_loop::CycleTiming;
use detour_interface::messages::{DaemonStatus, Goal, IrSample, PoseSample, WheelCommand, type_name};
use detour_interface::mode::Mode;
use zerocopy::{FromBytes, IntoBytes};

use crate::record::{CycleRecord, Record, Safety, Start};

pub const START_TOPIC: &str = "/record/start";
pub const IR_TOPIC: &str = "/record/ir";
pub const POSE_TOPIC: &str = "/record/pose";
pub const GOAL_TOPIC: &str = "/record/goal";
pub const COMMAND_TOPIC: &str = "/record/command";
pub const STATUS_TOPIC: &str = "/record/status";
pub const CYCLE_TOPIC: &str = "/record/cycle";

/// The message encoding of the raw channels but the start's (which is `json`).
pub const RAW_ENCODING: &str = "detour.raw";

/// The type name of a cycle's bytes.
pub const CYCLE_TYPE: &str = "detour::CycleRecord::v1";

/// The raw channels but the start's, with the type each carries (a channel's `type` metadata):
/// the payloads' iceoryx2 type names.
pub fn raw_topics() -> [(&'static str, &'static str); 6] {
    [
        (IR_TOPIC, type_name::<IrSample>()),
        (POSE_TOPIC, type_name::<PoseSample>()),
        (GOAL_TOPIC, type_name::<Goal>()),
        (COMMAND_TOPIC, type_name::<WheelCommand>()),
        (STATUS_TOPIC, type_name::<DaemonStatus>()),
        (CYCLE_TOPIC, CYCLE_TYPE),
    ]
}

/// A cycle's size: release, wake, done, skipped (u64), mode, flags (u32: 1 a step, 2 a
/// clearance), minimum distance, clearance, speed scale (f64).
pub const CYCLE_BYTES: usize = 4 * 8 + 2 * 4 + 3 * 8;

/// Why a raw message could not be read back.
#[derive(Debug, thiserror::Error)]
pub enum DecodeError {
    #[error("a {topic} message of {len} bytes: not one this version wrote")]
    Size { topic: String, len: usize },
    #[error("a cycle with mode {0}, which this version does not know")]
    Mode(u32),
    #[error("an unreadable start: {0}")]
    Start(#[from] serde_json::Error),
}

/// The topic, log time and bytes of `record`, the bytes appended to `out`.
pub fn encode(record: &Record, out: &mut Vec<u8>) -> (&'static str, u64) {
    let (topic, log_ns, bytes): (_, _, &[u8]) = match record {
        Record::Ir { received_ns, sample } => (IR_TOPIC, *received_ns, sample.as_bytes()),
        Record::Pose { received_ns, sample } => (POSE_TOPIC, *received_ns, sample.as_bytes()),
        Record::Goal { received_ns, sample } => (GOAL_TOPIC, *received_ns, sample.as_bytes()),
        Record::Command(c) => (COMMAND_TOPIC, c.timestamp_ns, c.as_bytes()),
        Record::Status(s) => (STATUS_TOPIC, s.timestamp_ns, s.as_bytes()),
        Record::Cycle(c) => {
            encode_cycle(c, out);
            return (CYCLE_TOPIC, c.timing.wake_ns);
        }
    };
    out.extend_from_slice(bytes);
    (topic, log_ns)
}

fn encode_cycle(c: &CycleRecord, out: &mut Vec<u8>) {
    let t = c.timing;
    for v in [t.release_ns, t.wake_ns, t.done_ns, t.skipped] {
        out.extend_from_slice(&v.to_le_bytes());
    }
    let safety = c.safety.unwrap_or(Safety { min_distance_m: 0.0, clearance_m: None, speed_scale: 1.0 });
    let flags = u32::from(c.safety.is_some()) | u32::from(safety.clearance_m.is_some()) << 1;
    out.extend_from_slice(&(c.mode as u32).to_le_bytes());
    out.extend_from_slice(&flags.to_le_bytes());
    for v in [safety.min_distance_m, safety.clearance_m.unwrap_or(0.0), safety.speed_scale] {
        out.extend_from_slice(&v.to_le_bytes());
    }
}

/// The record a raw message on `topic` logged at `log_ns` holds; `None` for a topic that is
/// not a raw one (the viewing channels).
pub fn decode(topic: &str, log_ns: u64, data: &[u8]) -> Result<Option<Record>, DecodeError> {
    let size = || DecodeError::Size { topic: topic.to_owned(), len: data.len() };
    let record = match topic {
        IR_TOPIC => {
            Record::Ir { received_ns: log_ns, sample: IrSample::read_from_bytes(data).map_err(|_| size())? }
        }
        POSE_TOPIC => Record::Pose {
            received_ns: log_ns,
            sample: PoseSample::read_from_bytes(data).map_err(|_| size())?,
        },
        GOAL_TOPIC => {
            Record::Goal { received_ns: log_ns, sample: Goal::read_from_bytes(data).map_err(|_| size())? }
        }
        COMMAND_TOPIC => Record::Command(WheelCommand::read_from_bytes(data).map_err(|_| size())?),
        STATUS_TOPIC => Record::Status(DaemonStatus::read_from_bytes(data).map_err(|_| size())?),
        CYCLE_TOPIC => Record::Cycle(decode_cycle(data).ok_or_else(size)??),
        _ => return Ok(None),
    };
    Ok(Some(record))
}

fn decode_cycle(data: &[u8]) -> Option<Result<CycleRecord, DecodeError>> {
    let data: &[u8; CYCLE_BYTES] = data.try_into().ok()?;
    let u64_at = |i: usize| u64::from_le_bytes(data[i..i + 8].try_into().expect("8 bytes"));
    let u32_at = |i: usize| u32::from_le_bytes(data[i..i + 4].try_into().expect("4 bytes"));
    let f64_at = |i: usize| f64::from_bits(u64_at(i));
    let timing =
        CycleTiming { release_ns: u64_at(0), wake_ns: u64_at(8), done_ns: u64_at(16), skipped: u64_at(24) };
    let (mode, flags) = (u32_at(32), u32_at(36));
    let safety = (flags & 1 != 0).then(|| Safety {
        min_distance_m: f64_at(40),
        clearance_m: (flags & 2 != 0).then(|| f64_at(48)),
        speed_scale: f64_at(56),
    });
    Some(
        Mode::from_wire(mode).map(|mode| CycleRecord { timing, mode, safety }).ok_or(DecodeError::Mode(mode)),
    )
}

/// The start's bytes.
pub fn encode_start(start: &Start) -> Vec<u8> {
    serde_json::to_vec(start).expect("a start always serialises")
}

pub fn decode_start(data: &[u8]) -> Result<Start, DecodeError> {
    Ok(serde_json::from_slice(data)?)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_record_comes_back_bit_for_bit() {
        let timing = CycleTiming { release_ns: 10, wake_ns: 12, done_ns: 40, skipped: 1 };
        let safety =
            Safety { min_distance_m: 0.1 + 0.2, clearance_m: Some(f64::MIN_POSITIVE), speed_scale: 0.5 };
        let records = [
            Record::Ir {
                received_ns: 7,
                sample: IrSample { seq: 3, timestamp_ns: 5, raw: [1, 2, 3, 4, 5, 4095], reserved: 0 },
            },
            Record::Pose {
                received_ns: 8,
                sample: PoseSample { seq: 1, timestamp_ns: 6, x: -0.0, y: 1e-300, theta: 3.0 },
            },
            Record::Goal { received_ns: 9, sample: Goal { seq: 1, timestamp_ns: 2, x: 1.5, y: -2.5 } },
            Record::Command(WheelCommand {
                seq: 4,
                timestamp_ns: 12,
                wheel_rad_s: [0.1, -0.2, 1.0 / 3.0],
                ..Default::default()
            }),
            Record::Cycle(CycleRecord { timing, mode: Mode::FollowBoundary, safety: Some(safety) }),
            Record::Cycle(CycleRecord { timing, mode: Mode::Waiting, safety: None }),
        ];
        for record in records {
            let mut bytes = Vec::new();
            let (topic, log_ns) = encode(&record, &mut bytes);
            assert_eq!(decode(topic, log_ns, &bytes).unwrap(), Some(record));
        }
    }

    #[test]
    fn a_message_of_the_wrong_size_is_an_error_not_a_record() {
        assert!(matches!(decode(IR_TOPIC, 0, &[0; 31]), Err(DecodeError::Size { .. })));
        assert!(matches!(decode(CYCLE_TOPIC, 0, &[0; CYCLE_BYTES + 1]), Err(DecodeError::Size { .. })));
        assert!(decode("/wheel_cmd", 0, b"{}").unwrap().is_none());
    }
}
