//! Restarts through the real processes: `detourd` killed (SIGKILL) or stopped
//! (SIGTERM) and started again in the middle of the obstacle demo, while `detour-sim` drives
//! the robot on. The restarted daemon knows nothing of the post it was avoiding; the run must
//! still reach the goal without touching it.

use std::time::{Duration, Instant};

use detour_interface::mode::Mode;
use detour_testkit::process::{Observer, Sandbox, TestSandbox, exit_code, last_json_line, repo_root};
use nix::sys::signal::Signal;

/// Runs the obstacle demo and restarts the daemon `after` into the run (the simulator's clock
/// starts with the first command that is not `waiting`; the instant is only where to cut, the
/// test asserts no timing). Returns the simulator's report.
fn obstacle_demo_with_a_restart(signal: Signal, after: Duration) -> serde_json::Value {
    let sandbox = Sandbox::new(&format!("restart-{signal:?}-{}ms", after.as_millis()));
    let observer = Observer::new(&sandbox);
    let daemon = sandbox.daemon(&[]);
    let sim = sandbox.sim(&repo_root().join("scenarios/lab-demo-obstacle.toml"));
    observer
        .command_where(Duration::from_secs(20), |c| c.mode != Mode::Waiting as u32)
        .expect("the daemon drives the simulated robot");
    let started = Instant::now();
    std::thread::sleep(after.saturating_sub(started.elapsed()));
    daemon.signal(signal).unwrap();
    let output = daemon.wait_with_timeout(Duration::from_secs(10)).unwrap();
    if signal == Signal::SIGTERM {
        assert_eq!(exit_code(output.status), 0, "{}", String::from_utf8_lossy(&output.stderr));
    }
    let restarted = sandbox.daemon(&[]);
    let report = last_json_line(&sim.wait_with_timeout(Duration::from_secs(90)).unwrap());
    assert_eq!(exit_code(restarted.stop().unwrap().status), 0);
    report
}

fn assert_restarts_reach_untouched(signal: Signal, instants_s: &[u64]) {
    for &t in instants_s {
        let report = obstacle_demo_with_a_restart(signal, Duration::from_secs(t));
        println!("{signal:?} at {t} s: {report}");
        assert_eq!(report["outcome"], "reached", "{signal:?} at {t} s: {report}");
        assert_eq!(report["collisions"], 0, "{signal:?} at {t} s: {report}");
    }
}

#[test]
fn a_daemon_killed_mid_avoidance_and_restarted_still_reaches_the_goal_untouched() {
    // 3 s is in the middle of the avoidance, where a restart must not forget the post.
    assert_restarts_reach_untouched(Signal::SIGKILL, &[1, 2, 3, 4, 5]);
}

#[test]
fn a_daemon_stopped_mid_avoidance_and_restarted_still_reaches_the_goal_untouched() {
    assert_restarts_reach_untouched(Signal::SIGTERM, &[2, 3, 4]);
}
