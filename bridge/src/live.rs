//! The live Foxglove view of one robot: the recordings' topics and schemas (`detour_viz`),
//! fed from the robot's channels as they arrive and served by the Foxglove SDK's WebSocket
//! server. Messages are built only while a client is connected.
//!
//! The bridge sees what the robot's channels carry, not the world: `/tf` is the driver's pose
//! (odometry on a real robot), and `/world` shows the goal with the obstacles as seen, the
//! points where IR rays hit something.

use std::collections::VecDeque;
use std::sync::Arc;

use detour_core::frames::{Pose, SENSOR_ANGLES_RAD, SENSOR_COUNT};
use detour_core::ir_calibration::IrCalibration;
use detour_core::kinematics::RobotGeometry;
use detour_interface::messages::{DaemonStatus, IrSample, PoseSample, WheelCommand};
use detour_interface::mode::Mode;
use detour_viz::{ControllerView, MESSAGE_ENCODING, RobotScene, SCHEMA_ENCODING, TOPICS};
use foxglove::{ChannelBuilder, FoxgloveError, RawChannel, Schema};
use serde_json::{Value, json};

/// The goal's box drawn around it, as in the recordings, metres.
const GOAL_BOX_M: f64 = 0.01;
/// Poses between two scenes (5 Hz at the driver's 100 Hz) and between two path points (10 Hz).
const SCENE_EVERY: u64 = 20;
const PATH_EVERY: u64 = 10;
/// The longest path and the most obstacle points kept: bounded memory on a run of any length.
const PATH_POINTS: usize = 3000;
const SEEN_POINTS: usize = 600;

/// The channels of one robot, and what the scene needs between messages.
pub struct LiveView {
    channels: Vec<Arc<RawChannel>>, // in the order of `TOPICS`
    calibration: IrCalibration,
    geometry: RobotGeometry,
    pose: Option<Pose>,
    poses: u64,
    distances: [f64; SENSOR_COUNT],
    status: Option<DaemonStatus>,
    path: VecDeque<(f64, f64)>,
    seen: VecDeque<(f64, f64)>,
}

impl LiveView {
    /// Declares the robot's channels; `prefix` is "" for a bridge of one robot, `/<robot>` else.
    pub fn new(
        prefix: &str,
        calibration: IrCalibration,
        geometry: RobotGeometry,
    ) -> Result<Self, FoxgloveError> {
        let channels = TOPICS
            .iter()
            .map(|(topic, name)| {
                let schema =
                    Schema::new(*name, SCHEMA_ENCODING, detour_viz::schema(name).to_string().into_bytes());
                ChannelBuilder::new(format!("{prefix}{topic}"))
                    .message_encoding(MESSAGE_ENCODING)
                    .schema(schema)
                    .build_raw()
            })
            .collect::<Result<_, _>>()?;
        Ok(Self {
            channels,
            calibration,
            geometry,
            pose: None,
            poses: 0,
            distances: [calibration.max_distance_m; SENSOR_COUNT],
            status: None,
            path: VecDeque::new(),
            seen: VecDeque::new(),
        })
    }

    fn channel(&self, topic: &str) -> &RawChannel {
        let index = TOPICS.iter().position(|(t, _)| *t == topic).expect("a topic of TOPICS");
        &self.channels[index]
    }

    fn log(&self, topic: &str, message: impl FnOnce() -> Value) {
        let channel = self.channel(topic);
        if channel.has_sinks() {
            channel.log(message().to_string().as_bytes());
        }
    }

    pub fn pose(&mut self, sample: &PoseSample) {
        let pose = Pose::new(sample.x, sample.y, sample.theta);
        let t = sample.timestamp_ns;
        self.pose = Some(pose);
        self.poses += 1;
        if self.poses % PATH_EVERY == 1 {
            push_bounded(&mut self.path, (pose.x, pose.y), PATH_POINTS);
        }
        self.log("/tf", || detour_viz::frame_transform(t, &pose));
        self.log("/robot/pose", || detour_viz::pose_in_frame(t, &pose));
        if self.poses % SCENE_EVERY == 1 {
            self.log("/robot/scene", || self.robot_scene(t));
            self.log("/world", || self.world(t));
        }
    }

    pub fn ir(&mut self, sample: &IrSample) {
        for (i, &raw) in sample.raw.iter().enumerate() {
            self.distances[i] = self.calibration.distance(raw).unwrap_or(self.calibration.max_distance_m);
        }
        let Some(pose) = self.pose else { return };
        let r = self.geometry.sensor_ring_radius_m;
        for (i, &d) in self.distances.iter().enumerate() {
            if detour_viz::is_hit(d) {
                let angle = pose.theta + SENSOR_ANGLES_RAD[i];
                let point = (pose.x + (r + d) * angle.cos(), pose.y + (r + d) * angle.sin());
                push_bounded(&mut self.seen, point, SEEN_POINTS);
            }
        }
    }

    pub fn wheel_cmd(&mut self, command: &WheelCommand) {
        let mode = Mode::from_wire(command.mode).unwrap_or_default();
        self.log("/wheel_cmd", || detour_viz::wheel_command(command.wheel_rad_s, mode));
    }

    pub fn status(&mut self, status: &DaemonStatus) {
        self.status = Some(*status);
        self.log("/loop", || {
            detour_viz::loop_stats(status.deadline_misses, status.lateness.p99_ns, status.execution.p99_ns)
        });
        if let Some(view) = ControllerView::from_status(status) {
            self.log("/controller", || detour_viz::controller(&view));
        }
    }

    fn robot_scene(&self, t: u64) -> Value {
        let path: Vec<(f64, f64)> = self.path.iter().copied().chain(self.pose.map(|p| (p.x, p.y))).collect();
        let (target, avoiding) = self.status.map_or(((0.0, 0.0), false), |s| {
            let avoiding = Mode::from_wire(s.mode)
                .is_some_and(|m| matches!(m, Mode::Avoid | Mode::Escape | Mode::FollowBoundary));
            ((s.target_x, s.target_y), avoiding)
        });
        // The daemon does not publish its obstacle memory: the view shows the points seen.
        let scene = RobotScene {
            distances: self.distances,
            target,
            avoiding,
            path: &path,
            memory: &[],
            memory_max_age_s: 1.0,
        };
        detour_viz::robot_scene(t, &scene, &self.geometry)
    }

    fn world(&self, t: u64) -> Value {
        let seen: Vec<(f64, f64)> = self.seen.iter().copied().collect();
        let mut entities = vec![detour_viz::obstacles_seen(t, &seen)];
        if let Some(s) = self.status.filter(|s| s.has_goal == 1) {
            entities.push(detour_viz::goal_entity(s.goal_x, s.goal_y, GOAL_BOX_M));
        }
        json!({"deletions": [], "entities": entities})
    }
}

fn push_bounded(queue: &mut VecDeque<(f64, f64)>, point: (f64, f64), limit: usize) {
    if queue.len() == limit {
        queue.pop_front();
    }
    queue.push_back(point);
}
