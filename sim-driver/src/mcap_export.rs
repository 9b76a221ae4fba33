//! The recorded run as MCAP, with Foxglove's well-known schemas (JSON encoding), so that it
//! opens in Foxglove with no set-up: the 3D panel shows the robot, its path, the obstacles,
//! the goal, the active (temporary) goal and the IR rays; the plot panel the wheel commands,
//! the mode and the loop statistics.
//!
//! The topics and their schemas are `detour_viz`'s (shared with `detour-bridge --foxglove`);
//! here `/tf` and `/robot/pose` carry the ground-truth pose, `/world` the scenario's obstacles
//! and goal at the start and, with moving obstacles, where those are at 10 Hz (each replaces
//! its entity), `/loop` the daemon's statistics of live runs, `/controller` the strategy and its
//! sub-mode with the safety layer's figures, and `/robot/scene` also the remembered obstacle
//! points (a live run's as reconstructed by [`crate::shadow`]). Two topics of the simulator's
//! own: `/robot/odometry` (`foxglove.PoseInFrame`), the pose the robot believes, and
//! `/contacts` (`detour.Contacts`), the contacts with moving obstacles so far, at each change.

use std::collections::BTreeMap;
use std::io::{BufWriter, Seek, Write};
use std::path::{Path, PathBuf};

use detour_core::kinematics::RobotGeometry;
use detour_interface::mode::Mode;
use detour_record::json_channel;
use detour_viz::{RobotScene, TOPICS, at, colour, entity, goal_entity, line, point, schema};
use serde_json::{Value, json};

use crate::map::RunMap;
use crate::record::{Recorder, Row};
use crate::scenario::Scenario;
use crate::simulation::GOAL_BOX_M;
use crate::world::{Obstacle, WorldObstacle};

/// Obstacle `i` as a scene entity at `t_ns`: standing ones grey, moving ones orange.
fn obstacle_entity(t_ns: u64, i: usize, o: &Obstacle, moving: bool) -> Value {
    let c = if moving { colour(0.9, 0.5, 0.1, 0.9) } else { colour(0.5, 0.5, 0.5, 0.8) };
    let shapes = match *o {
        Obstacle::Circle { x, y, radius } => json!({"cylinders": [{"pose": at(x, y, 0.1, 0.0),
            "size": point(2.0 * radius, 2.0 * radius, 0.2), "bottom_scale": 1.0, "top_scale": 1.0, "color": c}]}),
        Obstacle::Box { x, y, width, height, angle } => json!({"cubes": [{"pose": at(x, y, 0.1, angle),
            "size": point(width, height, 0.2), "color": c}]}),
        Obstacle::Wall { x0, y0, x1, y1 } => {
            json!({"lines": [line(vec![point(x0, y0, 0.05), point(x1, y1, 0.05)], 0.02, c)]})
        }
    };
    entity(t_ns, "world", &format!("obstacle-{i}"), shapes)
}

/// The world at the start: obstacles, goal and its ±1 cm box.
fn world_scene(map: &RunMap<'_>) -> Value {
    let mut all: Vec<Value> = map
        .obstacles
        .iter()
        .enumerate()
        .map(|(i, o)| obstacle_entity(0, i, &o.shape, o.motion.is_some()))
        .collect();
    all.extend(map.goal.map(|(x, y)| goal_entity(x, y, GOAL_BOX_M)));
    json!({"deletions": [], "entities": all})
}

/// The moving obstacles where they are at row `i`.
fn moving_scene(t_ns: u64, obstacles: &[WorldObstacle], recorder: &Recorder, i: usize) -> Value {
    let entities: Vec<Value> = recorder
        .moving
        .iter()
        .zip(recorder.moving_at(i))
        .map(|(&k, now)| {
            let spec = &obstacles[k];
            obstacle_entity(t_ns, k, &spec.shape.translated(now - spec.shape.reference()), true)
        })
        .collect();
    json!({"deletions": [], "entities": entities})
}

const CONTACTS_SCHEMA: &str = "detour.Contacts";
const ODOMETRY_TOPIC: &str = "/robot/odometry";
const CONTACTS_TOPIC: &str = "/contacts";

/// Body and IR rays in `base_link`, path so far (at 10 Hz), active target and remembered
/// points in `world`.
fn robot_scene(t_ns: u64, recorder: &Recorder, rows: &[Row], geometry: &RobotGeometry) -> Value {
    let row = rows.last().expect("at least one row");
    let path: Vec<(f64, f64)> =
        rows.iter().step_by(10).chain(rows.last()).map(|r| (r.pose.x, r.pose.y)).collect();
    let scene = RobotScene {
        distances: row.distances,
        target: (row.target.x, row.target.y),
        avoiding: matches!(row.mode, Mode::Avoid | Mode::Escape | Mode::FollowBoundary),
        path: &path,
        memory: recorder.memory_at(row.time_s),
        memory_max_age_s: recorder.memory_max_age_s,
    };
    detour_viz::robot_scene(t_ns, &scene, geometry)
}

