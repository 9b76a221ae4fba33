//! Step 1 of the handout: collision risk with hysteresis (Eq. 4.4–4.5) and the temporary goal
//! from the collision-free sensor vectors (Eq. 4.6–4.11).
//!
//! ```
//! use detour_core::avoidance::{AvoidanceConfig, Risk};
//! let cfg = AvoidanceConfig::default();
//! assert_eq!(Risk::Clear.update(0.07, &cfg), Risk::AtRisk);  // ≤ d_min = 0.08
//! assert_eq!(Risk::AtRisk.update(0.09, &cfg), Risk::AtRisk); // between d_min and d_free
//! assert_eq!(Risk::AtRisk.update(0.10, &cfg), Risk::Clear);  // ≥ d_free = 0.10
//! ```

use nalgebra::{Point2, Vector2};
use serde::{Deserialize, Serialize};

use crate::config::{ConfigError, require_positive_at_most};
use crate::frames::{Pose, SENSOR_COUNT, SensorFrames, wrap_angle};
use crate::guarded::GuardedConfig;
use crate::obstacle_memory::MemoryConfig;
use crate::safety::SafetyConfig;

/// Distances of the six sensors S_0 … S_5, metres.
pub type Distances = [f64; SENSOR_COUNT];

/// Which avoidance strategy the cycle runs. The discriminants are part of the IPC contract
/// (`DaemonStatus::strategy`, `docs/interface.md`).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
#[repr(u32)]
pub enum Strategy {
    /// Obstacle memory, boundary following and a safety layer ([`crate::guarded`]); the default.
    #[default]
    Guarded = 0,
    /// The handout's Section 4.1 exactly (temporary goal, Eq. 4.4–4.13), to reproduce the lab.
    Handout = 1,
}

impl Strategy {
    pub const ALL: [Strategy; 2] = [Strategy::Guarded, Strategy::Handout];

    /// The strategy of a wire value, or `None` for a value this version does not know.
    pub fn from_wire(value: u32) -> Option<Strategy> {
        Strategy::ALL.into_iter().find(|s| *s as u32 == value)
    }

    pub fn name(self) -> &'static str {
        match self {
            Strategy::Guarded => "guarded",
            Strategy::Handout => "handout",
        }
    }
}

/// `[avoidance]`: the strategy, the two thresholds of Eq. (4.4) and (4.5) that the handout's
/// strategy uses, and the guarded strategy's sub-sections.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct AvoidanceConfig {
    /// `"guarded"` (default) or `"handout"`.
    pub strategy: Strategy,
    /// d_min: at or below this distance a sensor direction is blocked, metres (default 0.08).
    pub d_min_m: f64,
    /// d_free: at or above this distance a sensor direction is collision-free, metres
    /// (default 1.25 · d_min = 0.10).
    pub d_free_m: f64,
    /// A temporary goal counts as reached, and the final goal is restored, within this
    /// distance, metres (default 0.10).
    pub temporary_goal_reached_m: f64,
    /// `[avoidance.guarded]`: the guarded strategy's motion.
    pub guarded: GuardedConfig,
    /// `[avoidance.memory]`: the guarded strategy's obstacle memory.
    pub memory: MemoryConfig,
    /// `[avoidance.safety]`: the guarded strategy's safety layer.
    pub safety: SafetyConfig,
}

impl Default for AvoidanceConfig {
    fn default() -> Self {
        Self {
            strategy: Strategy::default(),
            d_min_m: 0.08,
            d_free_m: 1.25 * 0.08,
            temporary_goal_reached_m: 0.10,
            guarded: GuardedConfig::default(),
            memory: MemoryConfig::default(),
            safety: SafetyConfig::default(),
        }
    }
}

impl AvoidanceConfig {
    pub fn validate(&self) -> Result<(), ConfigError> {
        require_positive_at_most("avoidance.d_min_m", self.d_min_m, 10.0)?;
        require_positive_at_most("avoidance.temporary_goal_reached_m", self.temporary_goal_reached_m, 10.0)?;
        if !(self.d_free_m > self.d_min_m && self.d_free_m <= 10.0) {
            return Err(ConfigError::new(
                "avoidance.d_free_m",
                format!(
                    "must be larger than avoidance.d_min_m ({}) for the hysteresis of Eq. (4.5), and at most 10 m; the handout uses 1.25 · d_min",
                    self.d_min_m
                ),
            ));
        }
        self.guarded.validate()?;
        self.memory.validate()?;
        self.safety.validate()?;
        // A narrow way taken with less clearance than the stop zone's would be refused by the
        // safety layer in the middle of it: the robot would stop there.
        if self.guarded.squeeze_margin_m < self.safety.stop_margin_m {
            return Err(ConfigError::new(
                "avoidance.guarded.squeeze_margin_m",
                format!(
                    "must be at least avoidance.safety.stop_margin_m ({}), got {}",
                    self.safety.stop_margin_m, self.guarded.squeeze_margin_m
                ),
            ));
        }
        Ok(())
    }
}

/// Whether the robot is at risk of collision.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub enum Risk {
    #[default]
    Clear,
    AtRisk,
}

