//! The sweep's in-process runs against the real two-process runs, and MCAP recordings.

use std::collections::BTreeMap;
use std::path::PathBuf;
use std::process::Stdio;
use std::time::Duration;

use detour_testkit::process::{Sandbox, TestSandbox, exit_code, last_json_line, repo_root, take_charge};

/// A sweep seed (default sweep file) whose scenario has obstacles and is reached.
const REACHED_SEED: u64 = 1_000_007;

fn emit(sandbox: &Sandbox, seed: u64) -> PathBuf {
    let output = sandbox.command("detour-sim").args(["sweep", "--emit", &seed.to_string()]).output().unwrap();
    assert!(output.status.success(), "{}", String::from_utf8_lossy(&output.stderr));
    let path = sandbox.root.join(format!("sweep-{seed}.toml"));
    std::fs::write(&path, &output.stdout).unwrap();
    path
}

fn run(sandbox: &Sandbox, args: &[&str]) -> serde_json::Value {
    let mut command = sandbox.command("detour-sim");
    command.arg("run").args(args).arg("--json").stdout(Stdio::piped()).stderr(Stdio::piped());
    let output = take_charge(command.spawn().unwrap()).wait_with_timeout(Duration::from_secs(120)).unwrap();
    last_json_line(&output)
}

#[test]
fn a_seed_ends_the_same_in_process_and_through_the_real_daemon() {
    let sandbox = Sandbox::new("seed-replay");
    let scenario = emit(&sandbox, REACHED_SEED);
    let text = std::fs::read_to_string(&scenario).unwrap();
    assert!(text.contains("[[obstacles]]"), "the seed's scenario has obstacles:\n{text}");
    let path = scenario.to_str().unwrap();
    let in_process = run(&sandbox, &[path, "--in-process"]);
    let daemon = sandbox.daemon(&[]);
    let two_process = run(&sandbox, &[path, "--namespace", &sandbox.namespace]);
    assert_eq!(exit_code(daemon.stop().unwrap().status), 0);
    assert_eq!(in_process["outcome"], "reached", "{in_process}");
    assert_eq!(
        two_process["outcome"], in_process["outcome"],
        "in-process {in_process}\ntwo-process {two_process}"
    );
    let gap = |k: &str| (in_process[k].as_f64().unwrap() - two_process[k].as_f64().unwrap()).abs();
    assert!(
        gap("final_x") < 0.005 && gap("final_y") < 0.005,
        "in-process {in_process}\ntwo-process {two_process}"
    );
}