/// Writes a recording of the recorder's rows (100 Hz) and memory to `path`.
pub fn write(
    path: &Path,
    scenario: &Scenario,
    recorder: &Recorder,
    geometry: &RobotGeometry,
) -> Result<(), McapError> {
    write_map(path, &RunMap::of_scenario(scenario), recorder, geometry)
}

/// Writes the rows of `recorder` on `map` to `path` (the map's obstacles and goal on `/world`).
pub fn write_map(
    path: &Path,
    map: &RunMap<'_>,
    recorder: &Recorder,
    geometry: &RobotGeometry,
) -> Result<(), McapError> {
    let file = std::fs::File::create(path)
        .map_err(|source| McapError::Create { path: path.to_path_buf(), source })?;
    write_to(BufWriter::new(file), map, recorder, geometry)
        .map_err(|source| McapError::Write { path: path.to_path_buf(), source })
}

/// Why an MCAP file could not be written.
#[derive(Debug, thiserror::Error)]
pub enum McapError {
    #[error("cannot create {path}: {source}; check that its directory exists and is writable")]
    Create { path: PathBuf, source: std::io::Error },
    #[error("cannot write {path}: {source}")]
    Write { path: PathBuf, source: mcap::McapError },
}

fn write_to<W: Write + Seek>(
    out: W,
    map: &RunMap<'_>,
    recorder: &Recorder,
    geometry: &RobotGeometry,
) -> mcap::McapResult<()> {
    let rows = &recorder.rows;
    let mut writer = mcap::Writer::new(out)?;
    let mut channels = BTreeMap::new();
    for (topic, name) in TOPICS {
        channels.insert(topic, json_channel::add(&mut writer, topic, name, &schema(name))?);
    }
    let contacts_schema = json!({"type": "object", "properties": {
        "contacts_at_fault": {"type": "integer"}, "contacts_struck": {"type": "integer"}}});
    let extra = [
        (ODOMETRY_TOPIC, "foxglove.PoseInFrame", schema("foxglove.PoseInFrame")),
        (CONTACTS_TOPIC, CONTACTS_SCHEMA, contacts_schema),
    ];
    for (topic, name, body) in extra {
        channels.insert(topic, json_channel::add(&mut writer, topic, name, &body)?);
    }
    let mut sequence = 0u32;
    let mut emit = |writer: &mut mcap::Writer<W>, topic: &str, t_ns: u64, message: Value| {
        sequence += 1;
        json_channel::write(writer, channels[topic], sequence, t_ns, message.to_string().as_bytes())
    };
    emit(&mut writer, "/world", 0, world_scene(map))?;
    let mut last_report: Option<f64> = None;
    let mut last_contacts = None;
    for (i, row) in rows.iter().enumerate() {
        let t = (row.time_s * 1e9).round() as u64;
        emit(&mut writer, "/tf", t, detour_viz::frame_transform(t, &row.pose))?;
        emit(&mut writer, "/robot/pose", t, detour_viz::pose_in_frame(t, &row.pose))?;
        emit(&mut writer, ODOMETRY_TOPIC, t, detour_viz::pose_in_frame(t, &row.odometry))?;
        let contacts = (row.contacts_at_fault, row.contacts_struck);
        if last_contacts != Some(contacts) {
            let message = json!({"contacts_at_fault": contacts.0, "contacts_struck": contacts.1});
            emit(&mut writer, CONTACTS_TOPIC, t, message)?;
            last_contacts = Some(contacts);
        }
        if !recorder.moving.is_empty() && (i % 10 == 0 || i + 1 == rows.len()) {
            emit(&mut writer, "/world", t, moving_scene(t, map.obstacles, recorder, i))?;
        }
        emit(&mut writer, "/wheel_cmd", t, detour_viz::wheel_command(row.wheels, row.mode))?;
        // Each report once, at the time it was made (a live run's rows repeat the daemon's
        // newest status between two), with the loop's health reported with it.
        if let Some(reported) = row.controller
            && last_report.is_none_or(|last| reported.at_s > last)
        {
            let at = (reported.at_s * 1e9).round() as u64;
            emit(&mut writer, "/controller", at, detour_viz::controller(&reported.view))?;
            if let Some(stats) = reported.loop_stats {
                let message = detour_viz::loop_stats(
                    stats.deadline_misses,
                    stats.lateness_p99_ns,
                    stats.execution_p99_ns,
                );
                emit(&mut writer, "/loop", at, message)?;
            }
            last_report = Some(reported.at_s);
        }
        // The scene at 5 Hz with the path at 10 Hz resolution: enough to follow, and the file
        // stays a few MB (each scene carries the whole path so far).
        if i % 20 == 0 || i + 1 == rows.len() {
            emit(&mut writer, "/robot/scene", t, robot_scene(t, recorder, &rows[..=i], geometry))?;
        }
    }
    writer.finish()?;
    Ok(())
}
