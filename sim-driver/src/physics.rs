//! The simulated robot body: commanded wheel speeds through a first-order motor lag and the
//! wheel-speed limit, then the core's forward kinematics, integrated at a fixed rate.

use detour_core::frames::{Pose, wrap_angle};
use detour_core::kinematics::{Kinematics, WheelSpeeds};

/// The robot's true state.
#[derive(Debug, Clone)]
pub struct Robot {
    kinematics: Kinematics,
    motor_time_constant_s: f64,
    /// Ground-truth pose.
    pub pose: Pose,
    /// Actual wheel angular velocities, rad/s.
    pub wheels: WheelSpeeds,
}

impl Robot {
    pub fn new(kinematics: Kinematics, motor_time_constant_s: f64, pose: Pose) -> Self {
        Self { kinematics, motor_time_constant_s, pose, wheels: [0.0; 3] }
    }

    /// Advances by `dt` seconds toward the commanded wheel speeds. The motor lag is integrated
    /// exactly (exponential approach), the pose with the midpoint heading.
    pub fn advance(&mut self, commanded: &WheelSpeeds, dt: f64) {
        let limit = self.kinematics.geometry().max_wheel_speed_rad_s;
        let blend = 1.0 - (-dt / self.motor_time_constant_s).exp();
        for (actual, &target) in self.wheels.iter_mut().zip(commanded) {
            *actual += (target.clamp(-limit, limit) - *actual) * blend;
        }
        let first = self.kinematics.forward(&self.wheels, self.pose.theta);
        let mid_theta = self.pose.theta + 0.5 * first.z * dt;
        let rate = self.kinematics.forward(&self.wheels, mid_theta);
        self.pose = Pose::new(
            self.pose.x + rate.x * dt,
            self.pose.y + rate.y * dt,
            wrap_angle(self.pose.theta + rate.z * dt),
        );
    }

    /// Linear speed (m/s) and angular speed (rad/s) of the body.
    pub fn speed(&self) -> (f64, f64) {
        let rate = self.kinematics.forward(&self.wheels, self.pose.theta);
        (rate.xy().norm(), rate.z.abs())
    }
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
}
