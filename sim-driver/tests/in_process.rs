//! The shipped scenarios, run in-process through the daemon's loop (no IPC).

use std::path::Path;

use detour_control::config::DaemonConfig;
use detour_core::avoidance::Strategy;
use detour_interface::mode::Mode;
use detour_sim::in_process::{Faults, run_in_process, run_with_faults};
use detour_sim::record::{Recorder, Row};
use detour_sim::scenario::Scenario;
use detour_sim::simulation::{GOAL_BOX_M, Outcome};

/// The recording of a shipped scenario run in-process with `strategy`.
fn record(name: &str, strategy: Strategy) -> Recorder {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../scenarios").join(format!("{name}.toml"));
    let mut config = DaemonConfig::default();
    config.avoidance.strategy = strategy;
    let mut recorder = Recorder::new(config.avoidance.memory.max_age_s);
    let report = run_in_process(&Scenario::load(&path).unwrap(), &config, Some(&mut recorder)).unwrap();
    assert_eq!(report.outcome, Outcome::Reached, "{report:?}");
    recorder
}

#[test]
fn the_recording_names_the_boundary_side_exactly_while_the_robot_follows_the_wall() {
    let recorder = record("wall", Strategy::Guarded);
    let views: Vec<_> = recorder
        .rows
        .iter()
        .map(|r| {
            let reported = r.controller.expect("in-process rows");
            assert_eq!(reported.at_s, r.time_s, "in-process, every row is reported in its own cycle");
            (r.mode, reported.view)
        })
        .collect();
    assert!(views.iter().any(|(mode, _)| *mode == Mode::FollowBoundary), "the wall is followed");
    for (mode, view) in &views {
        assert_eq!(view.strategy, Strategy::Guarded);
        assert_eq!(view.follow_side.is_some(), *mode == Mode::FollowBoundary, "{mode:?} {view:?}");
    }
}

#[test]
fn a_guarded_robot_translates_sideways_and_the_handouts_never_does() {
    let sideways = |strategy| {
        let recorder = record("lab-demo-obstacle", strategy);
        recorder.rows.iter().filter_map(|r| r.controller).map(|c| c.view.vy_m_s.abs()).fold(0.0, f64::max)
    };
    assert!(sideways(Strategy::Guarded) > 0.05);
    assert!(sideways(Strategy::Handout) < 1e-9);
}

#[test]
fn the_remembered_points_of_an_obstacle_run_are_recorded_with_their_ages() {
    let recorder = record("lab-demo-obstacle", Strategy::Guarded);
    assert!(!recorder.memory.is_empty(), "snapshots while the post is remembered");
    let max_age = recorder.memory_max_age_s;
    for snapshot in &recorder.memory {
        assert!(snapshot.points.iter().all(|p| (0.0..=max_age + 0.02).contains(&p.age_s)));
    }
    // The post is at (0.35, 0.5) with radius 0.05, alone in the world: every remembered point
    // lies near its surface (a hit is stored as an arc across the beam, which later readings
    // shrink), most of them within 3 cm.
    let off_surface = |p: &&detour_viz::MemoryPoint| ((p.x - 0.35).hypot(p.y - 0.5) - 0.05).abs();
    let all: Vec<_> = recorder.memory.iter().flat_map(|s| &s.points).collect();
    assert!(all.iter().all(|p| off_surface(p) < 0.1));
    assert!(all.iter().filter(|p| off_surface(p) < 0.03).count() * 5 >= all.len() * 4);
    assert!(
        record("lab-demo-obstacle", Strategy::Handout).memory.is_empty(),
        "the handout remembers nothing"
    );
}

fn run(name: &str, noise_raw: f64) -> detour_sim::simulation::Report {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../scenarios").join(format!("{name}.toml"));
    let mut scenario = Scenario::load(&path).unwrap();
    scenario.sensors.noise_raw = noise_raw;
    run_in_process(&scenario, &DaemonConfig::default(), None).unwrap()
}

#[test]
fn demo_scenarios_reach_the_goal_box_without_touching_anything() {
    for name in ["lab-demo-free", "lab-demo-obstacle"] {
        for noise in [0.0, 5.0] {
            let r = run(name, noise);
            println!("{r:?}");
            assert_eq!(r.outcome, Outcome::Reached, "{name} noise {noise}: {r:?}");
            assert!((r.final_x - 0.7).abs() <= GOAL_BOX_M && (r.final_y - 1.0).abs() <= GOAL_BOX_M);
            assert_eq!(r.collisions, 0);
        }
    }
}

