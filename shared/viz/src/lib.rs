//! The robot as Foxglove messages: JSON with Foxglove's well-known schemas, so a recording
//! (`detour-sim run --mcap`) and the live view (`detour-bridge --foxglove`) show the same
//! topics with the same content and open in Foxglove with no set-up.
//!
//! | topic | schema | content |
//! |---|---|---|
//! | `/tf` | `foxglove.FrameTransform` | `world` → `base_link`, the robot's pose |
//! | `/robot/pose` | `foxglove.PoseInFrame` | the same pose in `world` |
//! | `/world` | `foxglove.SceneUpdate` | obstacles (recordings) and the goal with its ±1 cm box |
//! | `/robot/scene` | `foxglove.SceneUpdate` | body, IR rays (`base_link`), path, active target and remembered obstacle points, faded by age (`world`) |
//! | `/wheel_cmd` | `detour.WheelCommand` | the three commanded wheel speeds, rad/s, and the mode |
//! | `/loop` | `detour.LoopStats` | deadline misses, lateness and execution p99 |
//! | `/controller` | `detour.Controller` | strategy, mode (its sub-mode), boundary side, remembered points, the safety layer's clearance and speed scale, the velocity in the robot frame, the sensors found dead or stuck |
//!
//! ```
//! let schema = detour_viz::schema("detour.WheelCommand");
//! assert_eq!(schema["title"], "detour.WheelCommand");
//! ```

use detour_core::avoidance::Strategy;
use detour_core::boundary_following::Side;
use detour_core::frames::{Pose, SENSOR_ANGLES_RAD, SENSOR_COUNT};
use detour_core::kinematics::RobotGeometry;
use detour_core::sensor_health::SensorFaults;
use detour_interface::messages::{DaemonStatus, side_name};
use detour_interface::mode::Mode;
use serde_json::{Value, json};

/// The topics: (topic, schema name).
pub const TOPICS: [(&str, &str); 7] = [
    ("/tf", "foxglove.FrameTransform"),
    ("/robot/pose", "foxglove.PoseInFrame"),
    ("/world", "foxglove.SceneUpdate"),
    ("/robot/scene", "foxglove.SceneUpdate"),
    ("/wheel_cmd", "detour.WheelCommand"),
    ("/loop", "detour.LoopStats"),
    ("/controller", "detour.Controller"),
];

/// Schema encoding and message encoding of every topic.
pub const SCHEMA_ENCODING: &str = "jsonschema";
pub const MESSAGE_ENCODING: &str = "json";

/// IR readings at or beyond this distance are drawn as free rays (the sensor's range), metres.
const RAY_HIT_BELOW_M: f64 = 0.399;

/// JSON schema of the fields written (the subsets of Foxglove's schemas used here).
pub fn schema(name: &str) -> Value {
    let vec3 = json!({"type": "object", "properties": {"x": {"type": "number"}, "y": {"type": "number"}, "z": {"type": "number"}}});
    let quat = json!({"type": "object", "properties": {"x": {"type": "number"}, "y": {"type": "number"}, "z": {"type": "number"}, "w": {"type": "number"}}});
    let time =
        json!({"type": "object", "properties": {"sec": {"type": "integer"}, "nsec": {"type": "integer"}}});
    let pose = json!({"type": "object", "properties": {"position": vec3, "orientation": quat}});
    let properties = match name {
        "foxglove.FrameTransform" => json!({
            "timestamp": time, "parent_frame_id": {"type": "string"}, "child_frame_id": {"type": "string"},
            "translation": vec3, "rotation": quat,
        }),
        "foxglove.PoseInFrame" => json!({"timestamp": time, "frame_id": {"type": "string"}, "pose": pose}),
        "foxglove.SceneUpdate" => json!({
            "deletions": {"type": "array"},
            "entities": {"type": "array", "items": {"type": "object", "properties": {
                "timestamp": time, "frame_id": {"type": "string"}, "id": {"type": "string"},
                "frame_locked": {"type": "boolean"}, "cubes": {"type": "array"}, "cylinders": {"type": "array"},
                "spheres": {"type": "array"}, "lines": {"type": "array"},
            }}},
        }),
        "detour.WheelCommand" => json!({
            "wheel0_rad_s": {"type": "number"}, "wheel1_rad_s": {"type": "number"}, "wheel2_rad_s": {"type": "number"},
            "mode": {"type": "string"}, "mode_value": {"type": "integer"},
        }),
        "detour.Controller" => json!({
            "strategy": {"type": "string"}, "mode": {"type": "string"}, "mode_value": {"type": "integer"},
            "follow_side": {"type": "string"}, "remembered_points": {"type": "integer"},
            "clearance_m": {"type": "number"}, "speed_scale": {"type": "number"},
            "vx_m_s": {"type": "number"}, "vy_m_s": {"type": "number"}, "omega_rad_s": {"type": "number"},
            "dead_sensors": {"type": "array", "items": {"type": "integer"}},
            "stuck_sensors": {"type": "array", "items": {"type": "integer"}},
        }),
        _ => json!({
            "deadline_misses": {"type": "integer"}, "lateness_p99_us": {"type": "number"}, "execution_p99_us": {"type": "number"},
        }),
    };
    json!({"title": name, "type": "object", "properties": properties})
}

