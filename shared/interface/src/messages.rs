//! IPC payloads: the contract between `detourd` and any driver, in any language.
//!
//! Every payload is `#[repr(C)]`, fixed-size, without implicit padding (spare bytes are named
//! `reserved` and must be zero), and carries an explicit iceoryx2 type name with a version
//! suffix: changing a layout means a new name, so mismatched peers fail to connect instead of
//! misreading bytes. `docs/interface.md` documents each field; a test pins sizes and offsets.
//!
//! Sequence numbers start at 1 and increase by one per sample of a stream; timestamps are
//! CLOCK_MONOTONIC nanoseconds of the host, taken when the sample was produced.
//!
//! ```
//! use detour_interface::messages::IrSample;
//! assert_eq!(std::mem::size_of::<IrSample>(), 32);
//! ```

use detour_core::avoidance::Strategy;
use detour_core::boundary_following::Side;
use detour_core::sensor_health::{SensorFaults, SensorSet};
use iceoryx2::prelude::ZeroCopySend;
use zerocopy::{FromBytes, Immutable, IntoBytes, KnownLayout};

/// Six raw IR readings, published by the driver.
#[derive(
    Debug, Clone, Copy, Default, PartialEq, Eq, ZeroCopySend, IntoBytes, FromBytes, Immutable, KnownLayout,
)]
#[repr(C)]
#[type_name("detour::IrSample::v1")]
pub struct IrSample {
    pub seq: u64,
    pub timestamp_ns: u64,
    /// V_raw of S_0 … S_5, 12-bit ADC counts (0..=4095).
    pub raw: [u16; 6],
    pub reserved: u32,
}

/// The robot's posture in the base frame, published by the driver (odometry or ground truth).
#[derive(
    Debug, Clone, Copy, Default, PartialEq, ZeroCopySend, IntoBytes, FromBytes, Immutable, KnownLayout,
)]
#[repr(C)]
#[type_name("detour::PoseSample::v1")]
pub struct PoseSample {
    pub seq: u64,
    pub timestamp_ns: u64,
    /// Metres, base frame F^0.
    pub x: f64,
    pub y: f64,
    /// Radians, from x_0 to x_R.
    pub theta: f64,
}

/// A goal position in the base frame; the newest one wins.
#[derive(
    Debug, Clone, Copy, Default, PartialEq, ZeroCopySend, IntoBytes, FromBytes, Immutable, KnownLayout,
)]
#[repr(C)]
#[type_name("detour::Goal::v1")]
pub struct Goal {
    pub seq: u64,
    pub timestamp_ns: u64,
    /// Metres, base frame F^0.
    pub x: f64,
    pub y: f64,
}

/// Wheel angular velocities computed by `detourd`, with the provenance of its inputs so that
/// sensor-to-actuator latency can be measured.
#[derive(
    Debug, Clone, Copy, Default, PartialEq, ZeroCopySend, IntoBytes, FromBytes, Immutable, KnownLayout,
)]
#[repr(C)]
#[type_name("detour::WheelCommand::v1")]
pub struct WheelCommand {
    pub seq: u64,
    pub timestamp_ns: u64,
    /// φ̇ of wheels 0, 1, 2, rad/s, within ±max_wheel_speed_rad_s.
    pub wheel_rad_s: [f64; 3],
    /// Sequence number and timestamp of the IR sample this command was computed from (0: none).
    pub ir_seq: u64,
    pub ir_timestamp_ns: u64,
    /// Sequence number and timestamp of the pose sample this command was computed from (0: none).
    pub pose_seq: u64,
    pub pose_timestamp_ns: u64,
    /// [`Mode`](crate::mode::Mode) as its wire value.
    pub mode: u32,
    pub reserved: u32,
}

/// Summary statistics of a duration, nanoseconds.
#[derive(
    Debug, Clone, Copy, Default, PartialEq, Eq, ZeroCopySend, IntoBytes, FromBytes, Immutable, KnownLayout,
)]
#[repr(C)]
#[type_name("detour::DurationStats::v1")]
pub struct DurationStats {
    pub min_ns: u64,
    pub mean_ns: u64,
    pub p50_ns: u64,
    pub p99_ns: u64,
    pub p999_ns: u64,
    pub max_ns: u64,
}

