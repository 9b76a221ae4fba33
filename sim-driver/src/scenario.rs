//! Scenario files: the world, the start and the goal of one run (TOML, unknown keys rejected).
//! The schema is documented in `scenarios/README.md`.

use std::path::Path;

use serde::{Deserialize, Serialize};

use crate::sensors::IrFault;
use crate::world::{World, WorldObstacle};

/// One run of the simulator.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Scenario {
    /// A name for reports.
    pub name: String,
    /// The run fails as "timeout" after this many simulated seconds (default 60).
    #[serde(default = "default_timeout_s")]
    pub timeout_s: f64,
    /// The robot's initial pose.
    pub start: Start,
    /// The final goal (x_f, y_f), metres.
    pub goal: GoalPoint,
    /// Standing or moving (`[obstacles.motion]`), each with its reflectivity.
    #[serde(default)]
    pub obstacles: Vec<WorldObstacle>,
    #[serde(default)]
    pub sensors: SensorSettings,
    #[serde(default)]
    pub physics: PhysicsSettings,
}

fn default_timeout_s() -> f64 {
    60.0
}

#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Start {
    pub x: f64,
    pub y: f64,
    /// Heading, radians.
    #[serde(default)]
    pub theta: f64,
}

#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GoalPoint {
    pub x: f64,
    pub y: f64,
}

/// `[sensors]`: what the simulated hardware reports.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SensorSettings {
    /// Standard deviation of the Gaussian noise on each IR reading, raw counts (default 0).
    pub noise_raw: f64,
    /// Standard deviation of the noise on the published x and y, metres (default 0).
    pub pose_noise_m: f64,
    /// Standard deviation of the noise on the published θ, radians (default 0).
    pub pose_noise_rad: f64,
    /// Seed of every random number of the run (default 1).
    pub seed: u64,
    /// Half-angle of each IR sensor's beam, degrees (default 10; 0 is a single ray).
    pub beam_half_angle_deg: f64,
    /// IR publish rate, Hz (default 100).
    pub ir_rate_hz: f64,
    /// Pose publish rate, Hz (default 100).
    pub pose_rate_hz: f64,
    /// `[[sensors.faults]]`: sensors that fail (default none).
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub faults: Vec<IrFault>,
}

impl Default for SensorSettings {
    fn default() -> Self {
        Self {
            noise_raw: 0.0,
            pose_noise_m: 0.0,
            pose_noise_rad: 0.0,
            seed: 1,
            beam_half_angle_deg: 10.0,
            ir_rate_hz: 100.0,
            pose_rate_hz: 100.0,
            faults: Vec::new(),
        }
    }
}

/// `[physics]`: the simulated motors and integration.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct PhysicsSettings {
    /// Integration rate, Hz (default 1000).
    pub rate_hz: f64,
    /// Time constant of the first-order lag from commanded to actual wheel speed, s (default 0.03).
    pub motor_time_constant_s: f64,
    /// Wheels stop when no fresh command arrived for this long, ms (default 100).
    pub command_timeout_ms: f64,
    /// The largest change of a wheel's speed, rad/s² (default none: the motor lag alone).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub max_wheel_accel_rad_s2: Option<f64>,
    /// Each wheel's true radius over the nominal one (default [1, 1, 1]): the odometry, counted
    /// with the nominal radius, drifts from the truth.
    pub wheel_scale: [f64; 3],
    /// Each wheel's mean fraction of rotation lost to slip (default [0, 0, 0]); each physics
    /// step loses a fraction drawn uniformly from [0, 2·slip].
    pub wheel_slip: [f64; 3],
}

impl Default for PhysicsSettings {
    fn default() -> Self {
        Self {
            rate_hz: 1000.0,
            motor_time_constant_s: 0.03,
            command_timeout_ms: 100.0,
            max_wheel_accel_rad_s2: None,
            wheel_scale: [1.0; 3],
            wheel_slip: [0.0; 3],
        }
    }
}

/// Why a scenario cannot be loaded.
#[derive(Debug, thiserror::Error)]
pub enum ScenarioError {
    #[error("cannot read scenario {path}: {source}")]
    Read { path: String, source: std::io::Error },
    #[error("scenario {path} is not valid: {message}")]
    Parse { path: String, message: String },
    #[error("scenario {path}: invalid `{key}`: {reason}")]
    Invalid { path: String, key: String, reason: String },
}

impl Scenario {
    pub fn load(path: &Path) -> Result<Scenario, ScenarioError> {
        let shown = path.display().to_string();
        let text = std::fs::read_to_string(path)
            .map_err(|source| ScenarioError::Read { path: shown.clone(), source })?;
        Scenario::parse(&text, &shown)
    }