pub fn stamp(t_ns: u64) -> Value {
    json!({"sec": t_ns / 1_000_000_000, "nsec": t_ns % 1_000_000_000})
}

fn quaternion(theta: f64) -> Value {
    json!({"x": 0.0, "y": 0.0, "z": (theta / 2.0).sin(), "w": (theta / 2.0).cos()})
}

pub fn colour(r: f64, g: f64, b: f64, a: f64) -> Value {
    json!({"r": r, "g": g, "b": b, "a": a})
}

pub fn point(x: f64, y: f64, z: f64) -> Value {
    json!({"x": x, "y": y, "z": z})
}

/// A pose at (x, y, z) turned by `theta` about z.
pub fn at(x: f64, y: f64, z: f64, theta: f64) -> Value {
    json!({"position": point(x, y, z), "orientation": quaternion(theta)})
}

/// A scene entity in `frame` with the shapes given by kind (`cubes`, `lines`, …).
pub fn entity(t_ns: u64, frame: &str, id: &str, shapes: Value) -> Value {
    let mut e = json!({"timestamp": stamp(t_ns), "frame_id": frame, "id": id, "lifetime": {"sec": 0, "nsec": 0},
        "frame_locked": frame != "world", "metadata": []});
    for kind in ["arrows", "cubes", "spheres", "cylinders", "lines", "triangles", "texts", "models"] {
        e[kind] = shapes.get(kind).cloned().unwrap_or_else(|| json!([]));
    }
    e
}

/// A line strip.
pub fn line(points: Vec<Value>, thickness: f64, c: Value) -> Value {
    json!({"type": 0, "pose": at(0.0, 0.0, 0.0, 0.0), "thickness": thickness, "scale_invariant": false,
        "points": points, "color": c, "colors": [], "indices": []})
}

/// `/tf`: `world` → `base_link`.
pub fn frame_transform(t_ns: u64, pose: &Pose) -> Value {
    json!({"timestamp": stamp(t_ns), "parent_frame_id": "world", "child_frame_id": "base_link",
        "translation": point(pose.x, pose.y, 0.0), "rotation": quaternion(pose.theta)})
}

/// `/robot/pose`.
pub fn pose_in_frame(t_ns: u64, pose: &Pose) -> Value {
    json!({"timestamp": stamp(t_ns), "frame_id": "world", "pose": at(pose.x, pose.y, 0.0, pose.theta)})
}

/// `/wheel_cmd`.
pub fn wheel_command(wheels: [f64; 3], mode: Mode) -> Value {
    let [w0, w1, w2] = wheels;
    json!({"wheel0_rad_s": w0, "wheel1_rad_s": w1, "wheel2_rad_s": w2, "mode": mode.name(), "mode_value": mode as u32})
}

/// `/loop`.
pub fn loop_stats(deadline_misses: u64, lateness_p99_ns: u64, execution_p99_ns: u64) -> Value {
    json!({"deadline_misses": deadline_misses,
        "lateness_p99_us": lateness_p99_ns as f64 / 1e3, "execution_p99_us": execution_p99_ns as f64 / 1e3})
}

/// What the controller is doing, beyond the wheel speeds: the `/controller` message.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ControllerView {
    pub strategy: Strategy,
    /// The mode, which names the strategy's sub-mode (`follow-boundary`, `scan`, `arrive`, …).
    pub mode: Mode,
    /// The side of the boundary while following one.
    pub follow_side: Option<Side>,
    pub remembered_points: u32,
    /// The safety layer's clearance to the nearest point, metres, if one was near.
    pub clearance_m: Option<f64>,
    /// The safety layer's speed factor in [0, 1].
    pub speed_scale: f64,
    /// The commanded translation in the robot frame (forward, left), m/s, and the turn rate,
    /// rad/s.
    pub vx_m_s: f64,
    pub vy_m_s: f64,
    pub omega_rad_s: f64,
    /// The sensors found dead or stuck, whose readings are ignored.
    pub sensor_faults: SensorFaults,
}

