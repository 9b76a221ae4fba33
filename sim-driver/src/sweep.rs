//! `detour-sim sweep`: many randomised scenarios, in-process and faster than real time, with
//! the core's `step` at the daemon's loop rate against the same physics and sensor model as
//! `detour-sim run`. Every run is reproducible from its seed: `--emit SEED` writes the scenario
//! file that `detour-sim run` plays through the real daemon.

use std::f64::consts::PI;
use std::path::{Path, PathBuf};
use std::sync::Mutex;
use std::sync::atomic::{AtomicUsize, Ordering};

use detour_control::config::DaemonConfig;
use nalgebra::{Point2, Rotation2, Vector2};
use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};
use serde::{Deserialize, Serialize};
use serde_json::json;

use crate::scenario::{GoalPoint, PhysicsSettings, Scenario, SensorSettings, Start};
use crate::simulation::{Outcome, Report, run_in_process};
use crate::world::{Obstacle, World};

/// An inclusive range `[low, high]` to draw from uniformly.
pub type Range = [f64; 2];

/// The sweep file: ranges to draw each run's scenario from. Every key is optional.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SweepConfig {
    /// Number of runs (default 500; `--runs` overrides).
    pub runs: usize,
    /// Seed of the whole sweep (default 1); run i uses seed `seed · 1 000 003 + i`.
    pub seed: u64,
    /// Simulated seconds before a run is a timeout (default 60).
    pub timeout_s: f64,
    /// Number of obstacles, inclusive (default [1, 3]).
    pub obstacle_count: [usize; 2],
    /// Shapes to draw from (default all three).
    pub shapes: Vec<String>,
    /// Circle radius, metres (default [0.03, 0.15]).
    pub circle_radius_m: Range,
    /// Box side lengths, metres (default [0.05, 0.30]).
    pub box_side_m: Range,
    /// Wall length, metres (default [0.2, 0.6]).
    pub wall_length_m: Range,
    /// Obstacle centre: fraction of the way from start to goal (default [0.25, 0.75]).
    pub along: Range,
    /// Obstacle centre: offset across the start-to-goal line, metres (default [-0.2, 0.2]).
    pub across_m: Range,
    /// Start heading, radians (default [-π, π]).
    pub start_theta_rad: Range,
    /// Goal distance from the start (the origin), metres (default [0.8, 1.5]).
    pub goal_distance_m: Range,
    /// Goal bearing from the start, radians (default [0, π/2]).
    pub goal_bearing_rad: Range,
    /// IR noise, raw counts (default [0, 10]).
    pub noise_raw: Range,
    /// IR beam half-angle, degrees (default [10, 10]).
    pub beam_half_angle_deg: Range,
}

impl Default for SweepConfig {
    fn default() -> Self {
        Self {
            runs: 500,
            seed: 1,
            timeout_s: 60.0,
            obstacle_count: [1, 3],
            shapes: vec!["circle".into(), "box".into(), "wall".into()],
            circle_radius_m: [0.03, 0.15],
            box_side_m: [0.05, 0.30],
            wall_length_m: [0.2, 0.6],
            along: [0.25, 0.75],
            across_m: [-0.2, 0.2],
            start_theta_rad: [-PI, PI],
            goal_distance_m: [0.8, 1.5],
            goal_bearing_rad: [0.0, PI / 2.0],
            noise_raw: [0.0, 10.0],
            beam_half_angle_deg: [10.0, 10.0],
        }
    }
}

impl SweepConfig {
    pub fn load(path: &Path) -> Result<Self, String> {
        let text =
            std::fs::read_to_string(path).map_err(|e| format!("cannot read {}: {e}", path.display()))?;
        let config: SweepConfig =
            toml::from_str(&text).map_err(|e| format!("sweep file {}: {e}", path.display()))?;
        config.validate().map_err(|e| format!("sweep file {}: {e}", path.display()))?;
        Ok(config)
    }