    /// Parses and validates scenario text; `origin` names it in errors.
    pub fn parse(text: &str, origin: &str) -> Result<Scenario, ScenarioError> {
        let scenario: Scenario = toml::from_str(text)
            .map_err(|e| ScenarioError::Parse { path: origin.into(), message: e.to_string() })?;
        scenario.validate().map_err(|(key, reason)| ScenarioError::Invalid {
            path: origin.into(),
            key,
            reason,
        })?;
        Ok(scenario)
    }

    fn validate(&self) -> Result<(), (String, String)> {
        let positive = |key: &str, v: f64| {
            if v > 0.0 && v.is_finite() {
                Ok(())
            } else {
                Err((key.to_owned(), format!("must be positive, got {v}")))
            }
        };
        positive("timeout_s", self.timeout_s)?;
        positive("physics.rate_hz", self.physics.rate_hz)?;
        positive("physics.motor_time_constant_s", self.physics.motor_time_constant_s)?;
        positive("physics.command_timeout_ms", self.physics.command_timeout_ms)?;
        positive("sensors.ir_rate_hz", self.sensors.ir_rate_hz)?;
        positive("sensors.pose_rate_hz", self.sensors.pose_rate_hz)?;
        for (key, v) in [
            ("sensors.noise_raw", self.sensors.noise_raw),
            ("sensors.pose_noise_m", self.sensors.pose_noise_m),
            ("sensors.pose_noise_rad", self.sensors.pose_noise_rad),
            ("sensors.beam_half_angle_deg", self.sensors.beam_half_angle_deg),
        ] {
            if !(v >= 0.0 && v.is_finite()) {
                return Err((key.into(), format!("must be zero or positive, got {v}")));
            }
        }
        let coords = [self.start.x, self.start.y, self.start.theta, self.goal.x, self.goal.y];
        if coords.iter().any(|v| !v.is_finite()) {
            return Err(("start/goal".into(), "coordinates must be finite numbers".into()));
        }
        if let Some(a) = self.physics.max_wheel_accel_rad_s2 {
            positive("physics.max_wheel_accel_rad_s2", a)?;
        }
        if self.physics.wheel_scale.iter().any(|s| !(*s >= 0.5 && *s <= 1.5)) {
            let reason = format!("each must be in [0.5, 1.5], got {:?}", self.physics.wheel_scale);
            return Err(("physics.wheel_scale".into(), reason));
        }
        if self.physics.wheel_slip.iter().any(|s| !(*s >= 0.0 && *s <= 0.5)) {
            let reason = format!("each must be in [0, 0.5], got {:?}", self.physics.wheel_slip);
            return Err(("physics.wheel_slip".into(), reason));
        }
        for (i, fault) in self.sensors.faults.iter().enumerate() {
            fault.validate().map_err(|(key, reason)| (format!("sensors.faults[{i}].{key}"), reason))?;
        }
        for (i, o) in self.obstacles.iter().enumerate() {
            o.validate().map_err(|(key, reason)| {
                let key =
                    if key.is_empty() { format!("obstacles[{i}]") } else { format!("obstacles[{i}].{key}") };
                (key, reason)
            })?;
        }
        Ok(())
    }

    /// The world at time 0.
    pub fn world(&self) -> World {
        World::new(&self.obstacles)
    }

