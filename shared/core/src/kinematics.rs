//! 3WD omnidirectional kinematics (the handout's Eq. (2.1)): wheel angular velocities from the
//! posture rate ṗ = [ẋ, ẏ, θ̇]^T in the base frame, and back.
//!
//! Wheel i sits at angle a_i around the robot centre, at distance L, and rolls along the
//! tangent (−sin a_i, cos a_i) of that circle. Its rim speed r·φ̇_i is the robot's velocity
//! projected on that tangent plus L·θ̇:
//!
//! φ̇_i = (1/r)·[−sin(θ + a_i)·ẋ + cos(θ + a_i)·ẏ + L·θ̇]
//!
//! ```
//! use detour_core::kinematics::{Kinematics, RobotGeometry};
//! use nalgebra::Vector3;
//! let k = Kinematics::new(RobotGeometry::default()).unwrap();
//! let pdot = Vector3::new(0.1, -0.05, 0.3);
//! let back = k.forward(&k.inverse(&pdot, 0.4), 0.4);
//! assert!((back - pdot).norm() < 1e-12);
//! ```

use std::f64::consts::{FRAC_PI_3, PI};

use nalgebra::{Matrix3, Rotation2, Vector2, Vector3};
use serde::{Deserialize, Serialize};

use crate::config::{ConfigError, require_positive_at_most, require_within};

/// Angular velocities of the three wheels, rad/s (positive: counter-clockwise seen from the
/// wheel's outside, which drives the robot counter-clockwise about its centre).
pub type WheelSpeeds = [f64; 3];

/// The robot's geometry and actuator limit. Defaults describe a small lab robot: 48 mm omni
/// wheels on a 9 cm radius, a 10 cm sensor ring, wheels at 60°, 180° and 300°.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RobotGeometry {
    /// Wheel radius r, metres (default 0.024).
    pub wheel_radius_m: f64,
    /// Distance L from the robot centre to each wheel's contact point, metres (default 0.09).
    pub wheel_distance_m: f64,
    /// Angles a_i of the wheels around the centre from x_R, radians (default [π/3, π, 5π/3]).
    pub wheel_angles_rad: [f64; 3],
    /// Largest wheel angular velocity the motors deliver, rad/s (default 15).
    pub max_wheel_speed_rad_s: f64,
    /// Radius R of the ring the IR sensors sit on (Table 4.1), metres (default 0.10).
    pub sensor_ring_radius_m: f64,
    /// Radius of the robot's body for collision checks, metres (default 0.10).
    pub body_radius_m: f64,
    /// Largest change of a wheel's angular velocity the motors deliver, rad/s² (default: none,
    /// the handout's model). With it, the guarded strategy never commands a faster change, and
    /// its safety layer stops within the distance this deceleration needs.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub max_wheel_accel_rad_s2: Option<f64>,
}

impl Default for RobotGeometry {
    fn default() -> Self {
        Self {
            wheel_radius_m: 0.024,
            wheel_distance_m: 0.09,
            wheel_angles_rad: [FRAC_PI_3, PI, 5.0 * FRAC_PI_3],
            max_wheel_speed_rad_s: 15.0,
            sensor_ring_radius_m: 0.10,
            body_radius_m: 0.10,
            max_wheel_accel_rad_s2: None,
        }
    }
}

/// Validated kinematics: the robot-frame wheel matrix and its inverse, computed once.
#[derive(Debug, Clone, PartialEq)]
pub struct Kinematics {
    geometry: RobotGeometry,
    /// Rows (−sin a_i, cos a_i, L) / r: wheel speeds from the robot-frame velocity.
    wheel_from_robot: Matrix3<f64>,
    robot_from_wheel: Matrix3<f64>,
}

