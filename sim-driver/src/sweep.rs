//! `detour-sim sweep`: many randomised scenarios, in-process and faster than real time, with
//! the daemon's own loop (`ControlLoop::cycle`) at its rate against the same physics and sensor model as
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
    /// Shapes to draw from (default the three primitives: `circle`, `box`, `wall`). Two composite
    /// shapes may be added: `u`, three walls open toward the start (a trap), and `gap`, two walls
    /// across the way with a gap between them.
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
    /// Pose noise on x and y, standard deviation, metres (default [0, 0]).
    pub pose_noise_m: Range,
    /// Pose noise on θ, standard deviation, radians (default [0, 0]).
    pub pose_noise_rad: Range,
    /// Inner width of a `u`, metres (default [0.30, 0.50]).
    pub u_width_m: Range,
    /// Depth of a `u`, metres (default [0.25, 0.45]).
    pub u_depth_m: Range,
    /// Angle between a `u`'s opening and the direction to the start, radians (default [-0.5, 0.5]).
    pub u_opening_rad: Range,
    /// Width of a `gap`, metres (default [0.28, 0.40]: the body's diameter plus 8 to 20 cm).
    pub gap_width_m: Range,
    /// Length of each wall beside a `gap`, metres (default [0.3, 0.6]).
    pub gap_wall_length_m: Range,
    /// Angle of a `gap`'s walls from square across the start-to-goal line, radians
    /// (default [-0.3, 0.3]).
    pub gap_angle_rad: Range,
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
            pose_noise_m: [0.0, 0.0],
            pose_noise_rad: [0.0, 0.0],
            u_width_m: [0.30, 0.50],
            u_depth_m: [0.25, 0.45],
            u_opening_rad: [-0.5, 0.5],
            gap_width_m: [0.28, 0.40],
            gap_wall_length_m: [0.3, 0.6],
            gap_angle_rad: [-0.3, 0.3],
        }
    }
}

impl SweepConfig {
    pub fn load(path: &Path) -> Result<Self, String> {
        let text =
            std::fs::read_to_string(path).map_err(|e| format!("cannot read {}: {e}", path.display()))?;
        Self::parse(&text, &path.display().to_string())
    }

    /// A sweep file's text; `origin` names it in errors.
    pub fn parse(text: &str, origin: &str) -> Result<Self, String> {
        let config: SweepConfig = toml::from_str(text).map_err(|e| format!("sweep file {origin}: {e}"))?;
        config.validate().map_err(|e| format!("sweep file {origin}: {e}"))?;
        Ok(config)
    }

