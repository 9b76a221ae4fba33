//! The simulated robot body: commanded wheel speeds through a first-order motor lag, the
//! wheel-speed limit and an optional wheel-acceleration limit, then the core's forward
//! kinematics, integrated at a fixed rate.
//!
//! Two poses are integrated. The true pose moves by what the wheels did on the floor: each
//! wheel's speed times its true radius over the nominal one ([`Drift::wheel_scale`]), less the
//! fraction lost to slip. The odometry pose, the one the robot publishes, moves by what it
//! believes its wheels did: the nominal kinematics on the wheel speeds its encoders measure
//! (the motors' actual speeds). Without drift both are the same, bit for bit.

use detour_core::frames::{Pose, wrap_angle};
use detour_core::kinematics::{Kinematics, WheelSpeeds};
use nalgebra::Vector2;
use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};

/// How a wheel's travel on the floor differs from what its encoder counts.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Drift {
    /// True wheel radius over the nominal one, per wheel (1: exact).
    pub wheel_scale: [f64; 3],
    /// Mean fraction of each wheel's rotation lost to slip: each physics step loses a fraction
    /// drawn uniformly from [0, 2·slip] (0: none).
    pub wheel_slip: [f64; 3],
    /// Seed of the slip draws.
    pub seed: u64,
}

impl Drift {
    /// Whether the floor sees exactly what the encoders count.
    pub fn is_none(&self) -> bool {
        self.wheel_scale == [1.0; 3] && self.wheel_slip == [0.0; 3]
    }
}

/// The robot's true state.
#[derive(Debug, Clone)]
pub struct Robot {
    kinematics: Kinematics,
    motor_time_constant_s: f64,
    /// The largest change of a wheel's speed, rad/s² (`None`: the motor lag alone).
    max_wheel_accel_rad_s2: Option<f64>,
    drift: Option<(Drift, StdRng)>,
    /// Ground-truth pose.
    pub pose: Pose,
    /// The pose integrated from the encoders with the nominal kinematics.
    pub odometry: Pose,
    /// Actual wheel angular velocities (what the encoders measure), rad/s.
    pub wheels: WheelSpeeds,
    /// The wheels' speeds on the floor in the last step (radius error and slip applied), rad/s
    /// of a nominal wheel.
    ground: WheelSpeeds,
}

impl Robot {
    pub fn new(kinematics: Kinematics, motor_time_constant_s: f64, pose: Pose) -> Self {
        Self {
            kinematics,
            motor_time_constant_s,
            max_wheel_accel_rad_s2: None,
            drift: None,
            pose,
            odometry: pose,
            wheels: [0.0; 3],
            ground: [0.0; 3],
        }
    }

    /// The same robot with its wheels' speeds changing by at most `rad_s2`.
    pub fn with_wheel_accel_limit(mut self, rad_s2: Option<f64>) -> Self {
        self.max_wheel_accel_rad_s2 = rad_s2;
        self
    }

    /// The same robot whose wheels drift by `drift` (none when [`Drift::is_none`]).
    pub fn with_drift(mut self, drift: Drift) -> Self {
        self.drift = (!drift.is_none()).then(|| (drift, StdRng::seed_from_u64(drift.seed)));
        self
    }

    /// Advances by `dt` seconds toward the commanded wheel speeds. The motor lag is integrated
    /// exactly (exponential approach), then bounded by the acceleration limit; the poses with
    /// the midpoint heading.
    pub fn advance(&mut self, commanded: &WheelSpeeds, dt: f64) {
        let limit = self.kinematics.geometry().max_wheel_speed_rad_s;
        let blend = 1.0 - (-dt / self.motor_time_constant_s).exp();
        for (actual, &target) in self.wheels.iter_mut().zip(commanded) {
            let mut change = (target.clamp(-limit, limit) - *actual) * blend;
            if let Some(accel) = self.max_wheel_accel_rad_s2 {
                change = change.clamp(-accel * dt, accel * dt);
            }
            *actual += change;
        }
        match &mut self.drift {
            None => {
                self.pose = integrate(&self.kinematics, &self.pose, &self.wheels, dt);
                self.odometry = self.pose;
                self.ground = self.wheels;
            }
            Some((drift, rng)) => {
                self.ground = std::array::from_fn(|i| {
                    let slip = if drift.wheel_slip[i] > 0.0 {
                        rng.random::<f64>() * 2.0 * drift.wheel_slip[i]
                    } else {
                        0.0
                    };
                    self.wheels[i] * drift.wheel_scale[i] * (1.0 - slip)
                });
                self.pose = integrate(&self.kinematics, &self.pose, &self.ground, dt);
                self.odometry = integrate(&self.kinematics, &self.odometry, &self.wheels, dt);
            }
        }
    }

    /// Linear speed (m/s) and angular speed (rad/s) of the body, as the encoders see it.
    pub fn speed(&self) -> (f64, f64) {
        let rate = self.kinematics.forward(&self.wheels, self.pose.theta);
        (rate.xy().norm(), rate.z.abs())
    }

