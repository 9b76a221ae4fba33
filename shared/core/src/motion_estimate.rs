//! The guarded strategy's estimate of its own motion: where the robot is (an α-filter of the
//! measured position, predicted with the estimated velocity) and how fast it moves (the
//! commanded velocity through the motor lag).
//!
//! With pose noise the goal tolerance must be judged on an estimate, not on one noisy sample;
//! and the pose source gives no velocity, while the command's effect lags it by the motor's
//! time constant (`avoidance.safety.motor_lag_s`).
//!
//! ```
//! use detour_core::motion_estimate::{PoseFilter, VelocityEstimator};
//! use nalgebra::{Point2, Vector2};
//! let (mut filter, mut velocity) = (PoseFilter::default(), VelocityEstimator::default());
//! // The first measurement is taken as it is.
//! assert_eq!(filter.update(Point2::new(1.0, 0.0), velocity.displacement(0.01), 0.05), Point2::new(1.0, 0.0));
//! velocity.follow(Vector2::new(0.2, 0.0), 0.01, 0.05);
//! assert!(velocity.velocity().x > 0.0 && velocity.velocity().x < 0.2, "lagging the command");
//! ```

use std::fmt;

use nalgebra::{Point2, Vector2};

/// A measured position this far from the prediction resets the estimate, metres: a jump of the
/// pose source (re-localisation), not noise.
pub const POSE_JUMP_M: f64 = 0.05;

/// The position estimate: each measurement corrects the prediction by `gain` times the
/// innovation (measured − predicted), unless it jumps by more than [`POSE_JUMP_M`].
///
/// Its `Debug` form is the estimate's own (`None`, or `Some` of the point): the pinned runs of
/// `tests/guarded_pinned.rs` hash the strategy's state in that form.
#[derive(Clone, Copy, Default, PartialEq)]
pub struct PoseFilter {
    /// Base frame; `None` before the first measurement.
    estimate: Option<Point2<f64>>,
}

impl PoseFilter {
    /// The estimate, if a position was ever measured.
    pub fn estimate(&self) -> Option<Point2<f64>> {
        self.estimate
    }

    /// Takes this cycle's `measured` position, the last estimate having moved by
    /// `predicted_motion` since: the new estimate. The first measurement, and one that jumps,
    /// are taken as they are; a filter of `gain` 1 takes every one as it is.
    pub fn update(
        &mut self,
        measured: Point2<f64>,
        predicted_motion: Vector2<f64>,
        gain: f64,
    ) -> Point2<f64> {
        let position = match self.estimate {
            Some(previous) => {
                let predicted = previous + predicted_motion;
                let innovation = measured - predicted;
                if innovation.norm() > POSE_JUMP_M { measured } else { predicted + innovation * gain }
            }
            None => measured,
        };
        self.estimate = Some(position);
        position
    }
}

impl fmt::Debug for PoseFilter {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        self.estimate.fmt(f)
    }
}

/// The velocity estimate, base frame: the pose source gives none, so it is the commanded
/// velocity through the first-order motor lag, v ← v + (v_commanded − v)·(1 − e^(−dt/τ)).
///
/// Its `Debug` form is the velocity's own, as [`PoseFilter`]'s is the estimate's.
#[derive(Clone, Copy, Default, PartialEq)]
pub struct VelocityEstimator {
    /// m/s.
    velocity: Vector2<f64>,
}

impl VelocityEstimator {
    /// The estimated velocity, base frame, m/s.
    pub fn velocity(&self) -> Vector2<f64> {
        self.velocity
    }

    /// The displacement over `dt` seconds at the estimated velocity: the pose filter's
    /// prediction.
    pub fn displacement(&self, dt: f64) -> Vector2<f64> {
        self.velocity * dt
    }

    /// The distance travelled over `dt` seconds at the estimated speed, metres: the obstacle
    /// memory's odometer.
    pub fn travelled_m(&self, dt: f64) -> f64 {
        self.velocity.norm() * dt
    }