impl ControllerView {
    /// The view of a status message (`None` for a strategy this version does not know).
    pub fn from_status(s: &DaemonStatus) -> Option<Self> {
        Some(Self {
            strategy: s.strategy()?,
            mode: Mode::from_wire(s.mode).unwrap_or_default(),
            follow_side: s.follow_side(),
            remembered_points: s.remembered_points,
            clearance_m: s.clearance(),
            speed_scale: s.speed_scale,
            vx_m_s: s.vx_m_s,
            vy_m_s: s.vy_m_s,
            omega_rad_s: s.omega,
            sensor_faults: s.sensor_faults(),
        })
    }
}

/// `/controller`. Without a point near, `clearance_m` is left out (a plot shows a gap).
pub fn controller(c: &ControllerView) -> Value {
    let mut message = json!({"strategy": c.strategy.name(), "mode": c.mode.name(), "mode_value": c.mode as u32,
        "follow_side": side_name(c.follow_side), "remembered_points": c.remembered_points,
        "speed_scale": c.speed_scale, "vx_m_s": c.vx_m_s, "vy_m_s": c.vy_m_s, "omega_rad_s": c.omega_rad_s,
        "dead_sensors": c.sensor_faults.dead.iter().collect::<Vec<_>>(),
        "stuck_sensors": c.sensor_faults.stuck.iter().collect::<Vec<_>>()});
    if let Some(clearance) = c.clearance_m {
        message["clearance_m"] = json!(clearance);
    }
    message
}

/// A remembered obstacle point for `/memory`: where, base frame, and how long ago it was seen.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MemoryPoint {
    pub x: f64,
    pub y: f64,
    pub age_s: f64,
}

/// How opaque a remembered point of `age_s` is drawn, of `max_age_s` it may reach: 1 when
/// just seen, fading linearly to 0.15 when about to be forgotten.
pub fn memory_opacity(age_s: f64, max_age_s: f64) -> f64 {
    let fresh = 1.0 - (age_s / max_age_s.max(f64::MIN_POSITIVE)).clamp(0.0, 1.0);
    0.15 + 0.85 * fresh
}

/// The remembered points as small magenta spheres, faded by age.
fn memory_entity(t_ns: u64, points: &[MemoryPoint], max_age_s: f64) -> Value {
    let spheres: Vec<Value> = points
        .iter()
        .map(|p| {
            json!({"pose": at(p.x, p.y, 0.03, 0.0), "size": point(0.012, 0.012, 0.012),
            "color": colour(0.8, 0.1, 0.6, memory_opacity(p.age_s, max_age_s))})
        })
        .collect();
    entity(t_ns, "world", "memory", json!({"spheres": spheres}))
}

/// The goal's entity: a sphere and its ±`box_m` square.
pub fn goal_entity(gx: f64, gy: f64, box_m: f64) -> Value {
    let green = colour(0.2, 0.7, 0.2, 1.0);
    let b = box_m;
    let square = [(-b, -b), (b, -b), (b, b), (-b, b), (-b, -b)]
        .map(|(dx, dy)| point(gx + dx, gy + dy, 0.001))
        .to_vec();
    let goal = json!({"spheres": [{"pose": at(gx, gy, 0.0, 0.0), "size": point(0.02, 0.02, 0.02), "color": green}],
        "lines": [line(square, 0.002, green)]});
    entity(0, "world", "goal", goal)
}

/// What `/robot/scene` shows of the robot at one instant.
pub struct RobotScene<'a> {
    /// d_0 … d_5, metres.
    pub distances: [f64; SENSOR_COUNT],
    /// The active target in `world`, and whether it is a temporary goal (avoiding).
    pub target: (f64, f64),
    pub avoiding: bool,
    /// The path so far in `world`, oldest first.
    pub path: &'a [(f64, f64)],
    /// The remembered obstacle points in `world` (empty where they are not known, as in the
    /// bridge's live view), and the age at which the memory forgets one, seconds.
    pub memory: &'a [MemoryPoint],
    pub memory_max_age_s: f64,
}