    /// The scenario as TOML, e.g. to replay a generated one.
    pub fn to_toml(&self) -> String {
        toml::to_string(self).expect("a scenario always serialises")
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const DEMO: &str = include_str!("../../scenarios/lab-demo-obstacle.toml");

    #[test]
    fn the_shipped_demo_scenario_parses() {
        let s = Scenario::parse(DEMO, "demo").unwrap();
        assert_eq!((s.goal.x, s.goal.y), (0.7, 1.0));
        assert!(!s.obstacles.is_empty());
    }

    #[test]
    fn unknown_keys_and_bad_values_are_named() {
        let err = Scenario::parse("name='x'\n[start]\nx=0\ny=0\n[goal]\nx=1\ny=1\nz=2\n", "t").unwrap_err();
        assert!(err.to_string().contains("unknown field `z`"), "{err}");
        let err = Scenario::parse("name='x'\ntimeout_s=-1\n[start]\nx=0\ny=0\n[goal]\nx=1\ny=1\n", "t")
            .unwrap_err();
        assert!(err.to_string().contains("`timeout_s`"), "{err}");
        let bad = "name='x'\n[start]\nx=0\ny=0\n[goal]\nx=1\ny=1\n[[obstacles]]\nshape='circle'\nx=0\ny=0\nradius=0\n";
        assert!(Scenario::parse(bad, "t").unwrap_err().to_string().contains("obstacles[0]"));
    }

    const BASE: &str = "name='x'\n[start]\nx=0\ny=0\n[goal]\nx=1\ny=1\n";

    fn invalid_key(extra: &str) -> String {
        match Scenario::parse(&format!("{BASE}{extra}"), "t").unwrap_err() {
            ScenarioError::Invalid { key, .. } => key,
            other => panic!("not a validation error: {other}"),
        }
    }

    #[test]
    fn the_keys_of_motion_faults_and_drift_are_named_when_wrong() {
        let disc = "[[obstacles]]\nshape='circle'\nx=0.5\ny=0.5\nradius=0.08\n";
        let motion = |keys: &str| format!("{disc}[obstacles.motion]\nwaypoints=[[0.5, -0.5]]\n{keys}\n");
        assert_eq!(invalid_key(&motion("speed_m_s=3.0")), "obstacles[0].motion.speed_m_s");
        assert_eq!(invalid_key(&motion("speed_m_s=0.0")), "obstacles[0].motion.speed_m_s");
        assert_eq!(
            invalid_key(&motion("speed_m_s=0.1\nstart_delay_s=-1")),
            "obstacles[0].motion.start_delay_s"
        );
        let still = format!("{disc}[obstacles.motion]\nwaypoints=[[0.5, 0.5]]\nspeed_m_s=0.1\n");
        assert_eq!(invalid_key(&still), "obstacles[0].motion.waypoints");
        assert_eq!(invalid_key(&format!("{disc}reflectivity=0\n")), "obstacles[0].reflectivity");
        let fault = |keys: &str| format!("[[sensors.faults]]\n{keys}\n");
        assert_eq!(invalid_key(&fault("kind='dead'\nsensor=6")), "sensors.faults[0].sensor");
        assert_eq!(invalid_key(&fault("kind='stuck'\nsensor=1\nraw=5000")), "sensors.faults[0].raw");
        let dropout = "kind='dropout'\nsensor=1\nrate_hz=1\nburst_s=[0.5, 0.1]";
        assert_eq!(invalid_key(&fault(dropout)), "sensors.faults[0].burst_s");
        assert_eq!(invalid_key("[physics]\nwheel_scale=[1.0, 2.0, 1.0]\n"), "physics.wheel_scale");
        assert_eq!(invalid_key("[physics]\nwheel_slip=[0.0, 0.0, -0.1]\n"), "physics.wheel_slip");
        assert_eq!(invalid_key("[physics]\nmax_wheel_accel_rad_s2=0\n"), "physics.max_wheel_accel_rad_s2");
        // Unknown keys are refused inside the new tables too, by name.
        let err = Scenario::parse(&format!("{BASE}{}", motion("speed_m_s=0.1\nsped=1")), "t").unwrap_err();
        assert!(err.to_string().contains("sped"), "{err}");
        let err =
            Scenario::parse(&format!("{BASE}{}", fault("kind='dead'\nsensor=1\nraw=3")), "t").unwrap_err();
        assert!(err.to_string().contains("raw"), "{err}");
    }

    #[test]
    fn a_scenario_with_every_new_key_round_trips_through_toml() {
        let text = include_str!("../../scenarios/lab-demo-person.toml");
        let mut s = Scenario::parse(text, "person").unwrap();
        assert!(s.obstacles.iter().any(|o| o.motion.is_some()));
        s.obstacles[0].reflectivity = 0.3;
        s.sensors.faults = vec![
            IrFault::Dead { sensor: 1, from_s: 0.0 },
            IrFault::Stuck { sensor: 2, raw: 900, from_s: 1.5 },
            IrFault::Dropout { sensor: 3, rate_hz: 0.5, burst_s: [0.1, 0.2], from_s: 0.0 },
        ];
        s.physics.wheel_scale = [1.01, 0.99, 1.0];
        s.physics.wheel_slip = [0.01, 0.0, 0.02];
        s.physics.max_wheel_accel_rad_s2 = Some(40.0);
        assert_eq!(Scenario::parse(&s.to_toml(), "again").unwrap(), s);
    }

    #[test]
    fn a_scenario_round_trips_through_toml() {
        let s = Scenario::parse(DEMO, "demo").unwrap();
        assert_eq!(Scenario::parse(&s.to_toml(), "again").unwrap(), s);
    }
}
