//! The daemon's record through the real processes: `detourd` driven by `detour-sim`, its
//! record replayed by `detour-sim replay` and compared cycle by cycle; a daemon killed mid-run,
//! a record directory held to its bound, and a disk that fills up.

use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};
use std::time::Duration;

use detour_interface::ipc::RECORD_DIR_ENV;
use detour_interface::messages::{RECORD_OFF, RECORD_STOPPED};
use detour_interface::mode::Mode;
use detour_testkit::process::{
    Observer, Reaped, Sandbox, TestSandbox, exit_code, repo_root, spawn, wait_for,
};
use nix::sys::signal::Signal;
use serde_json::Value;

/// `detour-sim replay RECORD --json ARGS`: its exit code and report.
fn replay(sandbox: &Sandbox, record: &Path, args: &[&str]) -> (i32, Value) {
    let output =
        sandbox.command("detour-sim").arg("replay").arg(record).arg("--json").args(args).output().unwrap();
    let stdout = String::from_utf8_lossy(&output.stdout);
    let stderr = String::from_utf8_lossy(&output.stderr);
    let report = stdout.lines().last().and_then(|l| serde_json::from_str(l).ok()).unwrap_or_else(|| {
        panic!("no JSON report; stdout:\n{stdout}\nstderr:\n{stderr}");
    });
    (exit_code(output.status), report)
}

/// A configuration file in the sandbox with `toml`, and the daemon arguments that load it.
fn config(sandbox: &Sandbox, name: &str, toml: &str) -> Vec<String> {
    let path = sandbox.root.join(name);
    std::fs::write(&path, toml).unwrap();
    vec!["--config".into(), path.display().to_string()]
}

fn daemon(sandbox: &Sandbox, args: &[String]) -> Reaped {
    sandbox.daemon(&args.iter().map(String::as_str).collect::<Vec<_>>())
}

/// Waits until the daemon drives the robot, then for `cycles` more commands; returns the
/// sequence number of the last command seen.
fn drive(observer: &Observer, cycles: u64) -> u64 {
    let moving = observer
        .command_where(Duration::from_secs(20), |c| c.mode != Mode::Waiting as u32)
        .expect("the daemon drives the simulated robot");
    observer
        .command_where(Duration::from_secs(20), |c| c.seq > moving.seq + cycles)
        .expect("commands flow")
        .seq
}

/// The topics of a record's segments with their schema names, and the modes of its cycles.
fn topics_and_modes(dir: &Path) -> (BTreeMap<String, String>, BTreeSet<String>) {
    let (mut topics, mut modes) = (BTreeMap::new(), BTreeSet::new());
    for path in segments(dir) {
        let bytes = std::fs::read(&path).unwrap();
        for message in mcap::MessageStream::new(&bytes).unwrap() {
            let message = message.unwrap();
            let schema = message.channel.schema.as_ref().map_or_else(String::new, |s| s.name.clone());
            topics.insert(message.channel.topic.clone(), schema);
            if message.channel.topic == "/cycle" {
                let cycle: Value = serde_json::from_slice(&message.data).unwrap();
                modes.insert(cycle["mode"].as_str().unwrap().to_owned());
            }
        }
    }
    (topics, modes)
}

fn segments(dir: &Path) -> Vec<PathBuf> {
    let mut paths: Vec<PathBuf> = std::fs::read_dir(dir).unwrap().map(|e| e.unwrap().path()).collect();
    paths.sort();
    paths
}