    /// One cycle of `dt` seconds under the `commanded` velocity, through a motor lag of time
    /// constant `motor_lag_s`.
    pub fn follow(&mut self, commanded: Vector2<f64>, dt: f64, motor_lag_s: f64) {
        let blend = 1.0 - (-dt / motor_lag_s).exp();
        self.velocity += (commanded - self.velocity) * blend;
    }
}

impl fmt::Debug for VelocityEstimator {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        self.velocity.fmt(f)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_first_measurement_is_the_estimate() {
        let mut filter = PoseFilter::default();
        assert_eq!(filter.estimate(), None);
        let measured = Point2::new(0.3, -0.2);
        assert_eq!(filter.update(measured, Vector2::new(0.01, 0.0), 0.05), measured);
        assert_eq!(filter.estimate(), Some(measured));
    }

    #[test]
    fn a_measurement_corrects_the_prediction_by_the_gain() {
        let mut filter = PoseFilter::default();
        filter.update(Point2::new(1.0, 1.0), Vector2::zeros(), 0.25);
        // Predicted at (1.01, 1), measured 2 cm beyond: a quarter of the way there.
        let estimate = filter.update(Point2::new(1.03, 1.0), Vector2::new(0.01, 0.0), 0.25);
        assert!((estimate - Point2::new(1.015, 1.0)).norm() < 1e-12, "{estimate}");
        assert_eq!(filter.estimate(), Some(estimate));
    }

    #[test]
    fn a_gain_of_one_takes_every_measurement_as_it_is() {
        let mut filter = PoseFilter::default();
        filter.update(Point2::new(0.0, 0.0), Vector2::zeros(), 1.0);
        let measured = Point2::new(0.02, 0.01);
        assert!((filter.update(measured, Vector2::new(0.01, 0.0), 1.0) - measured).norm() < 1e-15);
    }

    #[test]
    fn a_jump_beyond_the_threshold_resets_the_estimate_and_noise_does_not() {
        let mut filter = PoseFilter::default();
        filter.update(Point2::origin(), Vector2::zeros(), 0.05);
        let near = Point2::new(0.9 * POSE_JUMP_M, 0.0);
        assert!((filter.update(near, Vector2::zeros(), 0.05).x - 0.05 * near.x).abs() < 1e-15, "filtered");
        let jumped = Point2::new(1.0, 2.0);
        assert_eq!(filter.update(jumped, Vector2::zeros(), 0.05), jumped, "reset, not filtered");
    }

    #[test]
    fn the_velocity_follows_the_command_through_the_motor_lag() {
        let mut velocity = VelocityEstimator::default();
        let commanded = Vector2::new(0.2, -0.1);
        velocity.follow(commanded, 0.01, 0.05);
        let first = 1.0 - (-0.01f64 / 0.05).exp();
        assert!((velocity.velocity() - commanded * first).norm() < 1e-15, "one cycle closes 1 − e^(−dt/τ)");
        for _ in 0..1000 {
            velocity.follow(commanded, 0.01, 0.05);
        }
        assert!((velocity.velocity() - commanded).norm() < 1e-12, "and in the end the whole gap");
        assert!((velocity.travelled_m(0.01) - 0.01 * commanded.norm()).abs() < 1e-12);
        assert!((velocity.displacement(0.01) - commanded * 0.01).norm() < 1e-12);
    }

    #[test]
    fn the_debug_forms_are_the_estimates_own() {
        let mut filter = PoseFilter::default();
        assert_eq!(format!("{filter:?}"), format!("{:?}", None::<Point2<f64>>));
        let p = Point2::new(0.1, 1.0 / 3.0);
        filter.update(p, Vector2::zeros(), 0.05);
        assert_eq!(format!("{filter:?}"), format!("{:?}", Some(p)));
        assert_eq!(format!("{filter:#?}"), format!("{:#?}", Some(p)));
        let mut velocity = VelocityEstimator::default();
        velocity.follow(Vector2::new(0.1, 0.2), 0.01, 0.05);
        assert_eq!(format!("{velocity:?}"), format!("{:?}", velocity.velocity()));
    }
}
