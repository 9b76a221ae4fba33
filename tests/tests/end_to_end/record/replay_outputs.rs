//! `detour-sim replay --plot/--mcap`: the replayed run drawn and written as `detour-sim run`
//! draws and writes one, from what the record holds.

use std::collections::BTreeMap;

use detour_testkit::process::Sandbox;
use serde_json::Value;

use super::{record_a_run, replay, segments};

/// The messages of each topic of an MCAP file, as the `mcap` crate reads them.
fn topics(bytes: &[u8]) -> BTreeMap<String, Vec<Value>> {
    let mut topics: BTreeMap<String, Vec<Value>> = BTreeMap::new();
    for message in mcap::MessageStream::new(bytes).unwrap() {
        let message = message.unwrap();
        let value = if message.channel.message_encoding == "json" {
            serde_json::from_slice(&message.data).expect("every JSON message parses")
        } else {
            Value::Null
        };
        topics.entry(message.channel.topic.clone()).or_default().push(value);
    }
    topics
}

#[test]
fn a_replay_draws_and_writes_the_recorded_path_with_the_replayed_commands() {
    let sandbox = Sandbox::new("record-replay-outputs");
    record_a_run(&sandbox, 300);
    let (plot, mcap) = (sandbox.root.join("replay.svg"), sandbox.root.join("replay.mcap"));
    let (code, report) = replay(
        &sandbox,
        &sandbox.record_dir(),
        &["--plot", plot.to_str().unwrap(), "--mcap", mcap.to_str().unwrap()],
    );
    assert_eq!(code, 0, "{report}");

    let svg = std::fs::read_to_string(&plot).unwrap();
    assert!(svg.starts_with("<svg") && svg.trim_end().ends_with("</svg>"), "a whole SVG");
    for label in ["replay of record", "path: go-to-goal", "goal, ±1 cm box", "IR hits", "start"] {
        assert!(svg.contains(label), "the plot shows {label:?}");
    }

    let written = topics(&std::fs::read(&mcap).unwrap());
    let recorded = segments(&sandbox.record_dir()).iter().map(|p| topics(&std::fs::read(p).unwrap())).fold(
        BTreeMap::<String, Vec<Value>>::new(),
        |mut all, one| {
            one.into_iter().for_each(|(topic, values)| all.entry(topic).or_default().extend(values));
            all
        },
    );
    // One row per cycle at the recorded 100 Hz, from the first pose on: the recorded poses
    // and, with the replay equal, the recorded commands.
    let poses = |t: &BTreeMap<String, Vec<Value>>| -> Vec<(f64, f64)> {
        t["/robot/pose"]
            .iter()
            .map(|p| {
                (p["pose"]["position"]["x"].as_f64().unwrap(), p["pose"]["position"]["y"].as_f64().unwrap())
            })
            .collect()
    };
    let (drawn, received) = (poses(&written), poses(&recorded));
    assert!(drawn.len() > 250, "{} rows", drawn.len());
    assert!(drawn.iter().all(|p| received.contains(p)), "every row's pose is one the daemon received");
    assert_eq!(drawn.last(), received.last(), "the path ends where the record does");
    let wheels = |t: &BTreeMap<String, Vec<Value>>| -> Vec<Value> { t["/wheel_cmd"].clone() };
    let sent = wheels(&recorded);
    assert!(wheels(&written).iter().all(|w| sent.contains(w)), "the replayed commands are the recorded ones");
    let world = &written["/world"][0]["entities"];
    assert_eq!(world.as_array().unwrap().len(), 1, "the goal alone: a record holds no obstacles: {world}");
    for topic in ["/tf", "/robot/scene", "/controller"] {
        assert!(!written[topic].is_empty(), "{topic}");
    }
}