    fn validate(&self) -> Result<(), String> {
        let ranges = [
            ("circle_radius_m", self.circle_radius_m),
            ("box_side_m", self.box_side_m),
            ("wall_length_m", self.wall_length_m),
            ("goal_distance_m", self.goal_distance_m),
        ];
        for (key, [lo, hi]) in ranges {
            if !(lo > 0.0 && lo <= hi) {
                return Err(format!("`{key}` must be [low, high] with 0 < low <= high"));
            }
        }
        for (key, [lo, hi]) in
            [("noise_raw", self.noise_raw), ("beam_half_angle_deg", self.beam_half_angle_deg)]
        {
            if !(lo >= 0.0 && lo <= hi) {
                return Err(format!("`{key}` must be [low, high] with 0 <= low <= high"));
            }
        }
        if self.obstacle_count[0] > self.obstacle_count[1] {
            return Err("`obstacle_count` must be [low, high] with low <= high".into());
        }
        if let Some(bad) = self.shapes.iter().find(|s| !matches!(s.as_str(), "circle" | "box" | "wall")) {
            return Err(format!("`shapes`: unknown shape {bad:?} (circle, box, wall)"));
        }
        if self.shapes.is_empty() && self.obstacle_count[1] > 0 {
            return Err("`shapes` must name at least one shape".into());
        }
        Ok(())
    }

    /// The seed of run `index`.
    pub fn run_seed(&self, index: usize) -> u64 {
        self.seed.wrapping_mul(1_000_003).wrapping_add(index as u64)
    }

    /// The scenario of a run seed: deterministic, whatever thread draws it.
    pub fn scenario(&self, run_seed: u64) -> Scenario {
        let mut rng = StdRng::seed_from_u64(run_seed);
        let mut draw = |[lo, hi]: Range| if hi > lo { rng.random_range(lo..=hi) } else { lo };
        let bearing = draw(self.goal_bearing_rad);
        let goal = Point2::from(Rotation2::new(bearing) * Vector2::new(draw(self.goal_distance_m), 0.0));
        let start_theta = draw(self.start_theta_rad);
        let sensors = SensorSettings {
            noise_raw: draw(self.noise_raw),
            beam_half_angle_deg: draw(self.beam_half_angle_deg),
            seed: run_seed,
            ..SensorSettings::default()
        };
        let mut obstacles = Vec::new();
        let count = rng.random_range(self.obstacle_count[0]..=self.obstacle_count[1]);
        let keep_clear = [Point2::origin(), goal];
        let mut attempts = 0;
        while obstacles.len() < count && attempts < 100 {
            attempts += 1;
            let candidate = self.obstacle(&mut rng, &goal);
            // Start and goal at least d_free (10 cm) from every obstacle: not already at risk.
            let world = World { obstacles: vec![candidate] };
            if keep_clear.iter().all(|p| world.clearance(p, 0.20) > 0.0) {
                obstacles.push(candidate);
            }
        }
        Scenario {
            name: format!("sweep-{run_seed}"),
            timeout_s: self.timeout_s,
            start: Start { x: 0.0, y: 0.0, theta: start_theta },
            goal: GoalPoint { x: goal.x, y: goal.y },
            obstacles,
            sensors,
            physics: PhysicsSettings::default(),
        }
    }

    fn obstacle(&self, rng: &mut StdRng, goal: &Point2<f64>) -> Obstacle {
        let mut draw = |[lo, hi]: Range| if hi > lo { rng.random_range(lo..=hi) } else { lo };
        let along_line = goal.coords * draw(self.along);
        let across = Vector2::new(-goal.y, goal.x).normalize() * draw(self.across_m);
        let centre = along_line + across;
        let angle = draw([-PI, PI]);
        let shape = self.shapes[rng.random_range(0..self.shapes.len())].as_str();
        let mut draw = |[lo, hi]: Range| if hi > lo { rng.random_range(lo..=hi) } else { lo };
        match shape {
            "circle" => Obstacle::Circle { x: centre.x, y: centre.y, radius: draw(self.circle_radius_m) },
            "box" => Obstacle::Box {
                x: centre.x,
                y: centre.y,
                width: draw(self.box_side_m),
                height: draw(self.box_side_m),
                angle,
            },
            _ => {
                let half = Rotation2::new(angle) * Vector2::new(draw(self.wall_length_m) / 2.0, 0.0);
                Obstacle::Wall {
                    x0: centre.x - half.x,
                    y0: centre.y - half.y,
                    x1: centre.x + half.x,
                    y1: centre.y + half.y,
                }
            }
        }
    }
}

