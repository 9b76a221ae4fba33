//! The core's configuration, one serde struct per section, validated once into a
//! [`Controller`](crate::cycle::Controller).
//!
//! Every section rejects unknown keys and fills missing ones with documented defaults, so an
//! empty TOML table is the handout's Demo 4.1 configuration.

use std::fmt;
use std::ops::RangeInclusive;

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

    /// The same error, with why the bound is what it is.
    pub fn because(mut self, why: &str) -> Self {
        self.reason = format!("{} ({why})", self.reason);
        self
    }
}

impl fmt::Display for ConfigError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "invalid `{}`: {}", self.key, self.reason)
    }
}

impl std::error::Error for ConfigError {}

/// Checks that `value` lies in `range`, ends included (NaN never does); the message names both
/// ends in `unit` ("" for a plain number) and the value. Every section's range checks use it.
pub fn require_within(
    key: impl Into<String>,
    value: f64,
    range: RangeInclusive<f64>,
    unit: &str,
) -> Result<(), ConfigError> {
    if range.contains(&value) {
        return Ok(());
    }
    let unit = if unit.is_empty() { String::new() } else { format!(" {unit}") };
    let (min, max) = (range.start(), range.end());
    Err(ConfigError::new(key, format!("must be between {min} and {max}{unit}, got {value}")))
}

/// Where a byte offset of a configuration file's text lies: its 1-based line and column (in
/// characters), and the dotted key (`table.key`) of that line, for messages that point at it.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct TextPosition {
    pub line: usize,
    pub column: usize,
    pub key: String,
}

impl TextPosition {
    /// The position of `offset` in `text`; without an offset, the file as a whole.
    pub fn of(text: &str, offset: Option<usize>) -> Self {
        let before = text.get(..offset.unwrap_or(0)).unwrap_or(text);
        let line_start = before.rfind('\n').map_or(0, |i| i + 1);
        let key = offset.map_or_else(|| "(file)".to_owned(), |offset| key_at(text, offset));
        Self { line: before.matches('\n').count() + 1, column: before[line_start..].chars().count() + 1, key }
    }
}

/// The dotted key (`table.key`) of the line holding byte `offset` of a TOML text.
fn key_at(text: &str, offset: usize) -> String {
    let before = &text[..offset.min(text.len())];
    let line_start = before.rfind('\n').map_or(0, |i| i + 1);
    let line = text[line_start..].lines().next().unwrap_or("").trim();
    let table_name = |l: &str| l.trim_matches(|c| c == '[' || c == ']').trim().to_owned();
    if line.starts_with('[') {
        return table_name(line);
    }
    let table =
        before[..line_start].lines().rev().map(str::trim).find(|l| l.starts_with('[')).map(table_name);
    let key = line.split('=').next().unwrap_or("").trim();
    match (table, key.is_empty()) {
        (Some(t), false) => format!("{t}.{key}"),
        (Some(t), true) => t,
        (None, false) => key.to_owned(),
        (None, true) => "(file)".to_owned(),
    }
}

/// Checks that `value` lies in (0, `max`]: every length, speed and calibration constant is
/// positive, and bounded so that no product of them in the cycle can overflow to infinity.
pub fn require_positive_at_most(key: &str, value: f64, max: f64) -> Result<(), ConfigError> {
    if value > 0.0 && value <= max {
        Ok(())
    } else {
        Err(ConfigError::new(key, format!("must be above 0 and at most {max}, got {value}")))
    }
}