/// Body and IR rays in `base_link`, path and active target in `world`.
pub fn robot_scene(t_ns: u64, scene: &RobotScene<'_>, geometry: &RobotGeometry) -> Value {
    let r = geometry.sensor_ring_radius_m;
    let rays: Vec<Value> = (0..SENSOR_COUNT)
        .map(|i| {
            let (s, c) = SENSOR_ANGLES_RAD[i].sin_cos();
            let d = scene.distances[i];
            let c_ray =
                if d < RAY_HIT_BELOW_M { colour(0.9, 0.2, 0.1, 1.0) } else { colour(0.9, 0.7, 0.1, 0.6) };
            line(vec![point(r * c, r * s, 0.12), point((r + d) * c, (r + d) * s, 0.12)], 0.006, c_ray)
        })
        .collect();
    let body = json!({"cylinders": [{"pose": at(0.0, 0.0, 0.05, 0.0), "size": point(2.0 * geometry.body_radius_m, 2.0 * geometry.body_radius_m, 0.1),
        "bottom_scale": 1.0, "top_scale": 1.0, "color": colour(0.2, 0.4, 0.9, 0.6)}],
        "arrows": [{"pose": at(0.0, 0.0, 0.11, 0.0), "shaft_length": 0.1, "shaft_diameter": 0.01, "head_length": 0.03,
            "head_diameter": 0.03, "color": colour(0.1, 0.1, 0.1, 1.0)}],
        "lines": rays});
    let path: Vec<Value> = scene.path.iter().map(|&(x, y)| point(x, y, 0.002)).collect();
    let (tx, ty) = scene.target;
    let target = json!({"spheres": [{"pose": at(tx, ty, 0.05, 0.0), "size": point(0.04, 0.04, 0.04),
        "color": if scene.avoiding { colour(0.9, 0.1, 0.1, 0.9) } else { colour(0.2, 0.7, 0.2, 0.5) }}]});
    json!({"deletions": [], "entities": [
        entity(t_ns, "base_link", "robot", body),
        entity(t_ns, "world", "path", json!({"lines": [line(path, 0.005, colour(0.1, 0.5, 0.9, 1.0))]})),
        entity(t_ns, "world", "target", target),
        memory_entity(t_ns, scene.memory, scene.memory_max_age_s),
    ]})
}

/// The points where IR rays hit something, in `world`: the obstacles as the robot sees them
/// (the live view has no map of the world, only its sensors).
pub fn obstacles_seen(t_ns: u64, points: &[(f64, f64)]) -> Value {
    let grey = colour(0.5, 0.5, 0.5, 0.8);
    let spheres: Vec<Value> = points
        .iter()
        .map(|&(x, y)| json!({"pose": at(x, y, 0.05, 0.0), "size": point(0.015, 0.015, 0.015), "color": grey.clone()}))
        .collect();
    entity(t_ns, "world", "obstacles-seen", json!({"spheres": spheres}))
}

/// Whether an IR distance is a hit (something within the sensor's range).
pub fn is_hit(distance_m: f64) -> bool {
    distance_m < RAY_HIT_BELOW_M
}

#[cfg(test)]
mod tests {
    use super::*;
    use detour_core::sensor_health::SensorSet;

    fn view(clearance_m: Option<f64>) -> ControllerView {
        ControllerView {
            strategy: Strategy::Guarded,
            mode: Mode::FollowBoundary,
            follow_side: Some(Side::Right),
            remembered_points: 12,
            clearance_m,
            speed_scale: 0.4,
            vx_m_s: 0.1,
            vy_m_s: 0.2,
            omega_rad_s: 0.3,
            sensor_faults: SensorFaults { dead: SensorSet::EMPTY.with(2), stuck: SensorSet::EMPTY },
        }
    }

    #[test]
    fn the_controller_message_names_strategy_sub_mode_and_side_and_leaves_out_a_missing_clearance() {
        let message = controller(&view(Some(0.03)));
        assert_eq!(message["strategy"], "guarded");
        assert_eq!(message["mode"], "follow-boundary");
        assert_eq!(message["mode_value"], Mode::FollowBoundary as u32);
        assert_eq!(message["follow_side"], "right");
        assert_eq!(message["dead_sensors"], json!([2]));
        assert_eq!(message["stuck_sensors"], json!([]));
        assert_eq!(message["clearance_m"], 0.03);
        assert!(controller(&view(None)).get("clearance_m").is_none());
        let fields = schema("detour.Controller")["properties"].as_object().unwrap().clone();
        for key in message.as_object().unwrap().keys() {
            assert!(fields.contains_key(key), "{key} is in the schema");
        }
    }

    #[test]
    fn remembered_points_fade_with_age_but_never_vanish() {
        assert_eq!(memory_opacity(0.0, 5.0), 1.0);
        assert!(memory_opacity(2.5, 5.0) < 1.0 && memory_opacity(2.5, 5.0) > memory_opacity(5.0, 5.0));
        assert!((memory_opacity(9.0, 5.0) - 0.15).abs() < 1e-12);
    }
}
