//! The Python driver of `examples/python/` against the real daemon, and its ctypes layout
//! against the Rust one.

use std::mem::{align_of, offset_of, size_of};
use std::path::PathBuf;
use std::process::{Command, Stdio};
use std::sync::Mutex;
use std::time::Duration;

use detour_interface::messages::{DaemonStatus, DurationStats, Goal, IrSample, PoseSample, WheelCommand};
use detour_testkit::process::{Sandbox, TestSandbox, exit_code, last_json_line, repo_root};
use serde_json::{Value, json};

/// `{"size": …, "align": …, "fields": {name: offset}}` of a Rust payload.
macro_rules! layout {
    ($t:ty { $($field:ident),* }) => {{
        let fields: serde_json::Map<String, Value> =
            [$((stringify!($field).to_owned(), json!(offset_of!($t, $field)))),*].into_iter().collect();
        json!({ "size": size_of::<$t>(), "align": align_of::<$t>(), "fields": fields })
    }};
}

fn rust_layout() -> Value {
    json!({
        "IrSample": layout!(IrSample { seq, timestamp_ns, raw, reserved }),
        "PoseSample": layout!(PoseSample { seq, timestamp_ns, x, y, theta }),
        "Goal": layout!(Goal { seq, timestamp_ns, x, y }),
        "WheelCommand": layout!(WheelCommand { seq, timestamp_ns, wheel_rad_s, ir_seq, ir_timestamp_ns, pose_seq, pose_timestamp_ns, mode, reserved }),
        "DurationStats": layout!(DurationStats { min_ns, mean_ns, p50_ns, p99_ns, p999_ns, max_ns }),
        "DaemonStatus": layout!(DaemonStatus {
            seq, timestamp_ns, mode, has_goal, goal_x, goal_y, target_x, target_y, rho, alpha, goal_distance_m, v, omega,
            min_distance_m, period_ns, cycles, uptime_ns, missed_releases, deadline_misses, lateness, execution,
            ir_age_ns, pose_age_ns, rejected_ir, rejected_pose, rejected_goal, stale_events, strategy, follow_side,
            remembered_points, has_clearance, clearance_m, speed_scale, vx_m_s, vy_m_s, record_state, dead_sensors, stuck_sensors,
            record_dropped
        }),
    })
}

#[test]
fn python_structs_match_the_rust_layout_byte_for_byte() {
    let output = Command::new("python3")
        .arg(repo_root().join("examples/python/detour_messages.py"))
        .arg("--layout")
        .output()
        .expect("python3 is installed");
    assert!(output.status.success(), "{}", String::from_utf8_lossy(&output.stderr));
    let python: Value = serde_json::from_slice(&output.stdout).expect("the layout is JSON");
    assert_eq!(python, rust_layout());
}

#[test]
fn python_enums_carry_the_rust_wire_values() {
    use detour_core::avoidance::Strategy;
    use detour_interface::messages::{
        FOLLOW_SIDE_LEFT, FOLLOW_SIDE_NONE, FOLLOW_SIDE_RIGHT, RECORD_OFF, RECORD_ON, RECORD_STOPPED,
    };
    use detour_interface::mode::Mode;
    let output = Command::new("python3")
        .arg(repo_root().join("examples/python/detour_messages.py"))
        .arg("--enums")
        .output()
        .expect("python3 is installed");
    assert!(output.status.success(), "{}", String::from_utf8_lossy(&output.stderr));
    let python: Value = serde_json::from_slice(&output.stdout).expect("the enums are JSON");
    let upper = |name: &str| name.to_uppercase().replace('-', "_");
    let modes: serde_json::Map<String, Value> =
        Mode::ALL.iter().map(|m| (upper(m.name()), json!(*m as u32))).collect();
    let strategies: serde_json::Map<String, Value> =
        Strategy::ALL.iter().map(|s| (upper(s.name()), json!(*s as u32))).collect();
    let sides = json!({"NONE": FOLLOW_SIDE_NONE, "LEFT": FOLLOW_SIDE_LEFT, "RIGHT": FOLLOW_SIDE_RIGHT});
    let record = json!({"OFF": RECORD_OFF, "ON": RECORD_ON, "STOPPED": RECORD_STOPPED});
    assert_eq!(
        python,
        json!({"Mode": modes, "Strategy": strategies, "FollowSide": sides, "RecordState": record})
    );
}

#[test]
fn python_channels_carry_the_rust_service_names_and_qos() {
    use detour_interface::ipc::{CHANNELS, EVENT_QOS};
    let output = Command::new("python3")
        .arg(repo_root().join("examples/python/detour_messages.py"))
        .arg("--channels")
        .output()
        .expect("python3 is installed");
    assert!(output.status.success(), "{}", String::from_utf8_lossy(&output.stderr));
    let python: Value = serde_json::from_slice(output.stdout.split(|b| *b == b'\n').next().unwrap()).unwrap();
    for channel in CHANNELS {
        let (qos, ns) = (channel.qos(), "<namespace>");
        let entry = &python[channel.name()];
        assert_eq!(entry["service"], json!(channel.service_name(ns)), "{entry}");
        assert_eq!(
            [
                &entry["max_publishers"],
                &entry["max_subscribers"],
                &entry["history_size"],
                &entry["subscriber_max_buffer_size"]
            ],
            [
                &json!(qos.max_publishers),
                &json!(qos.max_subscribers),
                &json!(qos.history_size),
                &json!(qos.subscriber_buffer_size)
            ],
            "{entry}"
        );
        let event = json!({
            "service": channel.event_service_name(ns),
            "max_notifiers": EVENT_QOS.max_notifiers,
            "max_listeners": EVENT_QOS.max_listeners,
        });
        assert_eq!(entry["event"], event, "{entry}");
    }
}

