//! Planar frames: the H-matrix of Eq. (4.14), the robot pose H_R^0 of Eq. (4.9) and the six
//! constant sensor frames H_{S_i}^R of Table 4.1.
//!
//! ```
//! use detour_core::frames::{h_matrix, Pose, SensorFrames};
//! use nalgebra::Vector3;
//! let h = h_matrix(Vector3::new(1.0, 2.0, 0.0));
//! assert_eq!(h * Vector3::new(0.0, 0.0, 1.0), Vector3::new(1.0, 2.0, 1.0));
//! let frames = SensorFrames::new(0.1);
//! assert!((frames.origin(2).y - 0.1).abs() < 1e-12); // S_2 sits at (0, R)
//! # let _ = Pose::default();
//! ```

use std::f64::consts::{FRAC_PI_2, FRAC_PI_3, FRAC_PI_6, PI};

use nalgebra::{Isometry2, Matrix3, Point2, Vector2, Vector3};
use serde::{Deserialize, Serialize};

/// Number of IR sensors S_0 … S_5 on the robot's sensor ring.
pub const SENSOR_COUNT: usize = 6;

/// θ_{S_i}: the angle from x_R to x_{S_i} (Table 4.1), radians.
pub const SENSOR_ANGLES_RAD: [f64; SENSOR_COUNT] =
    [-2.0 * FRAC_PI_3, 5.0 * FRAC_PI_6, FRAC_PI_2, FRAC_PI_3, FRAC_PI_6, -FRAC_PI_6];

/// The robot's posture p = [x, y, θ]^T: position of o_R in the base frame F^0 (metres) and the
/// angle from x_0 to x_R (radians).
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct Pose {
    pub x: f64,
    pub y: f64,
    pub theta: f64,
}

impl Pose {
    pub const fn new(x: f64, y: f64, theta: f64) -> Self {
        Self { x, y, theta }
    }

    pub fn position(&self) -> Point2<f64> {
        Point2::new(self.x, self.y)
    }

    pub fn is_finite(&self) -> bool {
        self.x.is_finite() && self.y.is_finite() && self.theta.is_finite()
    }

    /// The same pose as a nalgebra rigid transform (robot frame → base frame).
    pub fn isometry(&self) -> Isometry2<f64> {
        Isometry2::new(Vector2::new(self.x, self.y), self.theta)
    }
}

/// Eq. (4.14): the homogeneous transform of a planar motion q = [Δx, Δy, Δθ]^T.
pub fn h_matrix(q: Vector3<f64>) -> Matrix3<f64> {
    let (s, c) = q.z.sin_cos();
    Matrix3::new(c, -s, q.x, s, c, q.y, 0.0, 0.0, 1.0)
}

/// Eq. (4.9): H_R^0, the H-matrix from the robot frame F^R to the base frame F^0.
pub fn h_robot_to_base(pose: &Pose) -> Matrix3<f64> {
    h_matrix(Vector3::new(pose.x, pose.y, pose.theta))
}

/// Wraps an angle into (−π, π], the range every heading error of the controller lives in.
pub fn wrap_angle(angle: f64) -> f64 {
    let wrapped = angle.rem_euclid(2.0 * PI); // [0, 2π)
    if wrapped > PI { wrapped - 2.0 * PI } else { wrapped }
}

/// The constant sensor frames H_{S_i}^R of Table 4.1, for a sensor ring of radius R.
///
/// Every sensor in Table 4.1 looks radially outward: its origin o_{S_i} is R·(cos θ_{S_i},
/// sin θ_{S_i}), which is what the table's entries (±½R, ±(√3/2)R, …) spell out.
#[derive(Debug, Clone, PartialEq)]
pub struct SensorFrames {
    to_robot: [Matrix3<f64>; SENSOR_COUNT],
}

impl SensorFrames {
    pub fn new(ring_radius_m: f64) -> Self {
        Self {
            to_robot: SENSOR_ANGLES_RAD.map(|angle| {
                let (s, c) = angle.sin_cos();
                h_matrix(Vector3::new(ring_radius_m * c, ring_radius_m * s, angle))
            }),
        }
    }

    /// H_{S_i}^R.
    pub fn to_robot(&self, sensor: usize) -> &Matrix3<f64> {
        &self.to_robot[sensor]
    }

    /// o_{S_i} in the robot frame, metres.
    pub fn origin(&self, sensor: usize) -> Point2<f64> {
        let h = &self.to_robot[sensor];
        Point2::new(h[(0, 2)], h[(1, 2)])
    }

