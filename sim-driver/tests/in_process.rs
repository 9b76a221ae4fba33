//! The shipped scenarios, run in-process through the daemon's loop (no IPC).

use std::path::Path;

use detour_control::config::DaemonConfig;
use detour_sim::scenario::Scenario;
use detour_sim::simulation::{GOAL_BOX_M, Outcome, run_in_process};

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