    fn validate(&self) -> Result<(), String> {
        let ranges = [
            ("circle_radius_m", self.circle_radius_m),
            ("box_side_m", self.box_side_m),
            ("wall_length_m", self.wall_length_m),
            ("goal_distance_m", self.goal_distance_m),
            ("u_width_m", self.u_width_m),
            ("u_depth_m", self.u_depth_m),
            ("gap_width_m", self.gap_width_m),
            ("gap_wall_length_m", self.gap_wall_length_m),
        ];
        for (key, [lo, hi]) in ranges {
            if !(lo > 0.0 && lo <= hi) {
                return Err(format!("`{key}` must be [low, high] with 0 < low <= high"));
            }
        }
        for (key, [lo, hi]) in [
            ("noise_raw", self.noise_raw),
            ("beam_half_angle_deg", self.beam_half_angle_deg),
            ("pose_noise_m", self.pose_noise_m),
            ("pose_noise_rad", self.pose_noise_rad),
        ] {
            if !(lo >= 0.0 && lo <= hi) {
                return Err(format!("`{key}` must be [low, high] with 0 <= low <= high"));
            }
        }
        if self.obstacle_count[0] > self.obstacle_count[1] {
            return Err("`obstacle_count` must be [low, high] with low <= high".into());
        }
        if let Some(bad) = self.shapes.iter().find(|s| !SHAPES.contains(&s.as_str())) {
            return Err(format!("`shapes`: unknown shape {bad:?} ({})", SHAPES.join(", ")));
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
            pose_noise_m: draw(self.pose_noise_m),
            pose_noise_rad: draw(self.pose_noise_rad),
            seed: run_seed,
            ..SensorSettings::default()
        };
        let mut obstacles = Vec::new();
        let count = rng.random_range(self.obstacle_count[0]..=self.obstacle_count[1]);
        let keep_clear = [Point2::origin(), goal];
        let mut attempts = 0;
        let mut count_placed = 0;
        while count_placed < count && attempts < 100 {
            attempts += 1;
            let candidate = self.obstacle(&mut rng, &goal);
            // Start and goal at least d_free (10 cm) from every obstacle: not already at risk.
            let world = World { obstacles: candidate.clone() };
            if keep_clear.iter().all(|p| world.clearance(p, 0.20) > 0.0) {
                count_placed += 1;
                obstacles.extend(candidate);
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

    /// One obstacle drawn from the ranges: a primitive, or the walls of a composite shape.
    fn obstacle(&self, rng: &mut StdRng, goal: &Point2<f64>) -> Vec<Obstacle> {
        let mut draw = |[lo, hi]: Range| if hi > lo { rng.random_range(lo..=hi) } else { lo };
        let along_line = goal.coords * draw(self.along);
        let across = Vector2::new(-goal.y, goal.x).normalize() * draw(self.across_m);
        let centre = along_line + across;
        let angle = draw([-PI, PI]);
        let shape = self.shapes[rng.random_range(0..self.shapes.len())].as_str();
        let mut draw = |[lo, hi]: Range| if hi > lo { rng.random_range(lo..=hi) } else { lo };
        let centre = Point2::from(centre);
        // The direction from the obstacle back to the start (the origin).
        let to_start = (-centre.coords).y.atan2(-centre.coords.x);
        match shape {
            "circle" => {
                vec![Obstacle::Circle { x: centre.x, y: centre.y, radius: draw(self.circle_radius_m) }]
            }
            "box" => vec![Obstacle::Box {
                x: centre.x,
                y: centre.y,
                width: draw(self.box_side_m),
                height: draw(self.box_side_m),
                angle,
            }],
            "u" => {
                // Open toward the start: the robot drives into it on its way to the goal.
                let frame = Rotation2::new(to_start + draw(self.u_opening_rad));
                let (half_width, depth) = (draw(self.u_width_m) / 2.0, draw(self.u_depth_m));
                let corner = |x: f64, y: f64| centre + frame * Vector2::new(x, y);
                let (back_left, back_right) =
                    (corner(-depth / 2.0, half_width), corner(-depth / 2.0, -half_width));
                let (open_left, open_right) =
                    (corner(depth / 2.0, half_width), corner(depth / 2.0, -half_width));
                vec![wall(back_left, back_right), wall(back_left, open_left), wall(back_right, open_right)]
            }
            "gap" => {
                let across = Rotation2::new(to_start + PI / 2.0 + draw(self.gap_angle_rad)) * Vector2::x();
                let half_gap = draw(self.gap_width_m) / 2.0;
                let (left, right) = (draw(self.gap_wall_length_m), draw(self.gap_wall_length_m));
                vec![
                    wall(centre + across * half_gap, centre + across * (half_gap + left)),
                    wall(centre - across * half_gap, centre - across * (half_gap + right)),
                ]
            }
            _ => {
                let half = Rotation2::new(angle) * Vector2::new(draw(self.wall_length_m) / 2.0, 0.0);
                vec![wall(centre - half, centre + half)]
            }
        }
    }
}

/// Every shape a sweep file may name.
pub const SHAPES: [&str; 5] = ["circle", "box", "wall", "u", "gap"];

fn wall(a: Point2<f64>, b: Point2<f64>) -> Obstacle {
    Obstacle::Wall { x0: a.x, y0: a.y, x1: b.x, y1: b.y }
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
    /// Time to the goal of the same start and goal without the obstacles, seconds (`None` if
    /// that run did not reach it either).
    pub free_time_s: Option<f64>,
}

impl Run {
    /// Time to goal over the time without obstacles (reached runs only).
    pub fn time_ratio(&self) -> Option<f64> {
        (self.report.outcome == Outcome::Reached).then_some(())?;
        self.free_time_s.map(|free| self.report.time_s / free)
    }

    /// Path length over the straight line from start to goal (reached runs only).
    pub fn path_ratio(&self) -> Option<f64> {
        let straight = (self.scenario.goal.x - self.scenario.start.x)
            .hypot(self.scenario.goal.y - self.scenario.start.y);
        (self.report.outcome == Outcome::Reached && straight > 0.0)
            .then(|| self.report.path_length_m / straight)
    }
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
                    let run = |s: &Scenario| run_in_process(s, daemon, None).expect("validated geometry");
                    let report = run(&scenario);
                    let free = run(&Scenario { obstacles: Vec::new(), ..scenario.clone() });
                    let free_time_s = (free.outcome == Outcome::Reached).then_some(free.time_s);
                    results.lock().expect("no thread panics holding it").push(Run {
                        seed,
                        scenario,
                        report,
                        free_time_s,
                    });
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
pub fn percentiles(mut values: Vec<f64>) -> serde_json::Value {
    values.sort_by(f64::total_cmp);
    let q = |p: f64| values.get(((p * values.len() as f64).ceil() as usize).max(1) - 1).copied();
    json!({"p50": q(0.5), "p90": q(0.9), "p99": q(0.99), "max": values.last().copied()})
}

/// The sweep's summary as one JSON object; `strategy` names the avoidance strategy under test.
pub fn summary(
    strategy: &str,
    runs: &[Run],
    seconds: f64,
    threads: usize,
    failures_dir: Option<&Path>,
) -> serde_json::Value {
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
        "strategy": strategy,
        "runs": runs.len(),
        "success_rate": count(Outcome::Reached) as f64 / n,
        "collision_rate": count(Outcome::Collision) as f64 / n,
        "timeout_rate": count(Outcome::Timeout) as f64 / n,
        "final_error_m": percentiles(reached.iter().map(|r| r.report.final_error_m).collect()),
        "time_to_goal_s": percentiles(reached.iter().map(|r| r.report.time_s).collect()),
        "time_ratio_to_free": percentiles(runs.iter().filter_map(Run::time_ratio).collect()),
        "path_ratio_to_straight": percentiles(runs.iter().filter_map(Run::path_ratio).collect()),
        "runs_per_second": runs.len() as f64 / seconds,
        "threads": threads,
        "failed": failed,
    })
}

/// The rows of the text summary: label and value, one summary per column.
fn rows(summary: &serde_json::Value) -> Vec<(&'static str, String)> {
    let pct = |k: &str| format!("{:.1} %", summary[k].as_f64().unwrap_or(0.0) * 100.0);
    let quartet = |k: &str, show: &dyn Fn(f64) -> String| {
        let q = |p: &str| summary[k][p].as_f64().map_or("-".into(), show);
        format!("p50 {}, p90 {}, p99 {}, max {}", q("p50"), q("p90"), q("p99"), q("max"))
    };
    vec![
        ("strategy", summary["strategy"].as_str().unwrap_or("").to_owned()),
        ("runs", summary["runs"].to_string()),
        ("reached", pct("success_rate")),
        ("collision", pct("collision_rate")),
        ("timeout", pct("timeout_rate")),
        ("final error", quartet("final_error_m", &|v| format!("{:.2} mm", v * 1e3))),
        ("time to goal", quartet("time_to_goal_s", &|v| format!("{v:.1} s"))),
        ("time / no obstacles", quartet("time_ratio_to_free", &|v| format!("{v:.2}"))),
        ("path / straight line", quartet("path_ratio_to_straight", &|v| format!("{v:.2}"))),
        (
            "throughput",
            format!(
                "{:.0} runs/s on {} threads",
                summary["runs_per_second"].as_f64().unwrap_or(0.0),
                summary["threads"]
            ),
        ),
    ]
}

/// Summaries as text, side by side (one column per strategy), then the failed runs of each.
pub fn render(summaries: &[serde_json::Value]) -> String {
    let columns: Vec<_> = summaries.iter().map(rows).collect();
    let widths: Vec<usize> =
        columns.iter().map(|c| c.iter().map(|(_, v)| v.chars().count()).max().unwrap_or(0)).collect();
    let mut out = String::new();
    for (i, (label, _)) in columns.first().into_iter().flatten().enumerate() {
        out += &format!("{label:<21}:");
        for (column, width) in columns.iter().zip(&widths) {
            out += &format!(" {:<width$} |", column[i].1);
        }
        out.pop();
        out = out.trim_end().to_owned() + "\n";
    }
    for summary in summaries {
        let failed = summary["failed"].as_array().map_or(&[][..], Vec::as_slice);
        if !failed.is_empty() {
            out += &format!(
                "{}: failed runs ({}), replay with `detour-sim sweep --emit SEED`:\n",
                summary["strategy"].as_str().unwrap_or(""),
                failed.len()
            );
            for f in failed {
                out += &format!("  {} {}\n", f["seed"], f["outcome"].as_str().unwrap_or(""));
            }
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
        "seed,outcome,obstacles,largest_obstacle_m,noise_raw,start_theta_rad,final_error_m,time_s,min_clearance_m,path_length_m,free_time_s"
    )?;
    for r in runs {
        let largest = r.scenario.obstacles.iter().map(obstacle_size_m).fold(0.0, f64::max);
        writeln!(
            out,
            "{},{:?},{},{:.3},{:.2},{:.3},{:.5},{:.2},{},{:.3},{}",
            r.seed,
            r.report.outcome,
            r.scenario.obstacles.len(),
            largest,
            r.scenario.sensors.noise_raw,
            r.scenario.start.theta,
            r.report.final_error_m,
            r.report.time_s,
            r.report.min_clearance_m.map_or(String::new(), |c| format!("{c:.4}")),
            r.report.path_length_m,
            r.free_time_s.map_or(String::new(), |t| format!("{t:.2}")),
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