    /// Eq. (4.6) then (4.8) for one sensor: δ_i^R = H_{S_i}^R [d_i, 0, 1]^T, the point the
    /// sensor's measurement reaches, in the robot frame.
    pub fn measurement_point(&self, sensor: usize, distance_m: f64) -> Point2<f64> {
        let p = self.to_robot[sensor] * Vector3::new(distance_m, 0.0, 1.0);
        Point2::new(p.x, p.y)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    const EPS: f64 = 1e-12;

    #[test]
    fn sensor_frames_match_table_4_1() {
        let r = 0.1;
        let s3 = 3f64.sqrt() / 2.0;
        // Table 4.1, written out as printed in the handout.
        let table = [
            (-0.5 * r, -s3 * r, -2.0 / 3.0 * PI),
            (-s3 * r, 0.5 * r, 5.0 / 6.0 * PI),
            (0.0, r, 0.5 * PI),
            (0.5 * r, s3 * r, PI / 3.0),
            (s3 * r, 0.5 * r, PI / 6.0),
            (s3 * r, -0.5 * r, -PI / 6.0),
        ];
        let frames = SensorFrames::new(r);
        for (i, (x, y, angle)) in table.into_iter().enumerate() {
            let h = frames.to_robot(i);
            assert!((frames.origin(i) - Point2::new(x, y)).norm() < EPS, "origin of S_{i}");
            assert!((h[(1, 0)].atan2(h[(0, 0)]) - angle).abs() < EPS, "angle of S_{i}");
        }
    }

    #[test]
    fn measurement_point_is_origin_plus_distance_along_the_sensor_axis() {
        // S_2 sits at (0, R) looking along +y_R: 5 cm away is (0, R + 0.05).
        let p = SensorFrames::new(0.1).measurement_point(2, 0.05);
        assert!((p - Point2::new(0.0, 0.15)).norm() < EPS);
    }

    #[test]
    fn h_matrix_of_a_quarter_turn_maps_x_onto_y_and_translates() {
        let h = h_matrix(Vector3::new(1.0, -2.0, FRAC_PI_2));
        let p = h * Vector3::new(1.0, 0.0, 1.0);
        assert!((p - Vector3::new(1.0, -1.0, 1.0)).norm() < EPS);
        assert_eq!(h.row(2), Matrix3::identity().row(2));
    }

    #[test]
    fn wrap_angle_maps_into_half_open_interval() {
        assert!((wrap_angle(PI) - PI).abs() < EPS);
        assert!((wrap_angle(-PI) - PI).abs() < EPS);
        assert!((wrap_angle(3.0 * PI / 2.0) + PI / 2.0).abs() < EPS);
        assert!(wrap_angle(4.0 * PI).abs() < EPS);
    }

    fn q() -> impl Strategy<Value = Vector3<f64>> {
        (-10.0..10.0, -10.0..10.0, -7.0..7.0).prop_map(|(x, y, t)| Vector3::new(x, y, t))
    }

    proptest! {
        #[test]
        fn h_matrix_composes_like_rigid_transforms(a in q(), b in q()) {
            let composed = h_matrix(a) * h_matrix(b);
            let iso = Pose::new(a.x, a.y, a.z).isometry() * Pose::new(b.x, b.y, b.z).isometry();
            prop_assert!((composed - iso.to_homogeneous()).norm() < 1e-9);
        }

        #[test]
        fn h_matrix_inverse_is_the_inverse_rigid_transform(a in q()) {
            let h = h_matrix(a);
            let inverse = Pose::new(a.x, a.y, a.z).isometry().inverse().to_homogeneous();
            prop_assert!((h * inverse - Matrix3::identity()).norm() < 1e-9);
            // The rotation block is orthonormal with determinant +1.
            let r = h.fixed_view::<2, 2>(0, 0);
            prop_assert!((r.transpose() * r - nalgebra::Matrix2::identity()).norm() < 1e-12);
            prop_assert!((r.determinant() - 1.0).abs() < 1e-12);
        }

        #[test]
        fn wrap_angle_preserves_direction(a in -100.0..100.0f64) {
            let w = wrap_angle(a);
            prop_assert!(w > -PI && w <= PI);
            prop_assert!((w.sin() - a.sin()).abs() < 1e-9 && (w.cos() - a.cos()).abs() < 1e-9);
        }
    }
}