impl Risk {
    /// Eq. (4.4) enters the risk state, Eq. (4.5) leaves it; between d_min and d_free the
    /// previous state holds, so the mode does not chatter at one threshold.
    pub fn update(self, min_distance_m: f64, cfg: &AvoidanceConfig) -> Risk {
        if min_distance_m <= cfg.d_min_m {
            Risk::AtRisk
        } else if min_distance_m >= cfg.d_free_m {
            Risk::Clear
        } else {
            self
        }
    }
}

/// The temporary goal of Eq. (4.7)–(4.11).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TemporaryGoal {
    /// δ_goal^R = (g_x, g_y): the sum of the collision-free sensor vectors, robot frame.
    pub robot_frame: Vector2<f64>,
    /// (x̄, ȳ): the temporary goal in the base frame.
    pub base_frame: Point2<f64>,
    /// ρ̄ of Eq. (4.10), metres.
    pub rho: f64,
    /// ᾱ, the heading error toward (x̄, ȳ), radians in (−π, π].
    pub alpha: f64,
    /// How many sensors read collision-free (d_i ≥ d_free).
    pub free_sensors: usize,
}

/// Eq. (4.6)–(4.11): the temporary goal from the collision-free sensor vectors, or `None` when
/// no sensor is collision-free or their sum cancels out (the caller must then escape some other
/// way).
///
/// Two departures from the handout's literal formulas, both geometric corrections:
/// - Eq. (4.8) sums n homogeneous vectors, whose third component is then n, not the 1 that
///   Eq. (4.7) writes. The sum is a displacement from o_R, so it is taken as [g_x, g_y, 1]
///   (a point at offset g from the robot) before H_R^0 maps it to the base frame.
/// - Eq. (4.11) writes ᾱ = atan2(g_y, g_x) − θ, but (g_x, g_y) is already in the robot frame:
///   subtracting θ counts the heading twice. The heading error toward (x̄, ȳ) is
///   atan2(ȳ − y, x̄ − x) − θ, which equals atan2(g_y, g_x). That is what is computed here.
pub fn temporary_goal(
    distances: &Distances,
    frames: &SensorFrames,
    pose: &Pose,
    cfg: &AvoidanceConfig,
) -> Option<TemporaryGoal> {
    let (sum, free_sensors) = distances
        .iter()
        .enumerate()
        .filter(|&(_, &d)| d >= cfg.d_free_m)
        .fold((Vector2::zeros(), 0), |(sum, n), (i, &d)| {
            (sum + frames.measurement_point(i, d).coords, n + 1)
        });
    // Below a millimetre the direction of the sum is numerical noise.
    if free_sensors == 0 || sum.norm() < 1e-3 {
        return None;
    }
    let base_frame = pose.isometry() * Point2::from(sum);
    let delta = base_frame - pose.position();
    Some(TemporaryGoal {
        robot_frame: sum,
        base_frame,
        rho: delta.norm(),
        alpha: wrap_angle(delta.y.atan2(delta.x) - pose.theta),
        free_sensors,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::frames::h_robot_to_base;
    use nalgebra::Vector3;
    use std::f64::consts::{FRAC_PI_2, PI};

    const R: f64 = 0.1;
    const FAR: f64 = 0.4;

    #[test]
    fn hysteresis_keeps_the_mode_between_d_min_and_d_free() {
        let cfg = AvoidanceConfig::default();
        assert!((cfg.d_free_m - 0.10).abs() < 1e-15);
        let trace = [0.2, 0.09, 0.08, 0.09, 0.0999, 0.10, 0.09];
        let mut risk = Risk::Clear;
        let modes: Vec<_> = trace
            .iter()
            .map(|&d| {
                risk = risk.update(d, &cfg);
                risk
            })
            .collect();
        use Risk::*;
        assert_eq!(modes, [Clear, Clear, AtRisk, AtRisk, AtRisk, Clear, Clear]);
    }

    #[test]
    fn d_free_must_exceed_d_min() {
        let cfg = AvoidanceConfig { d_min_m: 0.1, d_free_m: 0.1, ..Default::default() };
        assert_eq!(cfg.validate().unwrap_err().key, "avoidance.d_free_m");
    }

    #[test]
    fn the_strategy_is_guarded_by_default_and_named_in_lower_case() {
        use serde::de::{IntoDeserializer, value::Error};
        assert_eq!(AvoidanceConfig::default().strategy, Strategy::Guarded);
        let parse =
            |name: &str| -> Result<Strategy, Error> { Strategy::deserialize(name.into_deserializer()) };
        assert_eq!(parse("handout").unwrap(), Strategy::Handout);
        assert_eq!(parse("guarded").unwrap(), Strategy::Guarded);
        assert!(parse("Guarded").is_err());
        assert_eq!(Strategy::Handout.name(), "handout");
    }

    #[test]
    fn every_strategy_round_trips_through_its_wire_value_and_unknown_values_are_none() {
        for strategy in Strategy::ALL {
            assert_eq!(Strategy::from_wire(strategy as u32), Some(strategy));
        }
        assert_eq!((Strategy::Guarded as u32, Strategy::Handout as u32), (0, 1));
        assert_eq!(Strategy::from_wire(2), None);
    }

    #[test]
    fn a_bad_guarded_value_names_its_key() {
        let mut cfg = AvoidanceConfig::default();
        cfg.memory.max_age_s = 0.0;
        assert_eq!(cfg.validate().unwrap_err().key, "avoidance.memory.max_age_s");
        let mut cfg = AvoidanceConfig::default();
        cfg.guarded.max_deflection_rad = 2.0;
        assert_eq!(cfg.validate().unwrap_err().key, "avoidance.guarded.max_deflection_rad");
        let mut cfg = AvoidanceConfig::default();
        cfg.safety.stop_margin_m = cfg.guarded.squeeze_margin_m * 1.5;
        assert_eq!(cfg.validate().unwrap_err().key, "avoidance.guarded.squeeze_margin_m");
        cfg.guarded.squeeze_margin_m = cfg.safety.stop_margin_m;
        assert_eq!(cfg.validate(), Ok(()), "as wide as the stop zone");
    }

    #[test]
    fn only_collision_free_sensors_contribute() {
        // Obstacle at S_4 (30°) 5 cm away, S_3 and S_5 in the hysteresis band: only S_0, S_1,
        // S_2 count. By hand: S_0 → 0.5·(−0.5, −0.866) = (−0.25, −0.4330);
        // S_1 → 0.5·(−0.866, 0.5) = (−0.4330, 0.25); S_2 → (0, 0.5).
        let d = [FAR, FAR, FAR, 0.09, 0.05, 0.09];
        let g =
            temporary_goal(&d, &SensorFrames::new(R), &Pose::default(), &AvoidanceConfig::default()).unwrap();
        assert_eq!(g.free_sensors, 3);
        let s3 = 3f64.sqrt() / 2.0;
        let expected = Vector2::new(-0.25 - 0.5 * s3, -0.5 * s3 + 0.25 + 0.5);
        assert!((g.robot_frame - expected).norm() < 1e-12, "{}", g.robot_frame);
    }

    #[test]
    fn homogeneous_sum_has_third_component_n_and_is_renormalised() {
        let frames = SensorFrames::new(R);
        let d = [FAR, FAR, FAR, 0.05, 0.05, 0.05];
        let literal_sum: Vector3<f64> =
            (0..3).map(|i| frames.to_robot(i) * Vector3::new(FAR, 0.0, 1.0)).sum();
        assert_eq!(literal_sum.z, 3.0, "the sum of n homogeneous points has w = n");
        let pose = Pose::new(0.3, -0.2, 0.5);
        let g = temporary_goal(&d, &frames, &pose, &AvoidanceConfig::default()).unwrap();
        // The corrected form: H_R^0 · [g_x, g_y, 1].
        let corrected = h_robot_to_base(&pose) * Vector3::new(literal_sum.x, literal_sum.y, 1.0);
        assert!((g.base_frame.coords - corrected.xy()).norm() < 1e-12);
        // Taking Eq. (4.7) literally with w = 3 would add the robot's position three times.
        let literal = h_robot_to_base(&pose) * literal_sum;
        assert!((literal.xy() - corrected.xy() - 2.0 * Vector2::new(pose.x, pose.y)).norm() < 1e-12);
        // Eq. (4.10): ρ̄ is the length of the robot-frame sum.
        assert!((g.rho - literal_sum.xy().norm()).abs() < 1e-12);
    }

    #[test]
    fn heading_error_points_at_the_temporary_goal_not_at_the_literal_eq_4_11() {
        // Only S_2 (looking along +y_R) is free; the robot faces θ = 90°. The free direction is
        // +y_R, i.e. the −x_0 direction of the base frame: 90° to the robot's left.
        let d = [0.05, 0.05, FAR, 0.05, 0.05, 0.05];
        let pose = Pose::new(1.0, 1.0, FRAC_PI_2);
        let g = temporary_goal(&d, &SensorFrames::new(R), &pose, &AvoidanceConfig::default()).unwrap();
        assert!((g.base_frame - Point2::new(1.0 - (R + FAR), 1.0)).norm() < 1e-12);
        assert!((g.alpha - FRAC_PI_2).abs() < 1e-12, "turn left by 90° toward the free side");
        let literal = wrap_angle(g.robot_frame.y.atan2(g.robot_frame.x) - pose.theta);
        assert!(literal.abs() < 1e-12, "literal Eq. (4.11) would say straight ahead, into the obstacle");
    }

    #[test]
    fn no_free_sensor_or_a_cancelling_sum_gives_no_goal() {
        let frames = SensorFrames::new(R);
        let cfg = AvoidanceConfig::default();
        assert_eq!(temporary_goal(&[0.05; 6], &frames, &Pose::default(), &cfg), None);
        // S_0 (−120°) and S_3 (60°) look in opposite directions.
        let opposite = [FAR, 0.05, 0.05, FAR, 0.05, 0.05];
        assert_eq!(temporary_goal(&opposite, &frames, &Pose::new(0.0, 0.0, PI), &cfg), None);
    }
}