/// The size of an obstacle for binning: a circle's diameter, a box's longer side, a wall's length.
pub fn obstacle_size_m(o: &Obstacle) -> f64 {
    match *o {
        Obstacle::Circle { radius, .. } => 2.0 * radius,
        Obstacle::Box { width, height, .. } => width.max(height),
        Obstacle::Wall { x0, y0, x1, y1 } => (x1 - x0).hypot(y1 - y0),
    }
}

/// One finished run.
#[derive(Debug, Clone)]
pub struct Run {
    pub seed: u64,
    pub scenario: Scenario,
    pub report: Report,
}

/// Runs `config.runs` scenarios on `threads` threads, each through the loop `daemon`
/// configures; stops taking new runs once `stop` is set.
pub fn sweep(
    config: &SweepConfig,
    daemon: &DaemonConfig,
    threads: usize,
    progress: &indicatif::ProgressBar,
    stop: &std::sync::atomic::AtomicBool,
) -> Vec<Run> {
    let next = AtomicUsize::new(0);
    let results = Mutex::new(Vec::with_capacity(config.runs));
    std::thread::scope(|scope| {
        for _ in 0..threads.max(1) {
            scope.spawn(|| {
                loop {
                    let index = next.fetch_add(1, Ordering::Relaxed);
                    if index >= config.runs || stop.load(Ordering::Relaxed) {
                        break;
                    }
                    let seed = config.run_seed(index);
                    let scenario = config.scenario(seed);
                    let report = run_in_process(&scenario, daemon, None).expect("validated geometry");
                    results.lock().expect("no thread panics holding it").push(Run { seed, scenario, report });
                    progress.inc(1);
                }
            });
        }
    });
    let mut runs = results.into_inner().expect("threads joined");
    runs.sort_by_key(|r| r.seed);
    runs
}

/// Nearest-rank percentiles of `values` (empty: nulls).
fn percentiles(mut values: Vec<f64>) -> serde_json::Value {
    values.sort_by(f64::total_cmp);
    let q = |p: f64| values.get(((p * values.len() as f64).ceil() as usize).max(1) - 1).copied();
    json!({"p50": q(0.5), "p90": q(0.9), "p99": q(0.99), "max": values.last().copied()})
}

/// The sweep's summary as one JSON object.
pub fn summary(runs: &[Run], seconds: f64, threads: usize, failures_dir: Option<&Path>) -> serde_json::Value {
    let count = |o: Outcome| runs.iter().filter(|r| r.report.outcome == o).count();
    let n = runs.len().max(1) as f64;
    let reached: Vec<&Run> = runs.iter().filter(|r| r.report.outcome == Outcome::Reached).collect();
    let failed: Vec<serde_json::Value> = runs
        .iter()
        .filter(|r| r.report.outcome != Outcome::Reached)
        .map(|r| {
            let file = failures_dir.map(|d| d.join(format!("sweep-{}.toml", r.seed)).display().to_string());
            json!({"seed": r.seed, "outcome": r.report.outcome, "scenario": file})
        })
        .collect();
    json!({
        "runs": runs.len(),
        "success_rate": count(Outcome::Reached) as f64 / n,
        "collision_rate": count(Outcome::Collision) as f64 / n,
        "timeout_rate": count(Outcome::Timeout) as f64 / n,
        "final_error_m": percentiles(reached.iter().map(|r| r.report.final_error_m).collect()),
        "time_to_goal_s": percentiles(reached.iter().map(|r| r.report.time_s).collect()),
        "runs_per_second": runs.len() as f64 / seconds,
        "threads": threads,
        "failed": failed,
    })
}

