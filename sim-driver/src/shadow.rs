//! The obstacle memory of a live run, for plots and recordings.
//!
//! `detourd` keeps its memory to itself: the contract carries only its size
//! (`DaemonStatus::remembered_points`), since 256 points at every status would be 8 KiB a message
//! for a picture. The driver knows every sample it sends, so it runs the same pure core `step`,
//! with the same configuration, on them and keeps the state: its memory is the daemon's as far
//! as both see the same samples in the same cycles (with the phase lock, each cycle takes the
//! sample just sent). In-process runs draw the loop's own memory instead.

use detour_control::config::DaemonConfig;
use detour_core::config::ConfigError;
use detour_core::cycle::{Controller, ControllerState, step};
use detour_core::frames::{Pose, SENSOR_COUNT};
use nalgebra::Point2;

use crate::record::MemorySnapshot;

/// The core's state as the daemon would compute it from the samples the driver sends.
pub struct ShadowController {
    controller: Controller,
    state: ControllerState,
    goal: Point2<f64>,
    period_s: f64,
}

impl ShadowController {
    /// The core of `config`, pursuing `goal`.
    pub fn new(config: &DaemonConfig, goal: Point2<f64>) -> Result<Self, ConfigError> {
        Ok(Self {
            controller: config.controller()?,
            state: ControllerState::default(),
            goal,
            period_s: 1.0 / config.control_loop.rate_hz,
        })
    }

    /// One cycle on the readings and pose just sent.
    pub fn observe(&mut self, raw: &[u16; SENSOR_COUNT], pose: &Pose) {
        step(&self.controller, &mut self.state, raw, pose, Some(&self.goal));
    }

    /// The remembered points now, with their ages.
    pub fn memory(&self, time_s: f64) -> MemorySnapshot {
        MemorySnapshot::of(time_s, &self.state.memory, self.period_s)
    }
}