#[test]
fn a_daemon_run_with_an_obstacle_and_a_restart_replays_equal_bit_for_bit_with_both_strategies() {
    for strategy in ["guarded", "handout"] {
        let sandbox = Sandbox::new(&format!("record-{strategy}"));
        let args = config(&sandbox, "detourd.toml", &format!("[avoidance]\nstrategy = \"{strategy}\"\n"));
        let observer = Observer::new(&sandbox);
        let first = daemon(&sandbox, &args);
        let sim = sandbox.sim(&repo_root().join("scenarios/lab-demo-obstacle.toml"));
        let seen = drive(&observer, 200);
        first.signal(Signal::SIGTERM).unwrap();
        assert_eq!(exit_code(first.wait_with_timeout(Duration::from_secs(10)).unwrap().status), 0);
        let restarted = daemon(&sandbox, &args);
        let driven = sim.wait_with_timeout(Duration::from_secs(90)).unwrap();
        assert!(!driven.stdout.is_empty(), "{}", String::from_utf8_lossy(&driven.stderr));
        assert_eq!(exit_code(restarted.stop().unwrap().status), 0);

        let (code, report) = replay(&sandbox, &sandbox.record_dir(), &[]);
        assert_eq!(code, 0, "{strategy}: {report}");
        assert_eq!(report["equal"], true, "{strategy}: {report}");
        let runs = report["runs"].as_array().unwrap();
        assert_eq!(runs.len(), 2, "one run per daemon start: {report}");
        assert!(runs[0]["cycles_compared"].as_u64().unwrap() >= seen, "{report}");
        assert!(runs[1]["cycles_compared"].as_u64().unwrap() > 100, "{report}");
        assert!(runs.iter().all(|r| r["cycles_differing"] == 0 && r["cut_short"] == false), "{report}");

        let (topics, modes) = topics_and_modes(&sandbox.record_dir());
        for (topic, schema) in [
            ("/tf", "foxglove.FrameTransform"),
            ("/robot/pose", "foxglove.PoseInFrame"),
            ("/wheel_cmd", "detour.WheelCommand"),
            ("/controller", "detour.Controller"),
            ("/loop", "detour.LoopStats"),
            ("/cycle", "detour.Cycle"),
            ("/events", "foxglove.Log"),
        ] {
            assert_eq!(topics.get(topic).map(String::as_str), Some(schema), "{topic}: {topics:?}");
        }
        for raw in [
            "/record/start",
            "/record/ir",
            "/record/pose",
            "/record/command",
            "/record/status",
            "/record/cycle",
        ] {
            assert!(topics.contains_key(raw), "{raw}: {topics:?}");
        }
        let avoiding = ["avoid", "escape", "follow-boundary", "scan"];
        assert!(
            modes.iter().any(|m| avoiding.contains(&m.as_str())),
            "{strategy} avoided the post: {modes:?}"
        );
    }
}

#[test]
fn a_what_if_names_where_and_how_the_commands_would_have_differed() {
    let sandbox = Sandbox::new("record-what-if");
    let observer = Observer::new(&sandbox);
    let first = sandbox.daemon(&[]);
    let sim = sandbox.sim(&repo_root().join("scenarios/lab-demo-obstacle.toml"));
    drive(&observer, 100);
    assert_eq!(exit_code(first.stop().unwrap().status), 0);
    drop(sim);
    let what_if = sandbox.root.join("slower.toml");
    std::fs::write(&what_if, "[avoidance.guarded]\nmax_speed_m_s = 0.3\n").unwrap();
    let (code, report) = replay(&sandbox, &sandbox.record_dir(), &["--config", what_if.to_str().unwrap()]);
    assert_eq!(code, 5, "{report}");
    let run = &report["runs"][0];
    let first = &run["first_divergence"];
    assert!(first["cycle"].as_u64().unwrap() >= 1, "{report}");
    assert_ne!(first["recorded"]["wheel_rad_s"], first["replayed"]["wheel_rad_s"], "{report}");
    assert!(run["largest_wheel_difference"][0].as_f64().unwrap() > 0.0, "{report}");
}