impl Kinematics {
    pub fn new(geometry: RobotGeometry) -> Result<Self, ConfigError> {
        require_positive_at_most("robot.wheel_radius_m", geometry.wheel_radius_m, 1.0)?;
        require_positive_at_most("robot.wheel_distance_m", geometry.wheel_distance_m, 10.0)?;
        require_positive_at_most("robot.max_wheel_speed_rad_s", geometry.max_wheel_speed_rad_s, 1e4)?;
        require_positive_at_most("robot.sensor_ring_radius_m", geometry.sensor_ring_radius_m, 10.0)?;
        require_positive_at_most("robot.body_radius_m", geometry.body_radius_m, 10.0)?;
        if let Some(accel) = geometry.max_wheel_accel_rad_s2 {
            require_positive_at_most("robot.max_wheel_accel_rad_s2", accel, 1e5)?;
        }
        for angle in geometry.wheel_angles_rad {
            require_within("robot.wheel_angles_rad", angle, -2.0 * PI..=2.0 * PI, "rad")?;
        }
        let (r, l) = (geometry.wheel_radius_m, geometry.wheel_distance_m);
        let rows = geometry.wheel_angles_rad.map(|a| Vector3::new(-a.sin(), a.cos(), l) / r);
        let wheel_from_robot = Matrix3::from_rows(&rows.map(|v| v.transpose()));
        let robot_from_wheel = wheel_from_robot
            .try_inverse()
            .filter(|m| m.iter().all(|x| x.is_finite()) && wheel_from_robot.determinant().abs() > 1e-9)
            .ok_or_else(|| {
                ConfigError::new(
                    "robot.wheel_angles_rad",
                    "the three wheel angles must be distinct so the robot can move in every direction",
                )
            })?;
        Ok(Self { geometry, wheel_from_robot, robot_from_wheel })
    }

    pub fn geometry(&self) -> &RobotGeometry {
        &self.geometry
    }

    /// Inverse kinematics: wheel angular velocities that realise ṗ (base frame) at heading θ.
    pub fn inverse(&self, pdot: &Vector3<f64>, theta: f64) -> WheelSpeeds {
        let v_robot = Rotation2::new(-theta) * Vector2::new(pdot.x, pdot.y);
        let phi = self.wheel_from_robot * Vector3::new(v_robot.x, v_robot.y, pdot.z);
        [phi.x, phi.y, phi.z]
    }

    /// Wheel speeds for the handout's ṗ = [v cos θ, v sin θ, ω]^T. In the robot frame that
    /// rate is (v, 0, ω) whatever θ, so this is `inverse(unicycle_rate(v, ω, θ), θ)` without
    /// the rotation there and back.
    pub fn unicycle_wheels(&self, v: f64, omega: f64) -> WheelSpeeds {
        self.robot_wheels(v, 0.0, omega)
    }

    /// Wheel speeds for a robot-frame velocity (v_x, v_y) and turn rate ω: the platform is
    /// omnidirectional, it may translate in any direction while it turns.
    pub fn robot_wheels(&self, vx: f64, vy: f64, omega: f64) -> WheelSpeeds {
        let phi = self.wheel_from_robot * Vector3::new(vx, vy, omega);
        [phi.x, phi.y, phi.z]
    }

    /// Forward kinematics: the posture rate ṗ (base frame) that wheel speeds produce at θ.
    pub fn forward(&self, wheels: &WheelSpeeds, theta: f64) -> Vector3<f64> {
        let robot = self.robot_from_wheel * Vector3::from(*wheels);
        let v_base = Rotation2::new(theta) * Vector2::new(robot.x, robot.y);
        Vector3::new(v_base.x, v_base.y, robot.z)
    }

    /// `wheels`, moved from the `previous` command by at most `max_wheel_accel_rad_s2`·`dt` on
    /// any wheel: the change is scaled by one factor, so the wheels still head for `wheels`
    /// together. Unchanged without an acceleration limit.
    pub fn limit_acceleration(&self, wheels: WheelSpeeds, previous: &WheelSpeeds, dt: f64) -> WheelSpeeds {
        let Some(accel) = self.geometry.max_wheel_accel_rad_s2 else { return wheels };
        let change: WheelSpeeds = std::array::from_fn(|i| wheels[i] - previous[i]);
        let peak = change.iter().fold(0.0f64, |m, c| m.max(c.abs()));
        let allowed = accel * dt;
        if peak > allowed {
            std::array::from_fn(|i| previous[i] + change[i] * (allowed / peak))
        } else {
            wheels
        }
    }

