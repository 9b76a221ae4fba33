//! The safety layer under the guarded strategy: whatever the strategy asks for, the speed toward
//! every seen or remembered obstacle point is limited by the body's clearance to it, so that the
//! robot stops before its body touches anything it has seen.
//!
//! Beyond the handout (whose speed v = k_ρ·ρ does not depend on obstacles at all), in the spirit
//! of nav2's collision_monitor, with its slow-down and stop zones made continuous: for each point
//! at clearance c from the body (distance to the centre minus the body radius), the closing speed
//! toward it may be at most
//!
//! v_close ≤ k · (c − c_stop),   k = 1 / (4 · (τ + T_L)),
//!
//! and the commanded velocity is scaled down (its direction kept) until every point satisfies
//! it. Points the robot moves away from do not constrain it, so it can always back off.
//!
//! Why that k: with a first-order motor lag τ, holding v_close = k·(c − c_stop) gives the
//! closed loop τ·c̈ + ċ + k·(c − c_stop) = 0, which is critically damped at k = 1/(4τ) and
//! overdamped below: c approaches c_stop without ever crossing it. The latency T_L (one loop
//! period plus the age of the samples) acts like extra lag, so it is added to τ. The slow-down
//! zone is then c < c_stop + v_max/k (about 8 cm at 0.35 m/s with the defaults), the stop zone
//! c ≤ c_stop.
//!
//! Motors whose acceleration is limited (`robot.max_wheel_accel_rad_s2`) also bound the speed by
//! the stopping distance: at the deceleration a the wheels can always deliver,
//! v_close ≤ √(2a·(c − c_stop)), so the robot can stop before the stop zone. Without a limit a
//! is infinite and the lag law alone acts.
//!
//! ```
//! use detour_core::safety::{SafetyConfig, limit};
//! use nalgebra::Vector2;
//! let cfg = SafetyConfig::default();
//! // A point 0.15 m ahead of the centre: 5 cm of clearance for a 10 cm body.
//! let points = [Vector2::new(0.15, 0.0)];
//! let scale = limit(&points, &Vector2::new(0.3, 0.0), 0.10, f64::INFINITY, &cfg);
//! let allowed = cfg.approach_gain_per_s() * (0.05 - cfg.stop_margin_m);
//! assert!((scale * 0.3 - allowed).abs() < 1e-12);
//! // Moving away is never limited.
//! assert_eq!(limit(&points, &Vector2::new(-0.3, 0.0), 0.10, f64::INFINITY, &cfg), 1.0);
//! ```

use nalgebra::Vector2;
use serde::{Deserialize, Serialize};

use crate::config::{ConfigError, require_positive_at_most, require_within};

/// `[avoidance.safety]`: what the safety layer assumes about the robot's reaction.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SafetyConfig {
    /// Time constant τ of the first-order lag from commanded to actual wheel speed, seconds
    /// (default 0.03, the simulator's motors). Measure it on the robot: a step in the command,
    /// the time to 63 % of the new speed.
    pub motor_lag_s: f64,
    /// Latency T_L from a reading to its command taking effect, seconds (default 0.02: one loop
    /// period at 100 Hz plus a sample up to one period old).
    pub latency_s: f64,
    /// Clearance at which the robot must have stopped moving toward a point, metres (default
    /// 0.01): the stop zone.
    pub stop_margin_m: f64,
}

impl Default for SafetyConfig {
    fn default() -> Self {
        Self { motor_lag_s: 0.03, latency_s: 0.02, stop_margin_m: 0.01 }
    }
}

impl SafetyConfig {
    pub fn validate(&self) -> Result<(), ConfigError> {
        require_positive_at_most("avoidance.safety.motor_lag_s", self.motor_lag_s, 1.0)?;
        require_positive_at_most("avoidance.safety.stop_margin_m", self.stop_margin_m, 0.5)?;
        // A second between a reading and its command is far beyond any loop this layer can
        // keep safe (its slow-down zone would reach metres), and bounds every product of it.
        require_within("avoidance.safety.latency_s", self.latency_s, 0.0..=1.0, "s")
    }

    /// k = 1 / (4·(τ + T_L)): closing speed allowed per metre of clearance beyond the stop zone,
    /// 1/s.
    pub fn approach_gain_per_s(&self) -> f64 {
        1.0 / (4.0 * (self.motor_lag_s + self.latency_s))
    }