#[test]
fn a_daemon_killed_mid_run_leaves_a_record_that_replays_equal_up_to_the_cut() {
    let sandbox = Sandbox::new("record-kill");
    let observer = Observer::new(&sandbox);
    let killed = sandbox.daemon(&[]);
    let sim = sandbox.sim(&repo_root().join("scenarios/lab-demo-obstacle.toml"));
    let moving = drive(&observer, 0);
    drive(&observer, 300);
    killed.signal(Signal::SIGKILL).unwrap();
    let _ = killed.wait_with_timeout(Duration::from_secs(10)).unwrap();
    drop(sim);
    let (code, report) = replay(&sandbox, &sandbox.record_dir(), &[]);
    assert_eq!(code, 0, "{report}");
    let run = &report["runs"][0];
    assert_eq!(run["cut_short"], true, "{report}");
    assert!(run["cycles_compared"].as_u64().unwrap() >= moving, "{report}");
}

/// The bytes of the files in `dir` (none when it does not exist yet).
fn total_bytes(dir: &Path) -> u64 {
    let entries = std::fs::read_dir(dir).into_iter().flatten().flatten();
    entries.filter_map(|e| e.metadata().ok()).map(|m| m.len()).sum()
}

/// A busy 1 kHz daemon: a status every cycle, so the record grows fast.
const BUSY: &str = "[loop]\nrate_hz = 1000.0\nstatus_rate_hz = 1000.0\n";

#[test]
fn rotation_keeps_the_record_directory_under_its_bound() {
    let sandbox = Sandbox::new("record-rotation");
    let args =
        config(&sandbox, "detourd.toml", &format!("{BUSY}[record]\nmax_total_mib = 1.0\nsegment_s = 1.0\n"));
    let daemon = daemon(&sandbox, &args);
    let dir = sandbox.record_dir();
    let mut largest = 0;
    let rotated = wait_for(Duration::from_secs(120), || {
        largest = largest.max(total_bytes(&dir));
        let names: Vec<String> = segments_if_any(&dir).iter().map(|p| p.display().to_string()).collect();
        (names.len() >= 3 && !names.iter().any(|n| n.ends_with("-00000.mcap"))).then_some(names)
    });
    assert_eq!(exit_code(daemon.stop().unwrap().status), 0);
    let names = rotated.expect("the first segment rotates out");
    largest = largest.max(total_bytes(&dir));
    assert!(largest <= 1024 * 1024, "{largest} bytes in {names:?}");
    // What is left opens (every segment whole, with its summary), but its run's start is gone.
    for path in segments(&dir) {
        mcap::read::footer(&std::fs::read(&path).unwrap())
            .unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    }
    let output = sandbox.command("detour-sim").arg("replay").arg(&dir).output().unwrap();
    let stderr = String::from_utf8_lossy(&output.stderr);
    assert_eq!(exit_code(output.status), 65, "{stderr}");
    assert!(stderr.contains("rotated out"), "{stderr}");
}

fn segments_if_any(dir: &Path) -> Vec<PathBuf> {
    if dir.is_dir() { segments(dir) } else { Vec::new() }
}

/// A small tmpfs, unmounted when dropped.
struct SmallDisk(PathBuf);

impl SmallDisk {
    /// Mounts a tmpfs with `options` (as `mount -o` takes them: `size=256k`, `ro`) at `path`;
    /// `None` when this user cannot mount.
    fn mount(path: PathBuf, options: &str) -> Option<Self> {
        std::fs::create_dir_all(&path).unwrap();
        let mut mount = std::process::Command::new("mount");
        mount.args(["-t", "tmpfs", "-o", options, "tmpfs"]).arg(&path);
        mount.output().is_ok_and(|o| o.status.success()).then_some(Self(path))
    }
}

impl Drop for SmallDisk {
    fn drop(&mut self) {
        let _ = std::process::Command::new("umount").arg(&self.0).status();
    }
}

#[test]
fn a_full_disk_stops_the_record_with_its_reason_and_count_while_commands_flow() {
    let sandbox = Sandbox::new("record-full-disk");
    let Some(disk) = SmallDisk::mount(sandbox.root.join("small-disk"), "size=256k") else {
        eprintln!("skipped: cannot mount a tmpfs (mount -t tmpfs needs root)");
        return;
    };
    let args = config(&sandbox, "detourd.toml", BUSY);
    let daemon = daemon_recording_into(&sandbox, &disk.0, &args);
    let observer = Observer::new(&sandbox);
    let within = Duration::from_secs(60);
    let stderr =
        record_stopped_while_commands_flow(&observer, daemon, within, 500, "No space left on device");
    assert!(stderr.contains("records dropped") && stderr.contains("dropped_not_written"), "{stderr}");
}

