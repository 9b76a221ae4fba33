//! The recorded run as MCAP, with Foxglove's well-known schemas (JSON encoding), so that it
//! opens in Foxglove with no set-up: the 3D panel shows the robot, its path, the obstacles,
//! the goal, the active (temporary) goal and the IR rays; the plot panel the wheel commands,
//! the mode and the loop statistics.
//!
//! | topic | schema | content |
//! |---|---|---|
//! | `/tf` | `foxglove.FrameTransform` | `world` → `base_link`, the ground-truth pose |
//! | `/robot/pose` | `foxglove.PoseInFrame` | the same pose in `world` |
//! | `/world` | `foxglove.SceneUpdate` | obstacles, goal and its ±1 cm box (once, at the start) |
//! | `/robot/scene` | `foxglove.SceneUpdate` | body, IR rays (`base_link`), path and active target (`world`) |
//! | `/wheel_cmd` | `detour.WheelCommand` | the three commanded wheel speeds, rad/s, and the mode |
//! | `/loop` | `detour.LoopStats` | deadline misses, lateness and execution p99 (live runs) |

use std::collections::BTreeMap;
use std::io::{BufWriter, Seek, Write};
use std::path::Path;

use detour_core::frames::{SENSOR_ANGLES_RAD, SENSOR_COUNT};
use detour_core::kinematics::RobotGeometry;
use serde_json::{Value, json};

use crate::record::Row;
use crate::scenario::Scenario;
use crate::simulation::GOAL_BOX_M;
use crate::world::Obstacle;

/// The topics of a recording: (topic, schema name).
pub const TOPICS: [(&str, &str); 6] = [
    ("/tf", "foxglove.FrameTransform"),
    ("/robot/pose", "foxglove.PoseInFrame"),
    ("/world", "foxglove.SceneUpdate"),
    ("/robot/scene", "foxglove.SceneUpdate"),
    ("/wheel_cmd", "detour.WheelCommand"),
    ("/loop", "detour.LoopStats"),
];

/// JSON schemas of the fields written (the subsets of Foxglove's schemas used here).
fn schema(name: &str) -> Value {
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
        _ => json!({
            "deadline_misses": {"type": "integer"}, "lateness_p99_us": {"type": "number"}, "execution_p99_us": {"type": "number"},
        }),
    };
    json!({"title": name, "type": "object", "properties": properties})
}

fn stamp(t_ns: u64) -> Value {
    json!({"sec": t_ns / 1_000_000_000, "nsec": t_ns % 1_000_000_000})
}

fn quaternion(theta: f64) -> Value {
    json!({"x": 0.0, "y": 0.0, "z": (theta / 2.0).sin(), "w": (theta / 2.0).cos()})
}

fn colour(r: f64, g: f64, b: f64, a: f64) -> Value {
    json!({"r": r, "g": g, "b": b, "a": a})
}

fn point(x: f64, y: f64, z: f64) -> Value {
    json!({"x": x, "y": y, "z": z})
}

fn at(x: f64, y: f64, z: f64, theta: f64) -> Value {
    json!({"position": point(x, y, z), "orientation": quaternion(theta)})
}

fn entity(t_ns: u64, frame: &str, id: &str, shapes: Value) -> Value {
    let mut e = json!({"timestamp": stamp(t_ns), "frame_id": frame, "id": id, "lifetime": {"sec": 0, "nsec": 0},
        "frame_locked": frame != "world", "metadata": []});
    for kind in ["arrows", "cubes", "spheres", "cylinders", "lines", "triangles", "texts", "models"] {
        e[kind] = shapes.get(kind).cloned().unwrap_or_else(|| json!([]));
    }
    e
}

fn line(points: Vec<Value>, thickness: f64, c: Value) -> Value {
    json!({"type": 0, "pose": at(0.0, 0.0, 0.0, 0.0), "thickness": thickness, "scale_invariant": false,
        "points": points, "color": c, "colors": [], "indices": []})
}

/// The static world: obstacles, goal and its ±1 cm box.
fn world_scene(scenario: &Scenario) -> Value {
    let grey = colour(0.5, 0.5, 0.5, 0.8);
    let entities: Vec<Value> = scenario
        .obstacles
        .iter()
        .enumerate()
        .map(|(i, o)| {
            let shapes = match *o {
                Obstacle::Circle { x, y, radius } => json!({"cylinders": [{"pose": at(x, y, 0.1, 0.0),
                    "size": point(2.0 * radius, 2.0 * radius, 0.2), "bottom_scale": 1.0, "top_scale": 1.0, "color": grey.clone()}]}),
                Obstacle::Box { x, y, width, height, angle } => json!({"cubes": [{"pose": at(x, y, 0.1, angle),
                    "size": point(width, height, 0.2), "color": grey.clone()}]}),
                Obstacle::Wall { x0, y0, x1, y1 } => {
                    json!({"lines": [line(vec![point(x0, y0, 0.05), point(x1, y1, 0.05)], 0.02, grey.clone())]})
                }
            };
            entity(0, "world", &format!("obstacle-{i}"), shapes)
        })
        .collect();
    let (gx, gy, b) = (scenario.goal.x, scenario.goal.y, GOAL_BOX_M);
    let green = colour(0.2, 0.7, 0.2, 1.0);
    let square = [(-b, -b), (b, -b), (b, b), (-b, b), (-b, -b)]
        .map(|(dx, dy)| point(gx + dx, gy + dy, 0.001))
        .to_vec();
    let goal = json!({"spheres": [{"pose": at(gx, gy, 0.0, 0.0), "size": point(0.02, 0.02, 0.02), "color": green}],
        "lines": [line(square, 0.002, green)]});
    let mut all = entities;
    all.push(entity(0, "world", "goal", goal));
    json!({"deletions": [], "entities": all})
}