/// A virtual environment with the iceoryx2 Python package and PyPI's `mcap` (a reader of the
/// daemon's record, and no dependency of the driver), made once under `target/`.
fn python_with_iceoryx2() -> PathBuf {
    static MADE: Mutex<()> = Mutex::new(());
    let _once = MADE.lock().unwrap();
    let target =
        detour_testkit::process::binary("detourd").parent().and_then(|p| p.parent()).unwrap().to_path_buf();
    let venv = target.join("py-venv");
    let python = venv.join("bin/python");
    let ready = |python: &PathBuf| {
        Command::new(python)
            .args(["-c", "import iceoryx2, mcap, zstandard"])
            .status()
            .is_ok_and(|s| s.success())
    };
    if !ready(&python) {
        let made =
            Command::new("python3").arg("-m").arg("venv").arg(&venv).status().expect("python3 -m venv");
        assert!(made.success(), "cannot create {} (apt-get install python3-venv)", venv.display());
        let installed = Command::new(venv.join("bin/pip"))
            .args(["install", "--quiet", "-r"])
            .arg(repo_root().join("examples/python/requirements.txt"))
            .status()
            .expect("pip runs");
        assert!(installed.success(), "pip could not install examples/python/requirements.txt");
        let installed = Command::new(venv.join("bin/pip"))
            .args(["install", "--quiet", "mcap==1.6.0", "zstandard==0.26.0"])
            .status()
            .expect("pip runs");
        assert!(installed.success(), "pip could not install mcap and zstandard");
    }
    assert!(ready(&python), "iceoryx2, mcap or zstandard does not import in {}", venv.display());
    python
}

#[test]
fn the_python_driver_reaches_the_demo_goal_through_the_real_daemon() {
    let python = python_with_iceoryx2();
    let sandbox = Sandbox::new("python-driver");
    let daemon = sandbox.daemon(&[]);
    let mut command = Command::new(&python);
    command
        .arg(repo_root().join("examples/python/driver.py"))
        .args(["--namespace", &sandbox.namespace, "--json"])
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped());
    sandbox.apply(&mut command);
    let child = command.spawn().expect("the driver starts");
    let output =
        detour_testkit::process::take_charge(child).wait_with_timeout(Duration::from_secs(90)).unwrap();
    let report = last_json_line(&output);
    assert_eq!(report["outcome"], "reached", "{report}\n{}", String::from_utf8_lossy(&output.stderr));
    assert_eq!(exit_code(output.status), 0);
    let (x, y) = (report["final_x"].as_f64().unwrap(), report["final_y"].as_f64().unwrap());
    assert!((x - 0.7).abs() <= 0.01 && (y - 1.0).abs() <= 0.01, "according to the Python side: {report}");
    assert_eq!(exit_code(daemon.stop().unwrap().status), 0);
    assert_eq!(sandbox.shm_objects(), Vec::<String>::new());

    // The daemon's record of the run replays equal, and PyPI's `mcap` reads it.
    let replay =
        sandbox.command("detour-sim").arg("replay").arg(sandbox.record_dir()).arg("--json").output().unwrap();
    let replayed = last_json_line(&replay);
    assert_eq!(exit_code(replay.status), 0, "{replayed}");
    let cycles = replayed["cycles_compared"].as_u64().unwrap();
    assert!(cycles > 100, "{replayed}");
    let topics = topics_read_by_pypi_mcap(&python, &sandbox.record_dir());
    assert_eq!(topics["/record/cycle"], json!(cycles), "{topics}");
    for topic in ["/record/start", "/record/ir", "/record/pose", "/tf", "/wheel_cmd", "/cycle", "/events"] {
        assert!(topics[topic].as_u64().unwrap() > 0, "{topic}: {topics}");
    }
}

/// The message count of each topic of the segments in `dir`, as PyPI's `mcap` reads them.
fn topics_read_by_pypi_mcap(python: &std::path::Path, dir: &std::path::Path) -> Value {
    const COUNT: &str = r#"
import json, sys
from mcap.reader import make_reader
counts = {}
for path in sys.argv[1:]:
    with open(path, "rb") as f:
        for _, channel, _ in make_reader(f).iter_messages():
            counts[channel.topic] = counts.get(channel.topic, 0) + 1
print(json.dumps(counts))
"#;
    let mut segments: Vec<PathBuf> = std::fs::read_dir(dir).unwrap().map(|e| e.unwrap().path()).collect();
    segments.sort();
    let output = Command::new(python).args(["-c", COUNT]).args(&segments).output().expect("python runs");
    assert!(output.status.success(), "{}", String::from_utf8_lossy(&output.stderr));
    serde_json::from_slice(&output.stdout).expect("the counts are JSON")
}
