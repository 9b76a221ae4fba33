//! The record's viewing channels: Foxglove's schemas (JSON), beside the raw ones, so that a
//! segment opens in Foxglove as it is. The topics and messages are `detour_viz`'s, as in the
//! simulator's recordings; `/cycle` and `/events` are the record's own.

use detour_core::frames::Pose;
use detour_interface::mode::Mode;
use detour_viz::ControllerView;
use serde_json::{Value, json};

use crate::record::{CycleRecord, Record};

pub const CYCLE_TOPIC: &str = "/cycle";
pub const EVENTS_TOPIC: &str = "/events";

/// The viewing channels: (topic, schema name, schema).
pub fn topics() -> Vec<(&'static str, &'static str, Value)> {
    let viz = ["/tf", "/robot/pose", "/wheel_cmd", "/controller", "/loop"];
    let mut topics: Vec<_> = detour_viz::TOPICS
        .iter()
        .filter(|(topic, _)| viz.contains(topic))
        .map(|&(topic, name)| (topic, name, detour_viz::schema(name)))
        .collect();
    let number = json!({"type": "number"});
    let integer = json!({"type": "integer"});
    let cycle = json!({"title": "detour.Cycle", "type": "object", "properties": {
        "release_ns": integer, "lateness_us": number, "execution_us": number, "skipped": integer,
        "mode": {"type": "string"}, "mode_value": integer,
        "min_distance_m": number, "clearance_m": number, "speed_scale": number}});
    topics.push((CYCLE_TOPIC, "detour.Cycle", cycle));
    let time = json!({"type": "object", "properties": {"sec": integer, "nsec": integer}});
    let log = json!({"title": "foxglove.Log", "type": "object", "properties": {
        "timestamp": time, "level": integer, "message": {"type": "string"}, "name": {"type": "string"},
        "file": {"type": "string"}, "line": integer}});
    topics.push((EVENTS_TOPIC, "foxglove.Log", log));
    topics
}

/// The viewing messages of `record`: (topic, log time, message).
pub fn messages(record: &Record) -> Vec<(&'static str, u64, Value)> {
    match record {
        Record::Pose { received_ns, sample } => {
            let pose = Pose::new(sample.x, sample.y, sample.theta);
            vec![
                ("/tf", *received_ns, detour_viz::frame_transform(*received_ns, &pose)),
                ("/robot/pose", *received_ns, detour_viz::pose_in_frame(*received_ns, &pose)),
            ]
        }
        Record::Command(c) => {
            let mode = Mode::from_wire(c.mode).unwrap_or_default();
            vec![("/wheel_cmd", c.timestamp_ns, detour_viz::wheel_command(c.wheel_rad_s, mode))]
        }
        Record::Status(s) => {
            let t = s.timestamp_ns;
            let stats = detour_viz::loop_stats(s.deadline_misses, s.lateness.p99_ns, s.execution.p99_ns);
            let controller =
                ControllerView::from_status(s).map(|view| ("/controller", t, detour_viz::controller(&view)));
            controller.into_iter().chain([("/loop", t, stats)]).collect()
        }
        Record::Cycle(c) => vec![(CYCLE_TOPIC, c.timing.wake_ns, cycle(c))],
        Record::Ir { .. } | Record::Goal { .. } => Vec::new(),
    }
}

fn cycle(c: &CycleRecord) -> Value {
    let t = c.timing;
    let mut message = json!({"release_ns": t.release_ns,
        "lateness_us": t.wake_ns.saturating_sub(t.release_ns) as f64 / 1e3,
        "execution_us": t.done_ns.saturating_sub(t.wake_ns) as f64 / 1e3, "skipped": t.skipped,
        "mode": c.mode.name(), "mode_value": c.mode as u32});
    if let Some(s) = c.safety {
        message["min_distance_m"] = json!(s.min_distance_m);
        message["speed_scale"] = json!(s.speed_scale);
        if let Some(clearance) = s.clearance_m {
            message["clearance_m"] = json!(clearance);
        }
    }
    message
}

/// Foxglove's log levels.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Level {
    Info = 2,
    Warning = 3,
    Error = 4,
}

/// An `/events` message.
pub fn event(t_ns: u64, level: Level, message: &str) -> Value {
    json!({"timestamp": detour_viz::stamp(t_ns), "level": level as u8, "message": message, "name": "detourd",
        "file": "", "line": 0})
}
