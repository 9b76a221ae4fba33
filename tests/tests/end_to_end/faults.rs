//! Fault injection against the real processes: peers killed mid-run, bad driver input.

use std::path::PathBuf;
use std::time::Duration;

use detour_interface::messages::{Goal, IrSample, PoseSample};
use detour_interface::mode::Mode;
use detour_rt::monotonic_now_ns;
use detour_testkit::process::{Observer, Reaped, Sandbox, TestSandbox, exit_code, last_json_line, repo_root};
use nix::sys::signal::Signal;

fn demo_scenario() -> PathBuf {
    repo_root().join("scenarios/lab-demo-free.toml")
}

const MOVING: fn(&detour_interface::messages::DaemonStatus) -> bool = |s| s.mode == Mode::GoToGoal as u32;

/// Starts a simulator and waits until the daemon drives its robot.
fn driving_sim(sandbox: &Sandbox, observer: &Observer) -> Reaped {
    let sim = sandbox.sim(&demo_scenario());
    observer
        .status_where(Duration::from_secs(15), |s| MOVING(s) && s.stale_events < u64::MAX)
        .expect("the robot moves");
    sim
}

#[test]
fn a_killed_simulator_is_replaced_without_restarting_the_daemon() {
    let sandbox = Sandbox::new("replace-sim");
    let observer = Observer::new(&sandbox);
    let mut daemon = sandbox.daemon(&[]);
    let first = driving_sim(&sandbox, &observer);
    first.signal(Signal::SIGKILL).unwrap();
    drop(first);
    let stale =
        observer.status_where(Duration::from_secs(5), |s| s.mode == Mode::Stale as u32).expect("stale");
    // Within its 50 ms timeout plus one status period (100 ms) of the last sample.
    assert!(stale.ir_age_ns >= 50_000_000, "{stale:?}");
    let zero = observer.command_where(Duration::from_secs(2), |c| c.mode == Mode::Stale as u32).unwrap();
    assert_eq!(zero.wheel_rad_s, [0.0; 3]);
    let output = sandbox.sim(&demo_scenario()).wait_with_timeout(Duration::from_secs(60)).unwrap();
    assert_eq!(last_json_line(&output)["outcome"], "reached");
    assert!(daemon.is_running());
    assert_eq!(exit_code(daemon.stop().unwrap().status), 0);
}

#[test]
fn a_killed_daemon_stops_the_wheels_and_a_restarted_one_finishes_the_run() {
    let sandbox = Sandbox::new("restart-daemon");
    let observer = Observer::new(&sandbox);
    let daemon = sandbox.daemon(&[]);
    let sim = driving_sim(&sandbox, &observer);
    daemon.signal(Signal::SIGKILL).unwrap();
    drop(daemon);
    std::thread::sleep(Duration::from_millis(300));
    let restarted = sandbox.daemon(&[]);
    let output = sim.wait_with_timeout(Duration::from_secs(60)).unwrap();
    let report = last_json_line(&output);
    assert_eq!(report["outcome"], "reached", "{report}");
    let stops = report["watchdog_stops_ms"].as_array().unwrap();
    assert_eq!(stops.len(), 1, "{report}");
    let after_ms = stops[0].as_f64().unwrap();
    assert!((99.0..=101.0).contains(&after_ms), "wheels stopped {after_ms} ms after the last command");
    assert_eq!(exit_code(restarted.stop().unwrap().status), 0);
}