/// Body and IR rays in `base_link`, path so far and active target in `world`.
fn robot_scene(t_ns: u64, rows: &[Row], geometry: &RobotGeometry) -> Value {
    let row = rows.last().expect("at least one row");
    let r = geometry.sensor_ring_radius_m;
    let rays: Vec<Value> = (0..SENSOR_COUNT)
        .map(|i| {
            let (s, c) = SENSOR_ANGLES_RAD[i].sin_cos();
            let d = row.distances[i];
            let hit = d < 0.399;
            let c_ray = if hit { colour(0.9, 0.2, 0.1, 1.0) } else { colour(0.9, 0.7, 0.1, 0.6) };
            line(vec![point(r * c, r * s, 0.12), point((r + d) * c, (r + d) * s, 0.12)], 0.006, c_ray)
        })
        .collect();
    let body = json!({"cylinders": [{"pose": at(0.0, 0.0, 0.05, 0.0), "size": point(2.0 * geometry.body_radius_m, 2.0 * geometry.body_radius_m, 0.1),
        "bottom_scale": 1.0, "top_scale": 1.0, "color": colour(0.2, 0.4, 0.9, 0.6)}],
        "arrows": [{"pose": at(0.0, 0.0, 0.11, 0.0), "shaft_length": 0.1, "shaft_diameter": 0.01, "head_length": 0.03,
            "head_diameter": 0.03, "color": colour(0.1, 0.1, 0.1, 1.0)}],
        "lines": rays});
    let path: Vec<Value> =
        rows.iter().step_by(10).chain(rows.last()).map(|r| point(r.pose.x, r.pose.y, 0.002)).collect();
    let target = json!({"spheres": [{"pose": at(row.target.x, row.target.y, 0.05, 0.0), "size": point(0.04, 0.04, 0.04),
        "color": if row.mode == detour_core::cycle::Mode::Avoid { colour(0.9, 0.1, 0.1, 0.9) } else { colour(0.2, 0.7, 0.2, 0.5) }}]});
    json!({"deletions": [], "entities": [
        entity(t_ns, "base_link", "robot", body),
        entity(t_ns, "world", "path", json!({"lines": [line(path, 0.005, colour(0.1, 0.5, 0.9, 1.0))]})),
        entity(t_ns, "world", "target", target),
    ]})
}

/// Writes a recording of `rows` (100 Hz) to `path`.
pub fn write(path: &Path, scenario: &Scenario, rows: &[Row], geometry: &RobotGeometry) -> Result<(), String> {
    let file = std::fs::File::create(path).map_err(|e| format!("cannot create {}: {e}", path.display()))?;
    write_to(BufWriter::new(file), scenario, rows, geometry)
        .map_err(|e| format!("cannot write {}: {e}", path.display()))
}

fn write_to<W: Write + Seek>(
    out: W,
    scenario: &Scenario,
    rows: &[Row],
    geometry: &RobotGeometry,
) -> mcap::McapResult<()> {
    let mut writer = mcap::Writer::new(out)?;
    let mut channels = BTreeMap::new();
    for (topic, name) in TOPICS {
        let schema_id = writer.add_schema(name, "jsonschema", schema(name).to_string().as_bytes())?;
        channels.insert(topic, writer.add_channel(schema_id, topic, "json", &BTreeMap::new())?);
    }
    let mut sequence = 0u32;
    let mut emit = |writer: &mut mcap::Writer<W>, topic: &str, t_ns: u64, message: Value| {
        sequence += 1;
        let header = mcap::records::MessageHeader {
            channel_id: channels[topic],
            sequence,
            log_time: t_ns,
            publish_time: t_ns,
        };
        writer.write_to_known_channel(&header, message.to_string().as_bytes())
    };
    emit(&mut writer, "/world", 0, world_scene(scenario))?;
    for (i, row) in rows.iter().enumerate() {
        let t = (row.time_s * 1e9).round() as u64;
        let (x, y, theta) = (row.pose.x, row.pose.y, row.pose.theta);
        emit(
            &mut writer,
            "/tf",
            t,
            json!({"timestamp": stamp(t), "parent_frame_id": "world", "child_frame_id": "base_link",
            "translation": point(x, y, 0.0), "rotation": quaternion(theta)}),
        )?;
        emit(
            &mut writer,
            "/robot/pose",
            t,
            json!({"timestamp": stamp(t), "frame_id": "world", "pose": at(x, y, 0.0, theta)}),
        )?;
        let [w0, w1, w2] = row.wheels;
        emit(
            &mut writer,
            "/wheel_cmd",
            t,
            json!({"wheel0_rad_s": w0, "wheel1_rad_s": w1, "wheel2_rad_s": w2,
            "mode": row.mode.name(), "mode_value": row.mode as u32}),
        )?;
        if let Some(stats) = row.loop_stats {
            emit(
                &mut writer,
                "/loop",
                t,
                json!({"deadline_misses": stats.deadline_misses,
                "lateness_p99_us": stats.lateness_p99_ns as f64 / 1e3, "execution_p99_us": stats.execution_p99_ns as f64 / 1e3}),
            )?;
        }
        // The scene at 5 Hz with the path at 10 Hz resolution: enough to follow, and the file
        // stays a few MB (each scene carries the whole path so far).
        if i % 20 == 0 || i + 1 == rows.len() {
            emit(&mut writer, "/robot/scene", t, robot_scene(t, &rows[..=i], geometry))?;
        }
    }
    writer.finish()?;
    Ok(())
}