/// The summary as text.
pub fn render(summary: &serde_json::Value) -> String {
    let pct = |k: &str| summary[k].as_f64().unwrap_or(0.0) * 100.0;
    let mm =
        |k: &str| summary["final_error_m"][k].as_f64().map_or("-".into(), |v| format!("{:.2} mm", v * 1e3));
    let s = |k: &str| summary["time_to_goal_s"][k].as_f64().map_or("-".into(), |v| format!("{v:.1} s"));
    let failed = summary["failed"].as_array().map_or(0, Vec::len);
    let mut out = format!(
        "runs              : {}\nreached           : {:.1} %\ncollision         : {:.1} %\ntimeout           : {:.1} %\nfinal error       : p50 {}, p90 {}, p99 {}, max {}\ntime to goal      : p50 {}, p90 {}, p99 {}, max {}\nthroughput        : {:.0} runs/s on {} threads\n",
        summary["runs"],
        pct("success_rate"),
        pct("collision_rate"),
        pct("timeout_rate"),
        mm("p50"),
        mm("p90"),
        mm("p99"),
        mm("max"),
        s("p50"),
        s("p90"),
        s("p99"),
        s("max"),
        summary["runs_per_second"].as_f64().unwrap_or(0.0),
        summary["threads"],
    );
    if failed > 0 {
        out += &format!("failed runs ({failed}), replay with `detour-sim sweep --emit SEED`:\n");
        for f in summary["failed"].as_array().into_iter().flatten() {
            out += &format!("  {} {}\n", f["seed"], f["outcome"].as_str().unwrap_or(""));
        }
    }
    out
}

/// Per-run parameters and outcomes as CSV, for plots and analysis.
pub fn write_csv(runs: &[Run], path: &Path) -> std::io::Result<()> {
    use std::io::Write;
    let mut out = std::io::BufWriter::new(std::fs::File::create(path)?);
    writeln!(
        out,
        "seed,outcome,obstacles,largest_obstacle_m,noise_raw,start_theta_rad,final_error_m,time_s,min_clearance_m"
    )?;
    for r in runs {
        let largest = r.scenario.obstacles.iter().map(obstacle_size_m).fold(0.0, f64::max);
        writeln!(
            out,
            "{},{:?},{},{:.3},{:.2},{:.3},{:.5},{:.2},{}",
            r.seed,
            r.report.outcome,
            r.scenario.obstacles.len(),
            largest,
            r.scenario.sensors.noise_raw,
            r.scenario.start.theta,
            r.report.final_error_m,
            r.report.time_s,
            r.report.min_clearance_m.map_or(String::new(), |c| format!("{c:.4}")),
        )?;
    }
    Ok(())
}

/// Writes each failed run's scenario file into `dir`; returns the paths.
pub fn write_failures(runs: &[Run], dir: &Path) -> std::io::Result<Vec<PathBuf>> {
    std::fs::create_dir_all(dir)?;
    runs.iter()
        .filter(|r| r.report.outcome != Outcome::Reached)
        .map(|r| {
            let path = dir.join(format!("sweep-{}.toml", r.seed));
            std::fs::write(&path, r.scenario.to_toml()).map(|()| path)
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_run_seed_always_draws_the_same_scenario() {
        let config = SweepConfig::default();
        assert_eq!(config.scenario(config.run_seed(7)), config.scenario(config.run_seed(7)));
        assert_ne!(config.scenario(config.run_seed(7)), config.scenario(config.run_seed(8)));
    }

    #[test]
    fn drawn_scenarios_respect_the_ranges_and_leave_start_and_goal_clear() {
        let config = SweepConfig::default();
        for i in 0..200 {
            let s = config.scenario(config.run_seed(i));
            assert!(s.obstacles.len() <= 3);
            let goal = Point2::new(s.goal.x, s.goal.y);
            let d = goal.coords.norm();
            assert!((0.8..=1.5).contains(&d), "{d}");
            assert!((0.0..=10.0).contains(&s.sensors.noise_raw));
            let world = s.world();
            assert!(world.clearance(&Point2::origin(), 0.1) > 0.0 && world.clearance(&goal, 0.1) > 0.0);
            // The generated file parses back to the same scenario.
            assert_eq!(Scenario::parse(&s.to_toml(), "roundtrip").unwrap(), s);
        }
    }

    #[test]
    fn a_bad_sweep_file_names_the_key() {
        let err = toml::from_str::<SweepConfig>("runs = 5\nbogus = 1\n").unwrap_err().to_string();
        assert!(err.contains("bogus"), "{err}");
        let bad = SweepConfig { circle_radius_m: [0.2, 0.1], ..Default::default() };
        assert!(bad.validate().unwrap_err().contains("circle_radius_m"));
    }
}
