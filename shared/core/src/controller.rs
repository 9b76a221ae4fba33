//! Step 2 of the handout: the exponentially stabilising controller of Eq. (4.12)–(4.13) on the
//! polar errors of Eq. (4.1)–(4.3).
//!
//! ```
//! use detour_core::controller::{Direction, Gains, PolarError};
//! use detour_core::frames::Pose;
//! use nalgebra::Point2;
//! let gains = Gains::default();
//! gains.validate().unwrap();
//! let e = PolarError::toward(&Pose::default(), &Point2::new(0.7, 1.0));
//! let (v, omega) = gains.control(&e, Direction::Forward);
//! assert!((v - 1.0 * (0.7f64.hypot(1.0))).abs() < 1e-12); // Eq. (4.12): v = k_ρ·ρ
//! assert!(omega > 0.0);                                  // the goal is to the left
//! ```

use std::f64::consts::{FRAC_2_PI, FRAC_PI_2, PI};

use nalgebra::Point2;
use serde::{Deserialize, Serialize};

use crate::config::ConfigError;
use crate::frames::{Pose, wrap_angle};

/// The largest gain magnitude accepted, 1/s. A gain of 1000 already closes a whole error in
/// a millisecond, faster than any wheel responds and than the loop can run at 2 kHz
/// (k·T = 0.5); larger gains only saturate the wheels, and 1e300 overflows ρ·k to infinity.
pub const GAIN_LIMIT: f64 = 1e3;

/// The gains of Eq. (4.12)–(4.13).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Gains {
    /// k_ρ > 0 (default 1.0, Demo 4.1).
    pub k_rho: f64,
    /// k_α > (2/π)·k_ρ − (5/3)·k_β (default 3.0; with the demo's k_ρ and k_β the bound is
    /// 2.303, and 3.0 keeps a margin while turning briskly).
    pub k_alpha: f64,
    /// k_β < 0 (default −1.0, Demo 4.1).
    pub k_beta: f64,
}

impl Default for Gains {
    fn default() -> Self {
        Self { k_rho: 1.0, k_alpha: 3.0, k_beta: -1.0 }
    }
}

impl Gains {
    /// The stability conditions under Eq. (4.13), and |k| ≤ [`GAIN_LIMIT`].
    pub fn validate(&self) -> Result<(), ConfigError> {
        let gains = [("k_rho", self.k_rho), ("k_alpha", self.k_alpha), ("k_beta", self.k_beta)];
        if let Some((key, value)) = gains.into_iter().find(|(_, v)| !(-GAIN_LIMIT..=GAIN_LIMIT).contains(v)) {
            return Err(ConfigError::new(
                format!("controller.{key}"),
                format!("must be a number within ±{GAIN_LIMIT}, got {value}"),
            ));
        }
        if self.k_rho <= 0.0 {
            return Err(ConfigError::new(
                "controller.k_rho",
                format!("the stability condition k_rho > 0 fails: k_rho = {}", self.k_rho),
            ));
        }
        if self.k_beta >= 0.0 {
            return Err(ConfigError::new(
                "controller.k_beta",
                format!("the stability condition k_beta < 0 fails: k_beta = {}", self.k_beta),
            ));
        }
        let bound = self.alpha_bound();
        if self.k_alpha <= bound {
            return Err(ConfigError::new(
                "controller.k_alpha",
                format!(
                    "the stability condition k_alpha > (2/pi)*k_rho - (5/3)*k_beta fails: k_alpha = {} but must exceed {bound:.4}",
                    self.k_alpha
                ),
            ));
        }
        Ok(())
    }

    /// (2/π)·k_ρ − (5/3)·k_β, the lower bound on k_α.
    pub fn alpha_bound(&self) -> f64 {
        FRAC_2_PI * self.k_rho - 5.0 / 3.0 * self.k_beta
    }

    /// Eq. (4.12) and (4.13): (v, ω). `error` is the forward error; in reverse it is shifted by
    /// π here ([`PolarError::for_direction`]) and v is negated.
    pub fn control(&self, error: &PolarError, direction: Direction) -> (f64, f64) {
        let e = error.for_direction(direction);
        let v = self.k_rho * e.rho * direction.sign();
        let omega = self.k_alpha * e.alpha + self.k_beta * e.beta;
        (v, omega)
    }
}