/// The daemon's state and loop health, published at the status rate.
///
/// Version 2 appends what the strategy is doing (`strategy` … `vy_m_s`) to version 1's fields,
/// version 3 the state of the daemon's record (`record_state`, `record_dropped`), version 4 the
/// sensors found dead or stuck in version 3's spare bytes (`dead_sensors`, `stuck_sensors`);
/// earlier fields keep their offsets.
#[derive(
    Debug, Clone, Copy, Default, PartialEq, ZeroCopySend, IntoBytes, FromBytes, Immutable, KnownLayout,
)]
#[repr(C)]
#[type_name("detour::DaemonStatus::v4")]
pub struct DaemonStatus {
    pub seq: u64,
    pub timestamp_ns: u64,
    /// [`Mode`](crate::mode::Mode) of the last cycle, as its wire value.
    pub mode: u32,
    /// 1 when a goal is set, 0 otherwise (then `goal_x`, `goal_y` are 0).
    pub has_goal: u32,
    pub goal_x: f64,
    pub goal_y: f64,
    /// Active target (goal, or temporary goal while avoiding), base frame, metres.
    pub target_x: f64,
    pub target_y: f64,
    /// ρ and α toward the active target, metres and radians.
    pub rho: f64,
    pub alpha: f64,
    /// ρ toward the final goal, metres.
    pub goal_distance_m: f64,
    /// Commanded v (m/s) and ω (rad/s).
    pub v: f64,
    pub omega: f64,
    /// Smallest IR distance of the last cycle, metres.
    pub min_distance_m: f64,
    /// Nominal loop period, ns.
    pub period_ns: u64,
    /// Cycles run since start.
    pub cycles: u64,
    /// From the loop's first release to the release of its latest cycle, ns: the mean rate is
    /// (cycles − 1) / uptime.
    pub uptime_ns: u64,
    /// Releases skipped because a cycle overran past them.
    pub missed_releases: u64,
    /// Cycles that completed after their deadline.
    pub deadline_misses: u64,
    /// Wake-up time minus scheduled release.
    pub lateness: DurationStats,
    /// Time from wake-up to the command being published.
    pub execution: DurationStats,
    /// Age of the newest accepted IR / pose sample at the last cycle, ns (u64::MAX: none yet).
    pub ir_age_ns: u64,
    pub pose_age_ns: u64,
    /// Samples rejected by validation, per channel.
    pub rejected_ir: u64,
    pub rejected_pose: u64,
    pub rejected_goal: u64,
    /// Times the inputs went stale.
    pub stale_events: u64,
    /// [`Strategy`] configured, as its wire value (0 guarded, 1 handout).
    pub strategy: u32,
    /// In mode `follow-boundary`, the side the boundary is kept on ([`FOLLOW_SIDE_LEFT`],
    /// [`FOLLOW_SIDE_RIGHT`]); [`FOLLOW_SIDE_NONE`] in every other mode.
    pub follow_side: u32,
    /// (Guarded) obstacle points the strategy remembers, 0 ..= 256 (always 0 with the
    /// handout's strategy).
    pub remembered_points: u32,
    /// 1 when `clearance_m` holds a value, 0 when no seen or remembered point was near.
    pub has_clearance: u32,
    /// (Guarded) the body's clearance to the nearest seen or remembered point that the safety
    /// layer used, metres (0 when `has_clearance` is 0).
    pub clearance_m: f64,
    /// (Guarded) the factor in [0, 1] the safety layer scaled the requested velocity by (1: it
    /// did not act, and always with the handout's strategy).
    pub speed_scale: f64,
    /// The commanded translation in the robot frame, m/s, from the wheel speeds sent (after
    /// saturation; zero while the wheels are held): `vx_m_s` along x_R (forward), `vy_m_s` along
    /// y_R (to the left). The guarded strategy translates sideways; the handout's never does.
    pub vx_m_s: f64,
    pub vy_m_s: f64,
    /// The daemon's record: [`RECORD_OFF`], [`RECORD_ON`] or [`RECORD_STOPPED`].
    pub record_state: u32,
    /// (Guarded) the IR sensors found dead (reading open space through what others see) and
    /// stuck (one reading while the robot moves), bit i for S_i; their readings are ignored
    /// while they are (always 0 with the handout's strategy).
    pub dead_sensors: u16,
    pub stuck_sensors: u16,
    /// Record items dropped: the writer fell behind, or recording stopped.
    pub record_dropped: u64,
}

/// [`DaemonStatus::record_state`]: recording is off (`[record] enabled = false`).
pub const RECORD_OFF: u32 = 0;
/// [`DaemonStatus::record_state`]: recording.
pub const RECORD_ON: u32 = 1;
/// [`DaemonStatus::record_state`]: recording stopped (the disk is full or failing, or the record
/// directory cannot be created; the daemon's log says which); the loop runs on.
pub const RECORD_STOPPED: u32 = 2;