    /// A deceleration of the body's translation the wheels can always deliver, m/s²:
    /// `max_wheel_accel_rad_s2`·r, for no wheel turns faster than |v|/r at speed |v|
    /// (its row of the wheel matrix, (−sin a_i, cos a_i)/r, has norm 1/r). Infinite without a
    /// limit.
    pub fn sure_deceleration_m_s2(&self) -> f64 {
        self.geometry.max_wheel_accel_rad_s2.map_or(f64::INFINITY, |a| a * self.geometry.wheel_radius_m)
    }

    /// Scales all three wheels by one factor so none exceeds the limit: the direction of motion
    /// and the ratio of translation to rotation are kept, only the speed drops.
    ///
    /// Wheels that are not all finite have no direction to keep (and ∞ · (limit/∞) would be
    /// NaN): they give a zero command. The result never exceeds the limit, rounding included.
    pub fn saturate(&self, wheels: WheelSpeeds) -> WheelSpeeds {
        if !wheels.iter().all(|w| w.is_finite()) {
            return [0.0; 3];
        }
        let peak = wheels.iter().fold(0.0f64, |m, w| m.max(w.abs()));
        let limit = self.geometry.max_wheel_speed_rad_s;
        if peak > limit { wheels.map(|w| (w * (limit / peak)).clamp(-limit, limit)) } else { wheels }
    }
}

