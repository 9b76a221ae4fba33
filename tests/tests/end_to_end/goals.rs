//! Goals end to end: the newest wins across daemon restarts, and `detourctl goal` says what
//! went wrong.

use std::time::Duration;

use detour_interface::messages::Goal;
use detour_rt::monotonic_now_ns;
use detour_testkit::process::{Observer, Sandbox, TestSandbox, exit_code};

fn detourctl(sandbox: &Sandbox, args: &[&str]) -> std::process::Output {
    sandbox.command("detourctl").arg("--namespace").arg(&sandbox.namespace).args(args).output().unwrap()
}

#[test]
fn the_operators_goal_wins_over_a_drivers_older_goal_after_a_daemon_restart() {
    let sandbox = Sandbox::new("goal-restart");
    let observer = Observer::new(&sandbox);
    let daemon = sandbox.daemon(&[]);
    // A driver that set its goal once and stays attached: its goal stays in the history.
    let link = sandbox.link("driver");
    let driver = link.publisher::<Goal>().unwrap();
    driver.send(Goal { seq: 1, timestamp_ns: monotonic_now_ns(), x: 0.7, y: 1.0 }).unwrap();
    let has_goal = |x: f64, y: f64| {
        move |s: &detour_interface::messages::DaemonStatus| s.has_goal == 1 && s.goal_x == x && s.goal_y == y
    };
    let driver_goal = has_goal(0.7, 1.0);
    observer
        .status_where(Duration::from_secs(10), |s| {
            driver.update_connections();
            driver_goal(s)
        })
        .expect("the daemon takes the driver's goal");
    let set = detourctl(&sandbox, &["goal", "-0.3", "-0.4"]);
    assert_eq!(exit_code(set.status), 0, "{}", String::from_utf8_lossy(&set.stderr));
    assert_eq!(exit_code(daemon.stop().unwrap().status), 0);

    let restarted = sandbox.daemon(&[]);
    // Two seconds of the new daemon's cycles, the driver's history offered all along.
    let settled = observer
        .status_where(Duration::from_secs(20), |s| {
            driver.update_connections();
            s.cycles >= 200
        })
        .expect("the restarted daemon runs");
    assert!(has_goal(-0.3, -0.4)(&settled), "the operator's goal was lost: {settled:?}");
    assert_eq!(exit_code(restarted.stop().unwrap().status), 0);
}

#[test]
fn detourctl_refuses_a_non_finite_or_far_goal_without_sending_it() {
    let sandbox = Sandbox::new("goal-refused");
    for (x, y) in [("nan", "0"), ("inf", "0"), ("0", "-inf"), ("1e300", "1e300"), ("0", "10000.5")] {
        let output = detourctl(&sandbox, &["goal", x, y]);
        let stderr = String::from_utf8_lossy(&output.stderr);
        assert_eq!(exit_code(output.status), 64, "({x}, {y}): {stderr}");
        assert!(stderr.contains("invalid goal") && stderr.contains("nothing was sent"), "{stderr}");
    }
}

#[test]
fn detourctl_goal_without_a_daemon_says_no_daemon_runs() {
    let sandbox = Sandbox::new("goal-nodaemon");
    let output = detourctl(&sandbox, &["goal", "0.5", "0.5"]);
    let stderr = String::from_utf8_lossy(&output.stderr);
    assert_eq!(exit_code(output.status), 69, "{stderr}");
    assert!(stderr.contains("no status from detourd"), "{stderr}");
}

#[test]
fn detourctl_goal_as_another_user_says_it_is_not_permitted() {
    let sandbox = Sandbox::new("goal-perm");
    let observer = Observer::new(&sandbox);
    let daemon = sandbox.daemon(&[]);
    observer.status_where(Duration::from_secs(10), |_| true).expect("the daemon is up");
    // The daemon's runtime directory and shared memory belong to this (root) user; `nobody`
    // pointed at them cannot attach.
    let mut command = std::process::Command::new("setpriv");
    command
        .args(["--reuid=65534", "--regid=65534", "--clear-groups", "--"])
        .arg(detour_testkit::process::binary("detourctl"))
        .args(["--namespace", &sandbox.namespace, "goal", "0.5", "0.5"]);
    sandbox.apply(&mut command);
    let output = command.output().expect("setpriv (util-linux) is installed");
    let stderr = String::from_utf8_lossy(&output.stderr);
    assert_eq!(exit_code(output.status), 77, "{stderr}");
    assert!(stderr.contains("not permitted") && stderr.contains("belongs to uid 0"), "{stderr}");
    assert_eq!(exit_code(daemon.stop().unwrap().status), 0);
}