/// [`DaemonStatus::follow_side`]: not following a boundary.
pub const FOLLOW_SIDE_NONE: u32 = 0;
/// [`DaemonStatus::follow_side`]: the boundary is on the robot's left.
pub const FOLLOW_SIDE_LEFT: u32 = 1;
/// [`DaemonStatus::follow_side`]: the boundary is on the robot's right.
pub const FOLLOW_SIDE_RIGHT: u32 = 2;

/// The name of a boundary side (`none` when not following one), in status output and
/// recordings.
pub fn side_name(side: Option<Side>) -> &'static str {
    match side {
        None => "none",
        Some(Side::Left) => "left",
        Some(Side::Right) => "right",
    }
}

impl DaemonStatus {
    /// The strategy, or `None` for a wire value this version does not know.
    pub fn strategy(&self) -> Option<Strategy> {
        Strategy::from_wire(self.strategy)
    }

    /// The side of the boundary being followed, if the robot follows one.
    pub fn follow_side(&self) -> Option<Side> {
        match self.follow_side {
            FOLLOW_SIDE_LEFT => Some(Side::Left),
            FOLLOW_SIDE_RIGHT => Some(Side::Right),
            _ => None,
        }
    }

    /// The wire value of `side` for [`DaemonStatus::follow_side`].
    pub fn follow_side_wire(side: Option<Side>) -> u32 {
        match side {
            None => FOLLOW_SIDE_NONE,
            Some(Side::Left) => FOLLOW_SIDE_LEFT,
            Some(Side::Right) => FOLLOW_SIDE_RIGHT,
        }
    }

    /// The safety layer's clearance, if a point was near.
    pub fn clearance(&self) -> Option<f64> {
        (self.has_clearance == 1).then_some(self.clearance_m)
    }

    /// The sensors found dead and stuck (bits above S_5 ignored).
    pub fn sensor_faults(&self) -> SensorFaults {
        let set = |bits: u16| SensorSet::from_bits((bits & 0xff) as u8);
        SensorFaults { dead: set(self.dead_sensors), stuck: set(self.stuck_sensors) }
    }

    /// The record's state as `detourctl status` names it (`unknown` for a value this version
    /// does not know).
    pub fn record_state_name(&self) -> &'static str {
        match self.record_state {
            RECORD_OFF => "off",
            RECORD_ON => "recording",
            RECORD_STOPPED => "stopped",
            _ => "unknown",
        }
    }
}