/// The posture rate of the handout's step 2: ṗ = [v·cos θ, v·sin θ, ω]^T.
pub fn unicycle_rate(v: f64, omega: f64, theta: f64) -> Vector3<f64> {
    Vector3::new(v * theta.cos(), v * theta.sin(), omega)
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    fn kinematics() -> Kinematics {
        Kinematics::new(RobotGeometry::default()).unwrap()
    }

    #[test]
    fn an_acceleration_limit_caps_every_wheels_change_and_keeps_its_direction() {
        let limited =
            Kinematics::new(RobotGeometry { max_wheel_accel_rad_s2: Some(50.0), ..Default::default() })
                .unwrap();
        let previous = [1.0, -2.0, 0.5];
        // Wanted changes of +4, −2, −1 rad/s; 50 rad/s² over 10 ms allows 0.5 on any wheel.
        let wheels = limited.limit_acceleration([5.0, -4.0, -0.5], &previous, 0.01);
        let expected = [1.5, -2.25, 0.375];
        for (w, e) in wheels.iter().zip(expected) {
            assert!((w - e).abs() < 1e-12, "{wheels:?}");
        }
        assert_eq!(limited.limit_acceleration([1.2, -2.1, 0.5], &previous, 0.01), [1.2, -2.1, 0.5]);
        assert_eq!(kinematics().limit_acceleration([5.0, -4.0, -0.5], &previous, 0.01), [5.0, -4.0, -0.5]);
        assert!((limited.sure_deceleration_m_s2() - 50.0 * 0.024).abs() < 1e-12);
        assert_eq!(kinematics().sure_deceleration_m_s2(), f64::INFINITY);
    }

    #[test]
    fn a_bad_acceleration_limit_names_its_key() {
        for accel in [0.0, -1.0, f64::NAN, f64::INFINITY, 1e6] {
            let geometry = RobotGeometry { max_wheel_accel_rad_s2: Some(accel), ..Default::default() };
            assert_eq!(Kinematics::new(geometry).unwrap_err().key, "robot.max_wheel_accel_rad_s2");
        }
    }

    #[test]
    fn pure_rotation_turns_every_wheel_equally() {
        // θ̇ = 1 rad/s: each rim moves at L·θ̇, so φ̇_i = L/r = 0.09/0.024 = 3.75 rad/s.
        let w = kinematics().inverse(&Vector3::new(0.0, 0.0, 1.0), 0.7);
        for wi in w {
            assert!((wi - 3.75).abs() < 1e-12, "{w:?}");
        }
    }

    #[test]
    fn forward_motion_matches_a_hand_computation() {
        // v = 0.1 m/s along x_R at θ = 0: φ̇_i = −sin(a_i)·0.1/0.024.
        // a = 60°: −0.866·4.1667 = −3.6084; a = 180°: 0; a = 300°: +3.6084.
        let w = kinematics().inverse(&Vector3::new(0.1, 0.0, 0.0), 0.0);
        let expected = [-3.608_439_182_435_161, 0.0, 3.608_439_182_435_161];
        for (wi, ei) in w.iter().zip(expected) {
            assert!((wi - ei).abs() < 1e-9, "{w:?}");
        }
        // The same world velocity seen at θ = 90° is a sideways motion in the robot frame.
        let w = kinematics().inverse(&Vector3::new(0.0, 0.1, 0.0), std::f64::consts::FRAC_PI_2);
        for (wi, ei) in w.iter().zip(expected) {
            assert!((wi - ei).abs() < 1e-9, "{w:?}");
        }
    }

    #[test]
    fn coincident_wheels_are_a_configuration_error() {
        let geometry = RobotGeometry { wheel_angles_rad: [0.0, 0.0, PI], ..Default::default() };
        let err = Kinematics::new(geometry).unwrap_err();
        assert_eq!(err.key, "robot.wheel_angles_rad");
    }

    #[test]
    fn saturation_keeps_the_direction_of_motion() {
        let k = kinematics();
        let pdot = Vector3::new(1.0, 0.5, 2.0);
        let w = k.saturate(k.inverse(&pdot, 0.3));
        let peak = w.iter().fold(0.0f64, |m, x| m.max(x.abs()));
        assert!((peak - 15.0).abs() < 1e-12);
        let realised = k.forward(&w, 0.3);
        let scale = realised.x / pdot.x;
        assert!(scale > 0.0 && scale < 1.0);
        assert!((realised - pdot * scale).norm() < 1e-12);
    }

    #[test]
    fn saturating_infinite_or_nan_wheels_gives_a_zero_command() {
        let k = kinematics();
        for wheels in [[f64::INFINITY, 1.0, -1.0], [f64::NAN, 0.0, 0.0], [f64::MAX, f64::NEG_INFINITY, 0.0]] {
            assert_eq!(k.saturate(wheels), [0.0; 3], "{wheels:?}");
        }
    }

    proptest! {
        #[test]
        fn saturation_is_finite_and_within_the_limit_for_any_wheels(w in prop::array::uniform3(any::<f64>())) {
            let k = kinematics();
            let out = k.saturate(w);
            prop_assert!(out.iter().all(|x| x.is_finite() && x.abs() <= 15.0), "{:?} -> {:?}", w, out);
        }

        #[test]
        fn forward_undoes_inverse(x in -2.0..2.0f64, y in -2.0..2.0f64, w in -5.0..5.0f64, t in -7.0..7.0f64) {
            let k = kinematics();
            let pdot = Vector3::new(x, y, w);
            prop_assert!((k.forward(&k.inverse(&pdot, t), t) - pdot).norm() < 1e-9);
        }

        #[test]
        fn unicycle_wheels_equal_the_inverse_kinematics_of_the_unicycle_rate(v in -2.0..2.0f64, w in -5.0..5.0f64, t in -7.0..7.0f64) {
            let k = kinematics();
            let direct = k.unicycle_wheels(v, w);
            let via_base = k.inverse(&unicycle_rate(v, w, t), t);
            prop_assert!(direct.iter().zip(via_base).all(|(a, b)| (a - b).abs() < 1e-9));
        }

        #[test]
        fn robot_wheels_equal_the_inverse_kinematics_of_the_rotated_velocity(vx in -2.0..2.0f64, vy in -2.0..2.0f64, w in -5.0..5.0f64, t in -7.0..7.0f64) {
            let k = kinematics();
            let base = Rotation2::new(t) * Vector2::new(vx, vy);
            let via_base = k.inverse(&Vector3::new(base.x, base.y, w), t);
            prop_assert!(k.robot_wheels(vx, vy, w).iter().zip(via_base).all(|(a, b)| (a - b).abs() < 1e-9));
        }
        #[test]
        fn inverse_undoes_forward(a in -20.0..20.0f64, b in -20.0..20.0f64, c in -20.0..20.0f64, t in -7.0..7.0f64) {
            let k = kinematics();
            let wheels = [a, b, c];
            let back = k.inverse(&k.forward(&wheels, t), t);
            prop_assert!(back.iter().zip(wheels).all(|(p, q)| (p - q).abs() < 1e-9));
        }
    }
}