#[test]
fn a_recording_has_every_channel_with_its_schema_and_messages() {
    let sandbox = Sandbox::new("mcap");
    let (mcap, csv) = (sandbox.root.join("run.mcap"), sandbox.root.join("run.csv"));
    let daemon = sandbox.daemon(&[]);
    let scenario = repo_root().join("scenarios/lab-demo-obstacle.toml");
    let report = run(
        &sandbox,
        &[
            scenario.to_str().unwrap(),
            "--namespace",
            &sandbox.namespace,
            "--mcap",
            mcap.to_str().unwrap(),
            "--record",
            csv.to_str().unwrap(),
        ],
    );
    assert_eq!(exit_code(daemon.stop().unwrap().status), 0);
    assert_eq!(report["outcome"], "reached");
    let bytes = std::fs::read(&mcap).unwrap();
    let mut counts: BTreeMap<String, (String, usize)> = BTreeMap::new();
    for message in mcap::MessageStream::new(&bytes).unwrap() {
        let message = message.unwrap();
        let schema = message.channel.schema.as_ref().map(|s| s.name.clone()).unwrap_or_default();
        assert_eq!(message.channel.message_encoding, "json");
        serde_json::from_slice::<serde_json::Value>(&message.data).expect("every message is JSON");
        counts.entry(message.channel.topic.clone()).or_insert((schema, 0)).1 += 1;
    }
    let rows = (report["time_s"].as_f64().unwrap() * 100.0) as usize; // recorded at 100 Hz
    let expect = |topic: &str, schema: &str| {
        let (s, n) = counts.get(topic).unwrap_or_else(|| panic!("no {topic} in {counts:?}"));
        assert_eq!(s, schema, "{topic}");
        *n
    };
    assert!(expect("/tf", "foxglove.FrameTransform").abs_diff(rows) <= 2, "{counts:?}");
    assert!(expect("/robot/pose", "foxglove.PoseInFrame").abs_diff(rows) <= 2);
    assert!(expect("/wheel_cmd", "detour.WheelCommand").abs_diff(rows) <= 2);
    assert_eq!(expect("/world", "foxglove.SceneUpdate"), 1);
    assert!(expect("/robot/scene", "foxglove.SceneUpdate").abs_diff(rows / 20) <= 2);
    // The daemon's status messages (10 a second), each once, at the time it arrived.
    let reports = expect("/controller", "detour.Controller");
    assert!((rows / 20..=rows / 5).contains(&reports), "{reports} reports in {rows} rows");
    assert_eq!(expect("/loop", "detour.LoopStats"), reports, "the loop's health comes with each");
    let times: Vec<u64> = mcap::MessageStream::new(&bytes)
        .unwrap()
        .map(Result::unwrap)
        .filter(|m| m.channel.topic == "/controller")
        .map(|m| m.log_time)
        .collect();
    assert!(times.windows(2).all(|w| w[0] < w[1]), "each report once: {times:?}");
    // The CSV's rows repeat the newest status, and say how old it is.
    let text = std::fs::read_to_string(&csv).unwrap();
    let ages: Vec<f64> =
        text.lines().skip(1).filter_map(|l| l.rsplit(',').next().unwrap().parse().ok()).collect();
    assert!(ages.len() > rows * 9 / 10, "{} ages in {rows} rows", ages.len());
    assert!(ages.iter().all(|a| (0.0..1.0).contains(a)), "{ages:?}");
    assert!(ages.iter().filter(|a| **a > 0.0).count() > ages.len() / 2, "{ages:?}");
}

/// The messages of `topic` in an MCAP file, decoded.
fn messages(bytes: &[u8], topic: &str) -> Vec<serde_json::Value> {
    mcap::MessageStream::new(bytes)
        .unwrap()
        .map(Result::unwrap)
        .filter(|m| m.channel.topic == topic)
        .map(|m| serde_json::from_slice(&m.data).unwrap())
        .collect()
}

#[test]
fn a_recording_names_the_strategy_its_sub_modes_and_shows_the_remembered_points() {
    let sandbox = Sandbox::new("mcap-guarded");
    let (mcap, csv) = (sandbox.root.join("run.mcap"), sandbox.root.join("run.csv"));
    let scenario = repo_root().join("scenarios/lab-demo-obstacle.toml");
    let report = run(
        &sandbox,
        &[
            scenario.to_str().unwrap(),
            "--in-process",
            "--mcap",
            mcap.to_str().unwrap(),
            "--record",
            csv.to_str().unwrap(),
        ],
    );
    assert_eq!(report["outcome"], "reached", "{report}");
    let bytes = std::fs::read(&mcap).unwrap();
    let controller = messages(&bytes, "/controller");
    assert!(controller.iter().all(|c| c["strategy"] == "guarded"), "{:?}", controller.first());
    let modes: std::collections::BTreeSet<&str> =
        controller.iter().map(|c| c["mode"].as_str().unwrap()).collect();
    assert!(modes.contains("scan") && modes.contains("go-to-goal"), "{modes:?}");
    assert!(controller.iter().any(|c| c["remembered_points"].as_u64().unwrap() > 0));
    assert!(controller.iter().any(|c| c["clearance_m"].is_number()));
    let remembered = messages(&bytes, "/robot/scene").iter().any(|scene| {
        scene["entities"]
            .as_array()
            .unwrap()
            .iter()
            .any(|e| e["id"] == "memory" && !e["spheres"].as_array().unwrap().is_empty())
    });
    assert!(remembered, "some scene shows remembered points");
    let text = std::fs::read_to_string(&csv).unwrap();
    let header: Vec<&str> = text.lines().next().unwrap().split(',').collect();
    let column = header.iter().position(|h| *h == "strategy").expect("a strategy column");
    assert!(text.lines().skip(1).all(|l| l.split(',').nth(column) == Some("guarded")));
}
