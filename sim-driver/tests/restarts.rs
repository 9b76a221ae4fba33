//! A daemon restarted in the middle of avoidance must be at least as safe as
//! the running one. The obstacle demo (Demo 4.1 with the post), in-process through the daemon's
//! own loop, with the loop thrown away and started afresh from the robot's pose: the
//! controller's state, its obstacle memory and the latched temporary goal are all lost.

use std::path::Path;

use detour_control::config::DaemonConfig;
use detour_core::avoidance::Strategy;
use detour_sim::in_process::{Faults, run_in_process, run_with_faults};
use detour_sim::scenario::Scenario;
use detour_sim::simulation::{Outcome, Report};

fn obstacle_demo() -> Scenario {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../scenarios/lab-demo-obstacle.toml");
    Scenario::load(&path).unwrap()
}

fn config(strategy: Strategy) -> DaemonConfig {
    let mut config = DaemonConfig::default();
    config.avoidance.strategy = strategy;
    config
}

fn restarted_at(config: &DaemonConfig, restarts_s: &[f64]) -> Report {
    let faults = Faults { restarts_s: restarts_s.to_vec(), ..Faults::default() };
    run_with_faults(&obstacle_demo(), config, None, &faults).unwrap()
}

fn assert_reached_untouched(report: &Report, case: &str) {
    assert_eq!(report.outcome, Outcome::Reached, "{case}: {report:?}");
    assert_eq!(report.collisions, 0, "{case}: {report:?}");
}

#[test]
fn a_restart_at_any_tenth_of_a_second_of_the_obstacle_demo_still_reaches_the_goal_untouched() {
    let config = config(Strategy::Guarded);
    let undisturbed = run_in_process(&obstacle_demo(), &config, None).unwrap();
    assert_reached_untouched(&undisturbed, "without a restart");
    // Every whole second of the run, and every tenth in between.
    let tenths = (undisturbed.time_s * 10.0).floor() as u32;
    assert!(tenths >= 50, "the demo runs at least 5 s: {undisturbed:?}");
    for k in 1..=tenths {
        let t = f64::from(k) / 10.0;
        let report = restarted_at(&config, &[t]);
        assert_reached_untouched(&report, &format!("restart at {t:.1} s"));
    }
}

#[test]
fn restarts_at_every_second_of_the_obstacle_demo_still_reach_the_goal_untouched() {
    // Each restart scans afresh, so the run takes longer; thirty restarts cover all of it.
    let every_second: Vec<f64> = (1..=30).map(f64::from).collect();
    let report = restarted_at(&config(Strategy::Guarded), &every_second);
    assert_reached_untouched(&report, "a restart every second");
}

#[test]
fn without_the_cold_start_scan_a_restart_two_seconds_into_the_demo_collides() {
    // What the scan is for: a fresh controller has no memory of the post, and one that
    // translates at once, 2 s into the run, drives into it before a beam has seen it.
    let mut config = config(Strategy::Guarded);
    config.avoidance.guarded.cold_start_scan_rad = 0.0;
    assert_eq!(restarted_at(&config, &[2.0]).outcome, Outcome::Collision);
}

#[test]
fn the_handouts_strategy_restarted_three_seconds_into_the_demo_collides_as_the_issue_found() {
    // The handout's strategy (kept unchanged to reproduce the lab) latches its temporary goal in
    // memory only; restarted 3 s in, it heads for the goal past the post and touches it. This is
    // why it is not the default; restarts are safe only with the guarded strategy.
    let report = restarted_at(&config(Strategy::Handout), &[3.0]);
    assert_eq!(report.outcome, Outcome::Collision, "{report:?}");
}