    /// The body's true velocity over the floor, base frame, m/s.
    pub fn velocity(&self) -> Vector2<f64> {
        self.kinematics.forward(&self.ground, self.pose.theta).xy()
    }
}

/// `pose` moved for `dt` by the wheels' speeds `wheels`, with the midpoint heading.
fn integrate(kinematics: &Kinematics, pose: &Pose, wheels: &WheelSpeeds, dt: f64) -> Pose {
    let first = kinematics.forward(wheels, pose.theta);
    let mid_theta = pose.theta + 0.5 * first.z * dt;
    let rate = kinematics.forward(wheels, mid_theta);
    Pose::new(pose.x + rate.x * dt, pose.y + rate.y * dt, wrap_angle(pose.theta + rate.z * dt))
}

#[cfg(test)]
mod tests {
    use super::*;
    use detour_core::kinematics::RobotGeometry;
    use nalgebra::Vector3;

    #[test]
    fn a_constant_command_drives_a_straight_line_after_the_motor_lag() {
        let k = Kinematics::new(RobotGeometry::default()).unwrap();
        let command = k.inverse(&Vector3::new(0.1, 0.0, 0.0), 0.0);
        let mut robot = Robot::new(k, 0.03, Pose::default());
        for _ in 0..2000 {
            robot.advance(&command, 0.001);
        }
        // 2 s at 0.1 m/s, less the lag: x = 0.1·(2 − τ(1 − e^{−2/τ})) ≈ 0.197.
        assert!((robot.pose.x - 0.1 * (2.0 - 0.03)).abs() < 1e-4, "{:?}", robot.pose);
        assert!(robot.pose.y.abs() < 1e-9 && robot.pose.theta.abs() < 1e-9);
        assert_eq!(robot.odometry, robot.pose, "no drift: the odometry is the truth");
    }

    #[test]
    fn wheel_speeds_never_exceed_the_motor_limit() {
        let k = Kinematics::new(RobotGeometry::default()).unwrap();
        let mut robot = Robot::new(k, 0.03, Pose::default());
        for _ in 0..1000 {
            robot.advance(&[100.0, -100.0, 50.0], 0.001);
        }
        assert!(robot.wheels.iter().all(|w| w.abs() <= 15.0));
    }

    #[test]
    fn the_acceleration_limit_ramps_each_wheel_at_most_at_its_rate() {
        let k = Kinematics::new(RobotGeometry::default()).unwrap();
        let mut robot = Robot::new(k.clone(), 0.03, Pose::default()).with_wheel_accel_limit(Some(20.0));
        let mut before = robot.wheels;
        for _ in 0..100 {
            robot.advance(&[10.0, -10.0, 5.0], 0.001);
            for (now, was) in robot.wheels.iter().zip(before) {
                assert!((now - was).abs() <= 20.0 * 0.001 + 1e-12);
            }
            before = robot.wheels;
        }
        // 0.1 s at 20 rad/s²: 2 rad/s, far below what the lag alone reaches (≈ 9.6 rad/s).
        assert!((robot.wheels[0] - 2.0).abs() < 1e-9, "{:?}", robot.wheels);
        let mut free = Robot::new(k, 0.03, Pose::default());
        for _ in 0..100 {
            free.advance(&[10.0, -10.0, 5.0], 0.001);
        }
        assert!(free.wheels[0] > 9.0, "{:?}", free.wheels);
    }

    #[test]
    fn drift_parts_the_odometry_from_the_truth_by_the_scale_error_on_a_straight_drive() {
        let k = Kinematics::new(RobotGeometry::default()).unwrap();
        // Every wheel 2 % larger than nominal: the robot really drives 2 % farther than it counts.
        let drift = Drift { wheel_scale: [1.02; 3], wheel_slip: [0.0; 3], seed: 1 };
        let command = k.inverse(&Vector3::new(0.1, 0.0, 0.0), 0.0);
        let mut robot = Robot::new(k.clone(), 0.03, Pose::default()).with_drift(drift);
        for _ in 0..5000 {
            robot.advance(&command, 0.001);
        }
        let counted = robot.odometry.x;
        assert!((counted - 0.1 * (5.0 - 0.03)).abs() < 1e-4, "{:?}", robot.odometry);
        assert!((robot.pose.x - 1.02 * counted).abs() < 1e-9, "{:?} vs {:?}", robot.pose, robot.odometry);
        assert!(robot.pose.y.abs() < 1e-9 && robot.odometry.y.abs() < 1e-9);
        // Slip of 5 % on average: the truth falls about 5 % short of the count.
        let slip = Drift { wheel_scale: [1.0; 3], wheel_slip: [0.05; 3], seed: 1 };
        let mut robot = Robot::new(k, 0.03, Pose::default()).with_drift(slip);
        for _ in 0..5000 {
            robot.advance(&command, 0.001);
        }
        let ratio = robot.pose.x / robot.odometry.x;
        assert!((ratio - 0.95).abs() < 0.005, "{ratio}");
    }
}
