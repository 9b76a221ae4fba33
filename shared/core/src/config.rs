//! The core's configuration, one serde struct per section, validated once into a
//! [`Controller`](crate::cycle::Controller).
//!
//! Every section rejects unknown keys and fills missing ones with documented defaults, so an
//! empty TOML table is the handout's Demo 4.1 configuration.

use std::fmt;

use serde::{Deserialize, Serialize};

use crate::avoidance::AvoidanceConfig;
use crate::controller::ControllerConfig;
use crate::ir_calibration::IrCalibration;
use crate::kinematics::RobotGeometry;

/// Everything the control cycle needs to know; the daemon's config file embeds these sections.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct CoreConfig {
    /// `[controller]`: gains and goal tolerance (Eq. 4.12–4.13).
    pub controller: ControllerConfig,
    /// `[avoidance]`: d_min and d_free (Eq. 4.4–4.5).
    pub avoidance: AvoidanceConfig,
    /// `[robot]`: wheel and sensor geometry, wheel-speed limit.
    pub robot: RobotGeometry,
    /// `[ir]`: the Eq. (4.15) calibration.
    pub ir: IrCalibration,
}

/// A configuration value that cannot be used: the dotted key and what is wrong with it.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ConfigError {
    /// Dotted path of the offending key, e.g. `controller.k_alpha`.
    pub key: String,
    /// The condition it violates and how to fix it.
    pub reason: String,
}

impl ConfigError {
    pub fn new(key: impl Into<String>, reason: impl Into<String>) -> Self {
        Self { key: key.into(), reason: reason.into() }
    }
}

impl fmt::Display for ConfigError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "invalid `{}`: {}", self.key, self.reason)
    }
}

impl std::error::Error for ConfigError {}

/// Checks that `value` lies in (0, `max`]: every length, speed and calibration constant is
/// positive, and bounded so that no product of them in the cycle can overflow to infinity.
pub(crate) fn require_positive_at_most(key: &str, value: f64, max: f64) -> Result<(), ConfigError> {
    if value > 0.0 && value <= max {
        Ok(())
    } else {
        Err(ConfigError::new(key, format!("must be above 0 and at most {max}, got {value}")))
    }
}