    /// Clearance beyond which a point cannot limit a speed of `max_speed_m_s`, metres.
    pub fn reach_m(&self, max_speed_m_s: f64) -> f64 {
        self.stop_margin_m + max_speed_m_s / self.approach_gain_per_s()
    }

    /// The closing speed allowed at `clearance_m`, m/s (negative inside the stop zone): the
    /// lag law k·(c − c_stop), and with a finite deceleration `decel_m_s2` at most the speed
    /// that stops within c − c_stop.
    pub fn allowed_closing_m_s(&self, clearance_m: f64, decel_m_s2: f64) -> f64 {
        let beyond = clearance_m - self.stop_margin_m;
        let lag = self.approach_gain_per_s() * beyond;
        if decel_m_s2.is_finite() && beyond > 0.0 { lag.min((2.0 * decel_m_s2 * beyond).sqrt()) } else { lag }
    }
}

/// Scales `velocity` so that its closing speed toward every point of `offsets` (obstacle points
/// relative to the robot's centre) is at most what [`SafetyConfig::allowed_closing_m_s`] allows
/// at its clearance for a body that can decelerate at `decel_m_s2`: returns the factor in
/// [0, 1] to apply to it.
///
/// Most points cannot limit the speed: the robot moves away from them, or they are so far that
/// the whole requested speed toward them would be allowed. Both are told from the dot product
/// and the squared distance, so only the few points that can limit cost a square root and a
/// division.
pub fn limit(
    offsets: &[Vector2<f64>],
    velocity: &Vector2<f64>,
    body_radius_m: f64,
    decel_m_s2: f64,
    cfg: &SafetyConfig,
) -> f64 {
    // Beyond `reach` a point allows at least |v| toward it (by both laws), and its closing
    // speed is at most |v|: it cannot lower the scale. The relative margin is far above any
    // rounding of the comparison, so skipping such a point changes no bit of the result.
    let speed = velocity.norm();
    let stopping_m = if decel_m_s2.is_finite() { speed * speed / (2.0 * decel_m_s2) } else { 0.0 };
    let reach = body_radius_m + cfg.reach_m(speed).max(cfg.stop_margin_m + stopping_m);
    let reach = reach * (1.0 + 1e-9) + 1e-12;
    let reach_squared = reach * reach;
    let mut scale = 1.0f64;
    for q in offsets {
        let toward = velocity.dot(q);
        if toward <= 0.0 {
            continue;
        }
        let r_squared = q.norm_squared();
        if r_squared > reach_squared {
            continue;
        }
        let r = r_squared.sqrt();
        if r <= 0.0 {
            continue;
        }
        let closing = toward / r;
        if closing > 0.0 {
            let allowed = cfg.allowed_closing_m_s(r - body_radius_m, decel_m_s2);
            scale = scale.min((allowed / closing).max(0.0));
        }
    }
    scale
}