#[test]
fn every_shipped_scenario_is_reached_in_process() {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("../scenarios");
    let mut names: Vec<_> = std::fs::read_dir(&dir)
        .unwrap()
        .filter_map(Result::ok)
        .map(|e| e.path())
        .filter(|p| p.extension().is_some_and(|e| e == "toml"))
        .collect();
    names.sort();
    assert!(names.len() >= 7, "{names:?}");
    for path in names {
        let scenario = Scenario::load(&path).unwrap();
        let r = run_in_process(&scenario, &DaemonConfig::default(), None).unwrap();
        println!("{}: {:?} {:.1} s, clearance {:?}", scenario.name, r.outcome, r.time_s, r.min_clearance_m);
        assert_eq!(r.outcome, Outcome::Reached, "{}: {r:?}", path.display());
    }
}

#[test]
fn an_in_process_run_whose_commands_stop_reaching_the_robot_is_braked_by_the_watchdog() {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../scenarios/lab-demo-free.toml");
    let scenario = Scenario::load(&path).unwrap();
    let config = DaemonConfig::default();
    let undisturbed = run_in_process(&scenario, &config, None).unwrap();
    assert!(undisturbed.watchdog_stops_ms.is_empty(), "{undisturbed:?}");
    let lost_from_s = 1.0;
    assert!(undisturbed.time_s > 2.0 * lost_from_s, "the robot is still driving when the commands stop");
    let mut recorder = Recorder::new(config.avoidance.memory.max_age_s);
    let faults = Faults { commands_lost_from_s: Some(lost_from_s), ..Faults::default() };
    let report = run_with_faults(&scenario, &config, Some(&mut recorder), &faults).unwrap();
    // One stop, the timeout after the last command (the loop's period before the loss at most).
    let timeout_ms = scenario.physics.command_timeout_ms;
    let period_ms = 1e3 / config.control_loop.rate_hz;
    let step_ms = 1e3 / scenario.physics.rate_hz;
    let [stop_ms] = report.watchdog_stops_ms[..] else { panic!("one watchdog stop: {report:?}") };
    assert!((timeout_ms - step_ms..=timeout_ms + step_ms).contains(&stop_ms), "{stop_ms} ms");
    let moving = |r: &&Row| r.wheels.iter().any(|w| *w != 0.0);
    let last_moving = recorder.rows.iter().rfind(moving).expect("it drove").time_s;
    let braked_by_s = lost_from_s + (timeout_ms + step_ms) / 1e3;
    assert!(last_moving > lost_from_s - period_ms / 1e3 && last_moving < braked_by_s, "{last_moving} s");
    // Held still from then on: it never reaches the goal.
    assert_eq!(report.outcome, Outcome::Timeout, "{report:?}");
    assert!(report.final_error_m > GOAL_BOX_M, "{report:?}");
}

#[test]
fn the_person_crossing_the_demo_path_is_recorded_where_it_walks_and_in_every_output() {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../scenarios/lab-demo-person.toml");
    let scenario = Scenario::load(&path).unwrap();
    let config = DaemonConfig::default();
    let mut recorder = Recorder::new(config.avoidance.memory.max_age_s);
    let report = run_in_process(&scenario, &config, Some(&mut recorder)).unwrap();
    assert_eq!(report.contacts_at_fault, 0, "{report:?}");
    assert_eq!(recorder.moving, [0]);
    assert_eq!(recorder.moving_positions.len(), recorder.rows.len());
    // The person walks its route at 0.15 m/s from (0.841, 0.156) toward (-0.469, 1.073),
    // unless it bumped the robot (then it stepped back and waited).
    let start = nalgebra::Point2::new(0.841, 0.156);
    let first = recorder.moving_at(0)[0];
    assert!((first - start).norm() < 0.01, "{first:?}");
    let walked = (recorder.moving_at(recorder.rows.len() - 1)[0] - start).norm();
    assert!(walked > 0.3 && walked <= 0.15 * report.time_s + 1e-6, "{walked} m in {} s", report.time_s);
    let mut csv = Vec::new();
    recorder.write_csv(&mut csv).unwrap();
    let csv = String::from_utf8(csv).unwrap();
    let header = csv.lines().next().unwrap();
    assert!(header.contains(",contacts_at_fault,contacts_struck,obstacle0_x_m,obstacle0_y_m,"), "{header}");
    let dir = std::env::temp_dir().join(format!("detour-person-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    detour_sim::plot::plot_run(&dir.join("p.svg"), &scenario, &recorder, &report, &config.robot).unwrap();
    detour_sim::mcap_export::write(&dir.join("p.mcap"), &scenario, &recorder, &config.robot).unwrap();
    let mcap = std::fs::read(dir.join("p.mcap")).unwrap();
    let svg = std::fs::read_to_string(dir.join("p.svg")).unwrap();
    std::fs::remove_dir_all(&dir).unwrap();
    assert!(svg.contains("moving obstacle"), "the plot's legend names it");
    let topics: Vec<String> = mcap::MessageStream::new(&mcap)
        .unwrap()
        .filter_map(Result::ok)
        .filter(|m| m.channel.topic == "/world")
        .map(|m| String::from_utf8(m.data.to_vec()).unwrap())
        .collect();
    assert!(topics.len() > 10, "the moving obstacle is sent on /world over time: {}", topics.len());
}