/// `detourd` with `args`, recording into `dir`.
fn daemon_recording_into(sandbox: &Sandbox, dir: &Path, args: &[String]) -> Reaped {
    let mut command = sandbox.command("detourd");
    command.arg("--namespace").arg(&sandbox.namespace).args(args).env(RECORD_DIR_ENV, dir);
    command.stdout(std::process::Stdio::piped()).stderr(std::process::Stdio::piped());
    spawn(command)
}

/// Once the record has stopped (within `within`): `commands` more commands flow, what is no
/// longer written is counted, and `daemon` stops cleanly with a log naming `reason`, which it
/// returns.
fn record_stopped_while_commands_flow(
    observer: &Observer,
    daemon: Reaped,
    within: Duration,
    commands: u64,
    reason: &str,
) -> String {
    let stopped =
        observer.status_where(within, |s| s.record_state == RECORD_STOPPED).expect("the record stops");
    let command = observer.command_where(Duration::from_secs(20), |c| c.seq > stopped.cycles + commands);
    assert!(command.is_some(), "commands flow on after the record stopped");
    let dropped =
        observer.status_where(Duration::from_secs(20), |s| s.record_dropped > stopped.record_dropped);
    assert!(dropped.is_some(), "what is no longer written is counted");
    let output = daemon.stop().unwrap();
    let stderr = String::from_utf8_lossy(&output.stderr).into_owned();
    assert_eq!(exit_code(output.status), 0, "{stderr}");
    assert!(stderr.contains("recording stopped") && stderr.contains(reason), "{stderr}");
    stderr
}

#[test]
fn a_record_turned_off_or_without_a_directory_leaves_the_loop_running_and_says_so() {
    let sandbox = Sandbox::new("record-off");
    let observer = Observer::new(&sandbox);
    let off = daemon(&sandbox, &config(&sandbox, "off.toml", "[record]\nenabled = false\n"));
    let status = observer.status_where(Duration::from_secs(20), |s| s.cycles > 10).expect("the loop runs");
    assert_eq!(status.record_state, RECORD_OFF);
    assert_eq!(exit_code(off.stop().unwrap().status), 0);
    assert!(!sandbox.record_dir().exists(), "nothing recorded");

    // /proc takes no new directory: the record stops, the loop does not.
    let mut command = sandbox.command("detourd");
    command.arg("--namespace").arg(&sandbox.namespace).env(RECORD_DIR_ENV, "/proc/detour-record");
    command.stdout(std::process::Stdio::piped()).stderr(std::process::Stdio::piped());
    let nowhere = spawn(command);
    let status = observer.status_where(Duration::from_secs(20), |s| s.record_state == RECORD_STOPPED);
    assert!(status.is_some_and(|s| s.cycles > 0), "the loop runs without its record");
    let output = nowhere.stop().unwrap();
    let stderr = String::from_utf8_lossy(&output.stderr);
    assert_eq!(exit_code(output.status), 0, "{stderr}");
    assert!(stderr.contains("recording stopped") && stderr.contains("/proc/detour-record"), "{stderr}");
}

mod damage;
mod replay_outputs;

/// A daemon's record of the lab's obstacle run, stopped `cycles` commands after it started to
/// drive, in `sandbox`'s record directory.
fn record_a_run(sandbox: &Sandbox, cycles: u64) {
    let observer = Observer::new(sandbox);
    let daemon = sandbox.daemon(&[]);
    let sim = sandbox.sim(&repo_root().join("scenarios/lab-demo-obstacle.toml"));
    drive(&observer, cycles);
    assert_eq!(exit_code(daemon.stop().unwrap().status), 0);
    drop(sim);
}