#[test]
fn repeated_kills_leave_no_shared_memory_or_runtime_files_behind() {
    let sandbox = Sandbox::new("kill-rounds");
    let (shm_before, files_before) = (sandbox.shm_objects().len(), sandbox.runtime_files().len());
    {
        let observer = Observer::new(&sandbox);
        let mut daemon = sandbox.daemon(&[]);
        for _ in 0..10 {
            let sim = driving_sim(&sandbox, &observer);
            sim.signal(Signal::SIGKILL).unwrap();
            drop(sim);
        }
        for _ in 0..10 {
            let sim = driving_sim(&sandbox, &observer);
            daemon.signal(Signal::SIGKILL).unwrap();
            drop(daemon);
            daemon = sandbox.daemon(&[]);
            observer.status_where(Duration::from_secs(10), |_| true).expect("the new daemon runs");
            sim.signal(Signal::SIGKILL).unwrap();
            drop(sim);
        }
        assert!(daemon.is_running());
        assert_eq!(exit_code(daemon.stop().unwrap().status), 0);
    }
    // The last killed peers' leftovers are removed by the next process that attaches.
    drop(sandbox.link("cleaner"));
    assert_eq!(sandbox.shm_objects().len(), shm_before, "{:?}", sandbox.shm_objects());
    assert_eq!(sandbox.runtime_files().len(), files_before, "{:?}", sandbox.runtime_files());
}

#[test]
fn bad_driver_input_is_rejected_counted_and_never_moves_the_robot() {
    let sandbox = Sandbox::new("bad-input");
    let observer = Observer::new(&sandbox);
    let mut daemon = sandbox.daemon(&[]);
    let link = sandbox.link("injector");
    let (ir, pose, goal) = (
        link.publisher::<IrSample>().unwrap(),
        link.publisher::<PoseSample>().unwrap(),
        link.publisher::<Goal>().unwrap(),
    );
    observer.status_where(Duration::from_secs(10), |_| true).expect("the daemon is up");
    // The robot sits on its goal: every valid input says "stay".
    let now = monotonic_now_ns();
    goal.send(Goal { seq: 1, timestamp_ns: now, x: 0.5, y: 0.5 }).unwrap();
    let (mut ir_seq, mut pose_seq) = (0, 0);
    let send_valid = |ir_seq: &mut u64, pose_seq: &mut u64| {
        *ir_seq += 1;
        *pose_seq += 1;
        let t = monotonic_now_ns();
        ir.send(IrSample { seq: *ir_seq, timestamp_ns: t, raw: [0; 6], reserved: 0 }).unwrap();
        pose.send(PoseSample { seq: *pose_seq, timestamp_ns: t, x: 0.5, y: 0.5, theta: 0.0 }).unwrap();
    };
    let settled = detour_testkit::process::wait_for(Duration::from_secs(10), || {
        send_valid(&mut ir_seq, &mut pose_seq);
        std::thread::sleep(Duration::from_millis(10));
        observer.status.latest().unwrap().filter(|s| s.mode == Mode::GoalReached as u32)
    })
    .expect("the daemon sees the robot at its goal");

    // Each bad sample would move the robot if it were used: it claims a pose far from the goal
    // or a reading that forces avoidance.
    let far = |seq, timestamp_ns, x: f64| PoseSample { seq, timestamp_ns, x, y: -2.0, theta: 0.0 };
    let t = monotonic_now_ns();
    pose.send(far(pose_seq + 1, t, f64::NAN)).unwrap();
    pose.send(far(pose_seq + 2, t, f64::INFINITY)).unwrap();
    pose.send(far(pose_seq.saturating_sub(5), t, 3.0)).unwrap(); // sequence number going backwards
    pose.send(far(pose_seq + 3, t + 1_000_000_000, 3.0)).unwrap(); // a second in the future
    ir.send(IrSample { seq: ir_seq + 1, timestamp_ns: t, raw: [4096, 4095, 0, 9999, 0, 0], reserved: 0 })
        .unwrap();
    goal.send(Goal { seq: 2, timestamp_ns: t, x: f64::NAN, y: 1.0 }).unwrap();
    // A burst far above the nominal rate, all with stale sequence numbers.
    for _ in 0..1000 {
        pose.send(far(1, t, 3.0)).unwrap();
    }
    std::thread::sleep(Duration::from_millis(50));
    let mut commands_seen = 0;
    for _ in 0..20 {
        send_valid(&mut ir_seq, &mut pose_seq);
        std::thread::sleep(Duration::from_millis(10));
        observer
            .commands
            .drain(|c| {
                commands_seen += 1;
                assert_eq!(c.wheel_rad_s, [0.0; 3], "a bad sample moved the robot: {c:?}");
            })
            .unwrap();
    }
    assert!(commands_seen >= 10, "only {commands_seen} commands observed in 200 ms at 100 Hz");
    let after_bad_samples = monotonic_now_ns();
    // Valid samples keep coming while we wait, so the robot stays on its goal, not stale.
    let status = detour_testkit::process::wait_for(Duration::from_secs(5), || {
        send_valid(&mut ir_seq, &mut pose_seq);
        std::thread::sleep(Duration::from_millis(10));
        observer
            .status
            .latest()
            .unwrap()
            .filter(|s| s.seq > settled.seq && s.timestamp_ns > after_bad_samples)
    })
    .expect("the daemon reports after the bad samples");
    // NaN, inf, backwards, future: 4 at least; the burst is mostly overwritten (safe overflow).
    assert!(status.rejected_pose >= 4, "{status:?}");
    assert_eq!(status.rejected_ir, 1, "{status:?}");
    assert_eq!(status.rejected_goal, 1, "{status:?}");
    assert_eq!(status.mode, Mode::GoalReached as u32);
    assert!(daemon.is_running(), "the daemon survived");
    assert_eq!(exit_code(daemon.stop().unwrap().status), 0);
}

