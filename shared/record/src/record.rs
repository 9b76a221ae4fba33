//! What the record holds: each item the loop received, decided and sent, and the start of a
//! run. Every item is `Copy` and fixed-size, so the loop hands it over without allocating.

use detour_control::control_loop::CycleTiming;
use detour_interface::messages::{DaemonStatus, Goal, IrSample, PoseSample, WheelCommand};
use detour_interface::mode::Mode;
use serde::{Deserialize, Serialize};

/// One item of the record, in the order the loop saw it: a cycle's samples, then its command,
/// then (every `status_every` cycles) its status, then the cycle itself.
#[derive(Debug, Clone, Copy, PartialEq)]
#[expect(clippy::large_enum_variant, reason = "a boxed status would allocate on the loop thread")]
pub enum Record {
    /// An IR sample the ports handed to the loop at `received_ns`, valid or not.
    Ir {
        received_ns: u64,
        sample: IrSample,
    },
    Pose {
        received_ns: u64,
        sample: PoseSample,
    },
    Goal {
        received_ns: u64,
        sample: Goal,
    },
    /// A command the loop published: each cycle's, and the final zero command.
    Command(WheelCommand),
    Status(DaemonStatus),
    /// The end of one cycle.
    Cycle(CycleRecord),
}

/// One cycle beyond its command: when it ran, and what the controller did.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CycleRecord {
    pub timing: CycleTiming,
    /// The mode, which names the strategy's sub-mode (`follow-boundary`, `scan`, …).
    pub mode: Mode,
    /// The safety figures of the core's step (`None` without a step: waiting, stale).
    pub safety: Option<Safety>,
}

/// The safety layer's figures of one step.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Safety {
    /// min_i d_i, metres.
    pub min_distance_m: f64,
    /// The body's clearance to the nearest point, metres, if one was near.
    pub clearance_m: Option<f64>,
    /// The factor in [0, 1] the safety layer applied to the requested velocity.
    pub speed_scale: f64,
}

/// The start of a segment: who recorded it, with what configuration, and where it stands in
/// its run (one daemon start to its stop).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Start {
    /// Unique per daemon start, and sorting in start order: `<unix ms>-<pid>`.
    pub run: String,
    /// 0 for the segment that starts the run, then 1, 2, … for those that continue it.
    pub segment: u32,
    pub version: String,
    pub git_commit: String,
    pub host: String,
    pub namespace: String,
    /// The effective configuration (`detourd --print-config`).
    pub config_toml: String,
    /// The goal resumed from before a restart, if any.
    pub resumed_goal: Option<ResumedGoal>,
}

/// A goal resumed at start-up, its coordinates as their bits so they come back exactly.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct ResumedGoal {
    pub x_bits: u64,
    pub y_bits: u64,
    pub timestamp_ns: u64,
}

impl ResumedGoal {
    pub fn new(x: f64, y: f64, timestamp_ns: u64) -> Self {
        Self { x_bits: x.to_bits(), y_bits: y.to_bits(), timestamp_ns }
    }

    pub fn position(&self) -> (f64, f64) {
        (f64::from_bits(self.x_bits), f64::from_bits(self.y_bits))
    }
}
