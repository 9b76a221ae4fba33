//! The network side of the contract: how `detour-bridge` names a robot's channels on Zenoh and
//! encodes their payloads, so that `detourctl --connect`, Foxglove and clients in any language
//! agree with it. `docs/interface.md` ("Over the network") documents every key.
//!
//! A payload travels as its `#[repr(C)]` bytes, little-endian, exactly as in shared memory,
//! tagged with its iceoryx2 type name (e.g. `detour::DaemonStatus::v4`): a reader checks the
//! tag and the length before it reinterprets the bytes, so a layout change (a new `::vN`) is
//! refused instead of misread.
//!
//! ```
//! use detour_interface::ipc::Channel;
//! use detour_interface::messages::Goal;
//! use detour_interface::remote::{decode, encode, key};
//! assert_eq!(key("lab-a", Channel::Status), "detour/lab-a/status");
//! let goal = Goal { seq: 1, timestamp_ns: 2, x: 0.5, y: -0.2 };
//! assert_eq!(decode::<Goal>(encode(&goal), Some("detour::Goal::v1")), Ok(goal));
//! ```

use zerocopy::{FromBytes, Immutable, IntoBytes, KnownLayout};

use crate::ipc::{Channel, Payload};
use crate::messages::type_name;

/// The first segment of every Detour key expression.
pub const KEY_ROOT: &str = "detour";

/// The key expression of a robot's channel: `detour/<robot>/<channel>`.
pub fn key(robot: &str, channel: Channel) -> String {
    format!("{KEY_ROOT}/{robot}/{}", channel.name())
}

/// The liveliness token a bridge holds for each robot it serves: `detour/<robot>/alive`.
pub fn alive_key(robot: &str) -> String {
    format!("{KEY_ROOT}/{robot}/alive")
}

/// Matches every robot's liveliness token.
pub const ALIVE_PATTERN: &str = "detour/*/alive";

/// The bridge's own counters for a robot (JSON, on query): `detour/<robot>/bridge`.
pub fn bridge_key(robot: &str) -> String {
    format!("{KEY_ROOT}/{robot}/bridge")
}

/// The robot's name in a key `detour/<robot>/...`.
pub fn robot_of(key: &str) -> Option<&str> {
    let mut parts = key.split('/');
    match (parts.next(), parts.next()) {
        (Some(KEY_ROOT), Some(robot)) if !robot.is_empty() => Some(robot),
        _ => None,
    }
}

/// Checks a robot name: one key segment of 1–64 ASCII letters, digits, '-', '_' or '.'; no
/// '/', '*', '$', '?' or '#', which Zenoh reads as key-expression syntax.
pub fn validate_robot_name(name: &str) -> Result<(), String> {
    crate::ipc::validate_namespace(name)
}

/// A payload that crosses the network as its raw bytes.
pub trait WirePayload: Payload + IntoBytes + FromBytes + Immutable + KnownLayout {}
impl<T: Payload + IntoBytes + FromBytes + Immutable + KnownLayout> WirePayload for T {}

/// The encoding tag of `T`'s bytes: its iceoryx2 type name.
pub fn encoding<T: WirePayload>() -> &'static str {
    type_name::<T>()
}

/// The bytes of a payload as they travel.
pub fn encode<T: WirePayload>(value: &T) -> &[u8] {
    value.as_bytes()
}

/// Why received bytes are not a payload of the expected type.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum WireError {
    #[error(
        "encoding tag {found:?} is not {expected:?}: the sender speaks another version of the Detour contract"
    )]
    Encoding { expected: &'static str, found: String },
    #[error("{len} bytes received where {expected_type} has {expected_len}")]
    Length { expected_type: &'static str, expected_len: usize, len: usize },
}

/// Reads a payload from `bytes`, checking the encoding tag (when the transport carries one,
/// which Zenoh may append to a MIME type after ';') and the length.
pub fn decode<T: WirePayload>(bytes: &[u8], tag: Option<&str>) -> Result<T, WireError> {
    let expected = encoding::<T>();
    if let Some(found) = tag {
        let schema = found.rsplit(';').next().unwrap_or(found);
        if schema != expected {
            return Err(WireError::Encoding { expected, found: found.to_owned() });
        }
    }
    T::read_from_bytes(bytes).map_err(|_| WireError::Length {
        expected_type: expected,
        expected_len: size_of::<T>(),
        len: bytes.len(),
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::messages::{DaemonStatus, Goal};

    #[test]
    fn a_status_survives_the_round_trip_through_its_bytes() {
        let status = DaemonStatus {
            seq: 7,
            mode: 2,
            goal_x: 0.7,
            deadline_misses: 3,
            strategy: 1,
            vy_m_s: -0.25,
            record_dropped: 9,
            ..Default::default()
        };
        let bytes = encode(&status);
        assert_eq!(bytes.len(), 352);
        assert_eq!(&bytes[..8], &7u64.to_le_bytes(), "little-endian, at the repr(C) offsets");
        assert_eq!(&bytes[288..292], &1u32.to_le_bytes());
        assert_eq!(&bytes[328..336], &(-0.25f64).to_le_bytes());
        assert_eq!(&bytes[344..], &9u64.to_le_bytes());
        assert_eq!(decode::<DaemonStatus>(bytes, Some("detour::DaemonStatus::v4")), Ok(status));
    }

    #[test]
    fn a_version_1_status_is_refused_by_its_tag_and_by_its_length() {
        let status = DaemonStatus::default();
        assert!(matches!(
            decode::<DaemonStatus>(
                encode(&status),
                Some("application/octet-stream;detour::DaemonStatus::v1")
            ),
            Err(WireError::Encoding { .. })
        ));
        assert!(matches!(decode::<DaemonStatus>(&[0; 288], None), Err(WireError::Length { len: 288, .. })));
    }

    #[test]
    fn bytes_tagged_with_another_type_or_of_another_length_are_refused() {
        let goal = Goal::default();
        assert!(matches!(
            decode::<Goal>(encode(&goal), Some("application/octet-stream;detour::Goal::v2")),
            Err(WireError::Encoding { .. })
        ));
        assert_eq!(
            decode::<Goal>(&[0; 31], None),
            Err(WireError::Length { expected_type: "detour::Goal::v1", expected_len: 32, len: 31 })
        );
        assert!(decode::<Goal>(encode(&goal), Some("application/octet-stream;detour::Goal::v1")).is_ok());
    }

    #[test]
    fn the_robot_is_read_back_from_its_keys() {
        assert_eq!(robot_of(&key("alpha", Channel::Pose)), Some("alpha"));
        assert_eq!(robot_of(&alive_key("beta")), Some("beta"));
        assert_eq!(robot_of("other/alpha/pose"), None);
        assert!(validate_robot_name("host.lab").is_ok());
        assert!(validate_robot_name("a/*").is_err());
    }
}