#[test]
fn every_detour_sim_command_refuses_a_bad_config_with_78_naming_the_key_and_line() {
    let sandbox = Sandbox::new("sim-bad-config");
    let config = sandbox.root.join("bad.toml");
    std::fs::write(&config, "[avoidance]\nstrategy = \"fast\"\n").unwrap();
    let (config, scenario) = (config.to_str().unwrap(), demo_scenario());
    let out = sandbox.root.join("out");
    let commands: [Vec<&str>; 3] = [
        vec!["run", scenario.to_str().unwrap(), "--in-process", "--config", config],
        vec!["sweep", "--runs", "1", "--config", config, "--out", out.to_str().unwrap()],
        vec!["demo", "--config", config, "--out", out.to_str().unwrap()],
    ];
    // `run` and `sweep` have exited 78 on it since they were written; `demo` exited 70.
    for args in commands {
        let output = sandbox.command("detour-sim").args(&args).output().unwrap();
        let stderr = String::from_utf8_lossy(&output.stderr);
        assert_eq!(exit_code(output.status), 78, "{args:?}: {stderr}");
        assert!(stderr.contains("avoidance.strategy") && stderr.contains("line 2"), "{args:?}: {stderr}");
    }
}

#[test]
fn a_demo_whose_daemon_ends_at_once_says_so_and_where_its_log_is() {
    let sandbox = Sandbox::new("demo-no-daemon");
    let out = sandbox.root.join("out");
    let output = sandbox
        .command("detour-sim")
        .args(["demo", "--daemon", "/bin/false", "--out", out.to_str().unwrap()])
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&output.stderr);
    assert_eq!(exit_code(output.status), 70, "{stderr}");
    assert!(stderr.contains("the daemon exited") && stderr.contains("detourd-guarded.log"), "{stderr}");
}

#[test]
fn every_binary_refuses_an_overlong_ipc_override_in_the_environment_with_78() {
    let sandbox = Sandbox::new("env-override");
    let long_prefix = "p".repeat(300);
    let scenario = demo_scenario();
    let runs: [(&str, Vec<&str>); 2] = [
        ("detourctl", vec!["--namespace", "env", "status"]),
        ("detour-sim", vec!["run", scenario.to_str().unwrap(), "--namespace", "env"]),
    ];
    for (binary, args) in runs {
        let output =
            sandbox.command(binary).args(&args).env("DETOUR_IPC_PREFIX", &long_prefix).output().unwrap();
        let stderr = String::from_utf8_lossy(&output.stderr);
        assert_eq!(exit_code(output.status), 78, "{binary}: {stderr}");
        assert!(stderr.contains("`DETOUR_IPC_PREFIX`"), "{binary}: {stderr}");
    }
}
