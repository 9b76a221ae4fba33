//! The status message names the strategy and says what it is doing: its obstacle memory, its
//! safety layer, and the velocity the wheels sent realise. (The boundary side and the sideways
//! velocity need a robot that moves: `sim-driver/tests/in_process.rs`.)

use detour_control::config::DaemonConfig;
use detour_control::control_loop::{ControlLoop, LoopSettings};
use detour_control::memory_ports::MemoryPorts;
use detour_core::avoidance::Strategy;
use detour_interface::messages::{DaemonStatus, IrSample, PoseSample};
use detour_interface::mode::Mode;
use nalgebra::Point2;

const PERIOD_NS: u64 = 10_000_000;
/// Nothing in view (0.40 m, the far range).
const FREE: [u16; 6] = [74; 6];
/// A surface 12 cm from S_2, S_3 and S_4 (Table 4.2's calibration), nothing elsewhere.
const WALL_AHEAD_OF_S3: [u16; 6] = [74, 74, 895, 895, 895, 74];

fn control_loop(strategy: Strategy, goal: Point2<f64>) -> ControlLoop {
    let mut config = DaemonConfig::default();
    config.avoidance.strategy = strategy;
    ControlLoop::new(config.controller().unwrap(), LoopSettings::from_config(&config), Some(goal))
}

/// Runs `cycles` cycles with the robot at the origin reading `raw` (samples stop after
/// `fed` cycles) and returns the status after each.
fn statuses(control: &mut ControlLoop, raw: [u16; 6], fed: u64, cycles: u64) -> Vec<DaemonStatus> {
    let mut ports = MemoryPorts::default();
    (0..cycles)
        .map(|k| {
            let now = 1_000_000_000 + k * PERIOD_NS;
            if k < fed {
                ports.ir.push(IrSample { seq: k + 1, timestamp_ns: now, raw, reserved: 0 });
                ports.pose.push(PoseSample { seq: k + 1, timestamp_ns: now, x: 0.0, y: 0.0, theta: 0.0 });
            }
            control.cycle(now, &mut ports);
            control.status(now)
        })
        .collect()
}

#[test]
fn the_status_names_the_guarded_strategy_with_its_memory_and_safety_layer() {
    let mut control = control_loop(Strategy::Guarded, Point2::new(0.5, 0.9));
    let all = statuses(&mut control, WALL_AHEAD_OF_S3, 200, 200);
    let last = all.last().unwrap();
    assert_eq!(last.strategy(), Some(Strategy::Guarded));
    assert!(last.remembered_points > 0, "{last:?}");
    let clearance = last.clearance().expect("the wall is near");
    assert!(clearance > 0.0 && clearance < 0.12, "{clearance}");
    assert!((0.0..=1.0).contains(&last.speed_scale));
    assert_eq!(all[0].mode, Mode::Scan as u32, "a cold start scans first");
}

#[test]
fn the_handout_strategy_remembers_nothing_and_never_translates_sideways() {
    let mut control = control_loop(Strategy::Handout, Point2::new(0.0, 1.0));
    let all = statuses(&mut control, FREE, 100, 100);
    for s in &all {
        assert_eq!(s.strategy(), Some(Strategy::Handout));
        assert_eq!((s.remembered_points, s.has_clearance, s.speed_scale), (0, 0, 1.0));
        assert!(s.vy_m_s.abs() < 1e-9, "{s:?}");
    }
    assert!(all.iter().any(|s| s.vx_m_s > 0.01), "it drives forward");
}

#[test]
fn while_inputs_are_stale_the_memory_is_kept_and_the_status_shows_a_robot_at_rest() {
    let mut control = control_loop(Strategy::Guarded, Point2::new(0.5, 0.9));
    let all = statuses(&mut control, WALL_AHEAD_OF_S3, 100, 120);
    let (fresh, stale) = (&all[99], all.last().unwrap());
    assert_eq!(stale.mode, Mode::Stale as u32);
    assert_eq!(stale.remembered_points, fresh.remembered_points);
    assert!(stale.remembered_points > 0);
    assert_eq!((stale.has_clearance, stale.vx_m_s, stale.vy_m_s, stale.speed_scale), (0, 0.0, 0.0, 1.0));
}
