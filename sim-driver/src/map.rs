//! What a run's plot and MCAP show beside its rows: where it started, its goal and obstacles
//! when they are known, and the plot's title. A scenario knows them all; a daemon's record
//! knows the start and the goal only (a real robot's obstacles are in no file), so its plot
//! shows instead where the IR beams met something.

use crate::record::Recorder;
use crate::scenario::Scenario;
use crate::simulation::{Outcome, Report};
use crate::world::WorldObstacle;

/// The world of one drawn run.
#[derive(Debug, Clone)]
pub struct RunMap<'a> {
    pub title: String,
    pub start: (f64, f64),
    /// `None` when the run never had one (a daemon that was never sent a goal).
    pub goal: Option<(f64, f64)>,
    /// Standing and moving, indexed as the recorder's `moving` indices are.
    pub obstacles: &'a [WorldObstacle],
    /// The IR rays at the last row are drawn: the run ended in a collision.
    pub rays_at_end: bool,
    /// Readings nearer than this, metres, are drawn as the points where the beams met
    /// something (`None`: not drawn, the obstacles themselves are known).
    pub ir_hits_below_m: Option<f64>,
}

impl<'a> RunMap<'a> {
    /// The map of a simulated run: the scenario's world, titled with the run's outcome.
    pub fn of_run(scenario: &'a Scenario, recorder: &Recorder, report: &Report) -> Self {
        let strategy = recorder.rows.iter().find_map(|r| r.controller).map_or("", |c| c.view.strategy.name());
        let contacts = if report.contacts_struck + report.contacts_at_fault > 0 {
            format!(", contacts {} struck / {} at fault", report.contacts_struck, report.contacts_at_fault)
        } else {
            String::new()
        };
        let title = format!(
            "{} ({strategy}): {:?}, final error {:.1} mm, {:.1} s{contacts}",
            scenario.name,
            report.outcome,
            report.final_error_m * 1000.0,
            report.time_s
        );
        Self { title, rays_at_end: report.outcome == Outcome::Collision, ..Self::of_scenario(scenario) }
    }

    /// The scenario's world, titled with its name.
    pub fn of_scenario(scenario: &'a Scenario) -> Self {
        Self {
            title: scenario.name.clone(),
            start: (scenario.start.x, scenario.start.y),
            goal: Some((scenario.goal.x, scenario.goal.y)),
            obstacles: &scenario.obstacles,
            rays_at_end: false,
            ir_hits_below_m: None,
        }
    }
}