/// Gains and goal tolerance: the `[controller]` section.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ControllerConfig {
    /// k_ρ of Eq. (4.12); must be > 0 (default 1.0, Demo 4.1).
    pub k_rho: f64,
    /// k_α of Eq. (4.13); must exceed (2/π)·k_ρ − (5/3)·k_β (default 3.0).
    pub k_alpha: f64,
    /// k_β of Eq. (4.13); must be < 0 (default −1.0, Demo 4.1).
    pub k_beta: f64,
    /// The goal counts as reached, and the robot stops, at ρ ≤ this, metres (default 0.002,
    /// five times inside Demo 4.1's ±1 cm).
    pub goal_tolerance_m: f64,
    /// A reached goal is pursued again only once ρ exceeds this, metres (default 0.005).
    pub goal_release_m: f64,
}

impl Default for ControllerConfig {
    fn default() -> Self {
        let Gains { k_rho, k_alpha, k_beta } = Gains::default();
        Self { k_rho, k_alpha, k_beta, goal_tolerance_m: 0.002, goal_release_m: 0.005 }
    }
}

impl ControllerConfig {
    pub fn gains(&self) -> Gains {
        Gains { k_rho: self.k_rho, k_alpha: self.k_alpha, k_beta: self.k_beta }
    }

    pub fn validate(&self) -> Result<(), ConfigError> {
        self.gains().validate()?;
        crate::config::require_positive_at_most("controller.goal_tolerance_m", self.goal_tolerance_m, 1.0)?;
        if !(self.goal_release_m > self.goal_tolerance_m && self.goal_release_m <= 10.0) {
            return Err(ConfigError::new(
                "controller.goal_release_m",
                format!(
                    "must be larger than controller.goal_tolerance_m ({}) so a reached goal stays reached, and at most 10 m",
                    self.goal_tolerance_m
                ),
            ));
        }
        Ok(())
    }
}

/// The polar errors ρ, α, β toward a target.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PolarError {
    /// ρ, Eq. (4.1) (or ρ̄, Eq. 4.10), metres.
    pub rho: f64,
    /// α, Eq. (4.2) (or ᾱ), radians in (−π, π].
    pub alpha: f64,
    /// β = −θ − α, Eq. (4.3), radians in (−π, π].
    pub beta: f64,
}

impl PolarError {
    /// Eq. (4.1)–(4.3) toward `target` (base frame).
    pub fn toward(pose: &Pose, target: &Point2<f64>) -> Self {
        let delta = target - pose.position();
        Self::from_rho_alpha(delta.norm(), wrap_angle(delta.y.atan2(delta.x) - pose.theta), pose.theta)
    }

    /// Completes (ρ, α) with β = −θ − α (Eq. 4.3).
    pub fn from_rho_alpha(rho: f64, alpha: f64, theta: f64) -> Self {
        Self { rho, alpha, beta: wrap_angle(-theta - alpha) }
    }

    /// The errors as seen by a robot driving in `direction`. In reverse the robot's effective
    /// heading is θ + π, so α becomes α − π, while β = −(θ + π) − (α − π) is unchanged.
    pub fn for_direction(&self, direction: Direction) -> Self {
        match direction {
            Direction::Forward => *self,
            Direction::Reverse => Self { alpha: wrap_angle(self.alpha - PI), ..*self },
        }
    }
}

/// Which way the robot drives toward its target.
///
/// The controller is exponentially stable for α ∈ (−π/2, π/2]; a target behind the robot is
/// reached by driving backwards (v = −k_ρ·ρ, α measured from the rear), as in Siegwart and
/// Nourbakhsh's treatment of this control law.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub enum Direction {
    #[default]
    Forward,
    Reverse,
}

/// How far past ±π/2 the heading error must go before the driving direction flips, radians.
/// Without the margin a target abeam the robot would flip the sign of ω every cycle.
pub const DIRECTION_HYSTERESIS_RAD: f64 = 0.25;

impl Direction {
    pub fn sign(self) -> f64 {
        match self {
            Direction::Forward => 1.0,
            Direction::Reverse => -1.0,
        }
    }

