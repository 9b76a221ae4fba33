//! detourd and detour-sim as two real processes over iceoryx2.

use std::path::PathBuf;
use std::time::Duration;

use detour_interface::mode::Mode;
use detour_testkit::process::{Observer, Sandbox, TestSandbox, exit_code, last_json_line, repo_root};
use nix::sys::signal::Signal;

/// A scenario from `scenarios/`, optionally with IR noise, written into the sandbox.
fn scenario(sandbox: &Sandbox, name: &str, noise_raw: f64) -> PathBuf {
    let text = std::fs::read_to_string(repo_root().join("scenarios").join(format!("{name}.toml"))).unwrap();
    let text = if text.contains("[sensors]") {
        text.replace("noise_raw = 0.0", &format!("noise_raw = {noise_raw}"))
    } else {
        format!("{text}\n[sensors]\nnoise_raw = {noise_raw}\nseed = 7\n")
    };
    let path = sandbox.root.join(format!("{name}.toml"));
    std::fs::write(&path, text).unwrap();
    path
}

fn assert_reaches_the_demo_goal(name: &str, noise_raw: f64) {
    let sandbox = Sandbox::new(&format!("{name}-{noise_raw}"));
    let daemon = sandbox.daemon(&[]);
    let output = sandbox
        .sim(&scenario(&sandbox, name, noise_raw))
        .wait_with_timeout(Duration::from_secs(120))
        .unwrap();
    let report = last_json_line(&output);
    assert_eq!(report["outcome"], "reached", "{report}");
    assert_eq!(exit_code(output.status), 0);
    let (x, y) = (report["final_x"].as_f64().unwrap(), report["final_y"].as_f64().unwrap());
    assert!((x - 0.7).abs() <= 0.01 && (y - 1.0).abs() <= 0.01, "{report}");
    assert_eq!(report["collisions"], 0);
    assert_eq!(exit_code(daemon.stop().unwrap().status), 0);
    assert_eq!(sandbox.shm_objects(), Vec::<String>::new(), "shared memory left behind");
}

#[test]
fn free_demo_reaches_the_goal_box() {
    assert_reaches_the_demo_goal("lab-demo-free", 0.0);
}

#[test]
fn free_demo_with_ir_noise_reaches_the_goal_box() {
    assert_reaches_the_demo_goal("lab-demo-free", 3.0);
}

#[test]
fn obstacle_demo_reaches_the_goal_box_without_touching_the_obstacle() {
    assert_reaches_the_demo_goal("lab-demo-obstacle", 0.0);
}

#[test]
fn obstacle_demo_with_ir_noise_reaches_the_goal_box() {
    assert_reaches_the_demo_goal("lab-demo-obstacle", 3.0);
}

#[test]
fn a_second_daemon_on_the_same_namespace_is_refused() {
    let sandbox = Sandbox::new("second-daemon");
    let observer = Observer::new(&sandbox);
    let mut first = sandbox.daemon(&[]);
    let before =
        observer.status_where(Duration::from_secs(10), |_| true).expect("the first daemon publishes status");
    let second = sandbox.daemon(&[]).wait_with_timeout(Duration::from_secs(10)).unwrap();
    assert_eq!(exit_code(second.status), 69);
    let stderr = String::from_utf8_lossy(&second.stderr);
    assert!(stderr.contains("another controller owns the robot"), "{stderr}");
    // The first daemon goes on publishing.
    assert!(first.is_running());
    observer
        .status_where(Duration::from_secs(5), |s| s.seq > before.seq + 2)
        .expect("the first daemon is unaffected");
    assert_eq!(exit_code(first.stop().unwrap().status), 0);
}

#[test]
fn a_bad_config_exits_78_naming_the_key() {
    let sandbox = Sandbox::new("bad-config");
    let path = sandbox.root.join("bad.toml");
    std::fs::write(&path, "[controller]\nk_alpha = 1.0\n").unwrap();
    let output = sandbox
        .daemon(&["--config", path.to_str().unwrap()])
        .wait_with_timeout(Duration::from_secs(10))
        .unwrap();
    assert_eq!(exit_code(output.status), 78);
    let stderr = String::from_utf8_lossy(&output.stderr);
    assert!(stderr.contains("controller.k_alpha"), "{stderr}");
}

#[test]
fn killing_the_simulator_makes_the_daemon_report_stale_and_command_zero() {
    let sandbox = Sandbox::new("kill-sim");
    let observer = Observer::new(&sandbox);
    let mut daemon = sandbox.daemon(&[]);
    let sim = sandbox.sim(&scenario(&sandbox, "lab-demo-obstacle", 0.0));
    observer
        .status_where(Duration::from_secs(15), |s| s.mode == Mode::GoToGoal as u32)
        .expect("the robot drives toward the goal");
    sim.signal(Signal::SIGKILL).unwrap();
    drop(sim);
    let stale = observer
        .status_where(Duration::from_secs(5), |s| s.mode == Mode::Stale as u32)
        .expect("stale status");
    assert_eq!(stale.stale_events, 1);
    let command = observer
        .command_where(Duration::from_secs(5), |c| c.mode == Mode::Stale as u32)
        .expect("stale wheel commands");
    assert_eq!(command.wheel_rad_s, [0.0; 3]);
    assert!(daemon.is_running());
    assert_eq!(exit_code(daemon.stop().unwrap().status), 0);
}