/// Inside the stop zone the allowed closing speed is negative, and where the surface lies in
/// the beam's cone is known only to within `beam_half_angle_rad`: for the points of `offsets`
/// closer than `stop_margin_m` to the body, `velocity` (already scaled by [`limit`]) is kept
/// only if it moves away from every one of them, whichever way in its cone the surface lies, and
/// each adds a speed away from it of k·(c_stop − c). A robot never stays pressed against, or
/// slides along, what touches it: a person who walks into it finds it giving way (a contact it
/// did not cause), and a point a pose jump put inside the body pushes it back out.
pub fn back_off(
    offsets: &[Vector2<f64>],
    velocity: &Vector2<f64>,
    body_radius_m: f64,
    beam_half_angle_rad: f64,
    cfg: &SafetyConfig,
) -> Vector2<f64> {
    let inside = body_radius_m + cfg.stop_margin_m;
    let inside_squared = inside * inside;
    let (mut away, mut kept) = (Vector2::zeros(), true);
    let clearly_away = -velocity.norm() * beam_half_angle_rad.sin();
    for q in offsets.iter().filter(|q| q.norm_squared() < inside_squared) {
        let r = q.norm();
        if r <= 0.0 {
            continue;
        }
        let toward = q / r;
        kept &= velocity.dot(&toward) <= clearly_away;
        away -= toward * cfg.allowed_closing_m_s(r - body_radius_m, f64::INFINITY).abs();
    }
    if kept { velocity + away } else { away }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_default_gain_is_critically_damped_for_the_lag_plus_latency() {
        let cfg = SafetyConfig::default();
        assert!((cfg.approach_gain_per_s() - 5.0).abs() < 1e-12);
        assert!((cfg.reach_m(0.35) - (0.01 + 0.07)).abs() < 1e-12);
    }

    #[test]
    fn inside_the_stop_zone_nothing_moves_toward_the_point() {
        let cfg = SafetyConfig::default();
        let points = [Vector2::new(0.105, 0.0)];
        assert_eq!(limit(&points, &Vector2::new(0.2, 0.05), 0.1, f64::INFINITY, &cfg), 0.0);
        // Sliding past it, perpendicular to the point, is allowed.
        assert_eq!(limit(&points, &Vector2::new(0.0, 0.2), 0.1, f64::INFINITY, &cfg), 1.0);
    }

    #[test]
    fn far_points_do_not_slow_the_robot() {
        let cfg = SafetyConfig::default();
        let at = |r: f64| limit(&[Vector2::new(r, 0.0)], &Vector2::new(0.3, 0.0), 0.1, f64::INFINITY, &cfg);
        assert_eq!(at(0.1 + cfg.reach_m(0.3) + 1e-6), 1.0);
        assert!(at(0.1 + cfg.reach_m(0.3) - 1e-6) < 1.0, "just inside the slow-down zone");
        assert_eq!(limit(&[], &Vector2::new(0.3, 0.0), 0.1, f64::INFINITY, &cfg), 1.0);
    }

    #[test]
    fn a_limited_deceleration_bounds_the_speed_by_the_stopping_distance() {
        let cfg = SafetyConfig::default();
        let at =
            |r: f64, decel: f64| limit(&[Vector2::new(r, 0.0)], &Vector2::new(0.3, 0.0), 0.1, decel, &cfg);
        // 10 cm of clearance: the lag law allows 0.45 m/s, 0.3 m/s² stops from √(2·0.3·0.09).
        let stopping = (2.0 * 0.3 * 0.09f64).sqrt();
        assert!((at(0.2, 0.3) * 0.3 - stopping).abs() < 1e-12);
        assert_eq!(at(0.2, 100.0), 1.0, "a strong motor leaves the lag law");
        // Beyond the stopping distance of the speed asked, no point slows the robot.
        let beyond = 0.1 + cfg.stop_margin_m + 0.3 * 0.3 / (2.0 * 0.2);
        assert_eq!(at(beyond + 1e-6, 0.2), 1.0);
        assert!(at(beyond - 1e-6, 0.2) < 1.0);
    }

    #[test]
    fn inside_the_stop_zone_the_robot_only_moves_away() {
        let cfg = SafetyConfig::default();
        let k = cfg.approach_gain_per_s();
        let half = 10f64.to_radians();
        let at = |q: Vector2<f64>, v: Vector2<f64>| back_off(&[q], &v, 0.1, half, &cfg);
        let touching = Vector2::new(0.1, 0.0);
        let back = Vector2::new(-k * cfg.stop_margin_m, 0.0);
        // Standing still, or sliding past it: away at k·c_stop, and no more sliding.
        assert!((at(touching, Vector2::zeros()) - back).norm() < 1e-12);
        assert!((at(touching, Vector2::new(0.0, 0.2)) - back).norm() < 1e-12);
        // Moving away beyond the cone's doubt: kept, and faster.
        let away = Vector2::new(-0.3, 0.1);
        assert!((at(touching, away) - (away + back)).norm() < 1e-12);
        // Beyond the stop zone: unchanged.
        let ahead = Vector2::new(0.2, 0.0);
        assert_eq!(at(Vector2::new(0.1 + cfg.stop_margin_m + 1e-9, 0.0), ahead), ahead);
    }

    #[test]
    fn each_bad_value_names_its_key() {
        let key = |cfg: SafetyConfig| cfg.validate().unwrap_err().key;
        assert_eq!(
            key(SafetyConfig { motor_lag_s: 0.0, ..Default::default() }),
            "avoidance.safety.motor_lag_s"
        );
        for latency_s in [f64::NAN, -0.01, 1.5, 1e300] {
            assert_eq!(key(SafetyConfig { latency_s, ..Default::default() }), "avoidance.safety.latency_s");
        }
        for latency_s in [0.0, 1.0] {
            assert_eq!(SafetyConfig { latency_s, ..Default::default() }.validate(), Ok(()));
        }
        assert_eq!(
            key(SafetyConfig { stop_margin_m: -0.01, ..Default::default() }),
            "avoidance.safety.stop_margin_m"
        );
    }
}