    /// Keeps the direction unless the target has moved well behind the current travel direction.
    pub fn update(self, error: &PolarError) -> Direction {
        let behind = error.for_direction(self).alpha.abs() > FRAC_PI_2 + DIRECTION_HYSTERESIS_RAD;
        match (self, behind) {
            (Direction::Forward, true) => Direction::Reverse,
            (Direction::Reverse, true) => Direction::Forward,
            (current, false) => current,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::f64::consts::FRAC_PI_4;

    #[test]
    fn demo_gains_need_k_alpha_above_2_303() {
        let demo = Gains { k_rho: 1.0, k_beta: -1.0, k_alpha: 2.3 };
        // (2/π)·1 + (5/3)·1 = 0.63662 + 1.66667 = 2.30329.
        assert!((demo.alpha_bound() - 2.303_29).abs() < 1e-5);
        assert_eq!(demo.validate().unwrap_err().key, "controller.k_alpha");
        assert!(Gains { k_alpha: 2.31, ..demo }.validate().is_ok());
        assert!(Gains::default().validate().is_ok());
    }

    #[test]
    fn each_violated_condition_is_named() {
        let key = |g: Gains| g.validate().unwrap_err().key;
        assert_eq!(key(Gains { k_rho: 0.0, ..Default::default() }), "controller.k_rho");
        assert_eq!(key(Gains { k_beta: 0.0, ..Default::default() }), "controller.k_beta");
        assert_eq!(key(Gains { k_alpha: f64::NAN, ..Default::default() }), "controller.k_alpha");
        let msg = Gains { k_rho: -1.0, ..Default::default() }.validate().unwrap_err().reason;
        assert!(msg.contains("k_rho > 0"), "{msg}");
    }

    #[test]
    fn polar_errors_match_a_hand_computation() {
        // Robot at (1, 1) facing 45°, goal at (1, 2): ρ = 1, α = 90° − 45° = 45°,
        // β = −45° − 45° = −90°.
        let e = PolarError::toward(&Pose::new(1.0, 1.0, FRAC_PI_4), &Point2::new(1.0, 2.0));
        assert!((e.rho - 1.0).abs() < 1e-12);
        assert!((e.alpha - FRAC_PI_4).abs() < 1e-12);
        assert!((e.beta + FRAC_PI_2).abs() < 1e-12);
        // Eq. (4.12)–(4.13) with k = (1, 3, −1): v = 1, ω = 3·π/4 − 1·(−π/2) = 5π/4.
        let (v, w) = Gains::default().control(&e, Direction::Forward);
        assert!((v - 1.0).abs() < 1e-12 && (w - 5.0 * FRAC_PI_4).abs() < 1e-12);
    }

    #[test]
    fn angles_wrap_across_the_branch_cut() {
        // Goal straight behind-left at 170° while facing −170°: α = 340° ≡ −20°.
        let pose = Pose::new(0.0, 0.0, (-170f64).to_radians());
        let target = Point2::new((170f64).to_radians().cos(), (170f64).to_radians().sin());
        let e = PolarError::toward(&pose, &target);
        assert!((e.alpha - (-20f64).to_radians()).abs() < 1e-12);
    }

    #[test]
    fn a_goal_behind_the_robot_is_approached_in_reverse() {
        let e = PolarError::toward(&Pose::default(), &Point2::new(-1.0, 0.1));
        let direction = Direction::Forward.update(&e);
        assert_eq!(direction, Direction::Reverse);
        let (v, _) = Gains::default().control(&e, direction);
        assert!(v < 0.0);
        // In reverse the same target is nearly dead ahead of the rear: small α.
        assert!(e.for_direction(direction).alpha.abs() < 0.2);
        // Abeam, within the hysteresis band, the direction holds either way.
        let abeam = PolarError::toward(&Pose::default(), &Point2::new(-0.1, 1.0));
        assert_eq!(Direction::Forward.update(&abeam), Direction::Forward);
        assert_eq!(Direction::Reverse.update(&abeam), Direction::Reverse);
    }

    #[test]
    fn release_must_exceed_tolerance() {
        let cfg = ControllerConfig { goal_tolerance_m: 0.01, goal_release_m: 0.005, ..Default::default() };
        assert_eq!(cfg.validate().unwrap_err().key, "controller.goal_release_m");
    }
}