/// The iceoryx2 type name of a payload (e.g. `detour::Goal::v1`): the network encoding tag of
/// its bytes too, so a peer on another host knows the layout it receives.
pub fn type_name<T: ZeroCopySend>() -> &'static str {
    // SAFETY: `type_name` is unsafe only because a hand-written impl could lie about the type;
    // every payload here derives it.
    unsafe { <T as ZeroCopySend>::type_name() }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::mem::{offset_of, size_of};

    #[test]
    fn payload_layouts_match_docs_interface_md() {
        assert_eq!(size_of::<IrSample>(), 32);
        assert_eq!((offset_of!(IrSample, raw), offset_of!(IrSample, reserved)), (16, 28));
        assert_eq!(size_of::<PoseSample>(), 40);
        assert_eq!(
            [offset_of!(PoseSample, x), offset_of!(PoseSample, y), offset_of!(PoseSample, theta)],
            [16, 24, 32]
        );
        assert_eq!(size_of::<Goal>(), 32);
        assert_eq!([offset_of!(Goal, x), offset_of!(Goal, y)], [16, 24]);
        assert_eq!(size_of::<WheelCommand>(), 80);
        assert_eq!(
            [
                offset_of!(WheelCommand, wheel_rad_s),
                offset_of!(WheelCommand, ir_seq),
                offset_of!(WheelCommand, ir_timestamp_ns),
                offset_of!(WheelCommand, pose_seq),
                offset_of!(WheelCommand, pose_timestamp_ns),
                offset_of!(WheelCommand, mode),
                offset_of!(WheelCommand, reserved),
            ],
            [16, 40, 48, 56, 64, 72, 76]
        );
        assert_eq!(size_of::<DurationStats>(), 48);
        assert_eq!(size_of::<DaemonStatus>(), 352);
        assert_eq!(
            [
                offset_of!(DaemonStatus, mode),
                offset_of!(DaemonStatus, has_goal),
                offset_of!(DaemonStatus, goal_x),
                offset_of!(DaemonStatus, target_x),
                offset_of!(DaemonStatus, rho),
                offset_of!(DaemonStatus, goal_distance_m),
                offset_of!(DaemonStatus, v),
                offset_of!(DaemonStatus, min_distance_m),
                offset_of!(DaemonStatus, period_ns),
                offset_of!(DaemonStatus, cycles),
                offset_of!(DaemonStatus, uptime_ns),
                offset_of!(DaemonStatus, missed_releases),
                offset_of!(DaemonStatus, deadline_misses),
                offset_of!(DaemonStatus, lateness),
                offset_of!(DaemonStatus, execution),
                offset_of!(DaemonStatus, ir_age_ns),
                offset_of!(DaemonStatus, pose_age_ns),
                offset_of!(DaemonStatus, rejected_ir),
                offset_of!(DaemonStatus, rejected_pose),
                offset_of!(DaemonStatus, rejected_goal),
                offset_of!(DaemonStatus, stale_events),
            ],
            [16, 20, 24, 40, 56, 72, 80, 96, 104, 112, 120, 128, 136, 144, 192, 240, 248, 256, 264, 272, 280]
        );
        assert_eq!(
            [
                offset_of!(DaemonStatus, strategy),
                offset_of!(DaemonStatus, follow_side),
                offset_of!(DaemonStatus, remembered_points),
                offset_of!(DaemonStatus, has_clearance),
                offset_of!(DaemonStatus, clearance_m),
                offset_of!(DaemonStatus, speed_scale),
                offset_of!(DaemonStatus, vx_m_s),
                offset_of!(DaemonStatus, vy_m_s),
                offset_of!(DaemonStatus, record_state),
                offset_of!(DaemonStatus, dead_sensors),
                offset_of!(DaemonStatus, stuck_sensors),
                offset_of!(DaemonStatus, record_dropped),
            ],
            [288, 292, 296, 300, 304, 312, 320, 328, 336, 340, 342, 344]
        );
    }

    #[test]
    fn the_status_has_no_implicit_padding() {
        // The sum of the fields' sizes is the struct's size: no byte is left undefined.
        let s = DaemonStatus::default();
        let fields = 2 * size_of::<u64>()
            + 2 * size_of::<u32>()
            + 10 * size_of::<f64>()
            + 5 * size_of::<u64>()
            + 2 * size_of::<DurationStats>()
            + 6 * size_of::<u64>()
            + 4 * size_of::<u32>()
            + 4 * size_of::<f64>()
            + size_of::<u32>()
            + 2 * size_of::<u16>()
            + size_of::<u64>();
        assert_eq!(fields, size_of_val(&s));
        assert_eq!(size_of::<DurationStats>(), 6 * size_of::<u64>());
    }

    #[test]
    fn the_status_decodes_strategy_side_and_clearance() {
        let mut s = DaemonStatus { strategy: 1, follow_side: FOLLOW_SIDE_LEFT, ..Default::default() };
        assert_eq!(s.strategy(), Some(Strategy::Handout));
        assert_eq!(s.follow_side(), Some(Side::Left));
        assert_eq!(s.clearance(), None);
        (s.has_clearance, s.clearance_m, s.strategy, s.follow_side) = (1, 0.03, 7, 9);
        assert_eq!((s.strategy(), s.follow_side(), s.clearance()), (None, None, Some(0.03)));
        for side in [None, Some(Side::Left), Some(Side::Right)] {
            let wire = DaemonStatus::follow_side_wire(side);
            assert_eq!(DaemonStatus { follow_side: wire, ..Default::default() }.follow_side(), side);
        }
        let names = [RECORD_OFF, RECORD_ON, RECORD_STOPPED, 3]
            .map(|record_state| DaemonStatus { record_state, ..Default::default() }.record_state_name());
        assert_eq!(names, ["off", "recording", "stopped", "unknown"]);
    }

    #[test]
    fn type_names_carry_a_version() {
        use iceoryx2::prelude::ZeroCopySend;
        // SAFETY: `type_name` is unsafe only because implementors could lie; ours are derived.
        let names = unsafe {
            [
                IrSample::type_name(),
                PoseSample::type_name(),
                Goal::type_name(),
                WheelCommand::type_name(),
                DaemonStatus::type_name(),
            ]
        };
        for name in names {
            let version = if name.starts_with("detour::DaemonStatus::") { "::v4" } else { "::v1" };
            assert!(name.starts_with("detour::") && name.ends_with(version), "{name}");
        }
    }
}
