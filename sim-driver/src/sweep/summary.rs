//! A sweep's summary: outcome rates and the distributions of error, time and path over the
//! runs, as JSON (`--json`) and as a text table with one column per strategy.

use std::path::Path;

use serde::Serialize;

use super::Run;
use crate::simulation::Outcome;

/// Nearest-rank percentiles of a set of values (`None` for an empty set).
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Percentiles {
    pub p50: Option<f64>,
    pub p90: Option<f64>,
    pub p99: Option<f64>,
    pub max: Option<f64>,
}

impl Percentiles {
    pub fn of(mut values: Vec<f64>) -> Self {
        values.sort_by(f64::total_cmp);
        let q = |p: f64| values.get(((p * values.len() as f64).ceil() as usize).max(1) - 1).copied();
        Self { p50: q(0.5), p90: q(0.9), p99: q(0.99), max: values.last().copied() }
    }

    /// `p50 …, p90 …, p99 …, max …`, each shown by `show` (`-` where there is none).
    fn render(&self, show: &dyn Fn(f64) -> String) -> String {
        let q = |v: Option<f64>| v.map_or("-".into(), show);
        format!("p50 {}, p90 {}, p99 {}, max {}", q(self.p50), q(self.p90), q(self.p99), q(self.max))
    }
}

/// A run that did not reach its goal, and where its scenario file was written.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Failed {
    pub seed: u64,
    pub outcome: Outcome,
    /// The scenario file to replay it with `detour-sim run` (`None` when none was written).
    pub scenario: Option<String>,
}

/// The summary of one strategy's sweep.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Summary {
    /// The avoidance strategy under test.
    pub strategy: String,
    pub runs: usize,
    pub success_rate: f64,
    /// Runs that ended on a touch: a standing obstacle, or a moving one at fault.
    pub collision_rate: f64,
    /// Runs that ended on a contact at fault with a moving obstacle (part of the collisions).
    pub at_fault_rate: f64,
    /// Runs in which a moving obstacle struck the robot at least once.
    pub struck_rate: f64,
    /// Contacts at fault with moving obstacles, over all runs.
    pub contacts_at_fault: u64,
    /// Contacts in which a moving obstacle struck the robot, over all runs.
    pub contacts_struck: u64,
    pub timeout_rate: f64,
    /// Of the reached runs: the believed final position's distance to the goal (judged).
    pub final_error_m: Percentiles,
    /// Of the reached runs: the true final position's (the believed one's without drift).
    pub true_final_error_m: Percentiles,
    /// Of the reached runs.
    pub time_to_goal_s: Percentiles,
    pub time_ratio_to_free: Percentiles,
    pub path_ratio_to_straight: Percentiles,
    pub runs_per_second: f64,
    pub threads: usize,
    pub failed: Vec<Failed>,
}

impl Summary {
    /// The summary of `runs` of `strategy`, which took `seconds` on `threads` threads; the
    /// failed runs' scenario files are in `failures_dir`.
    pub fn of(
        strategy: &str,
        runs: &[Run],
        seconds: f64,
        threads: usize,
        failures_dir: Option<&Path>,
    ) -> Self {
        let count = |o: Outcome| runs.iter().filter(|r| r.report.outcome == o).count();
        let n = runs.len().max(1) as f64;
        let reached: Vec<&Run> = runs.iter().filter(|r| r.report.outcome == Outcome::Reached).collect();
        let failed = runs
            .iter()
            .filter(|r| r.report.outcome != Outcome::Reached)
            .map(|r| Failed {
                seed: r.seed,
                outcome: r.report.outcome,
                scenario: failures_dir
                    .map(|d| d.join(format!("sweep-{}.toml", r.seed)).display().to_string()),
            })
            .collect();
        Self {
            strategy: strategy.to_owned(),
            runs: runs.len(),
            success_rate: count(Outcome::Reached) as f64 / n,
            collision_rate: count(Outcome::Collision) as f64 / n,
            at_fault_rate: runs.iter().filter(|r| r.report.contacts_at_fault > 0).count() as f64 / n,
            struck_rate: runs.iter().filter(|r| r.report.contacts_struck > 0).count() as f64 / n,
            contacts_at_fault: runs.iter().map(|r| u64::from(r.report.contacts_at_fault)).sum(),
            contacts_struck: runs.iter().map(|r| u64::from(r.report.contacts_struck)).sum(),
            timeout_rate: count(Outcome::Timeout) as f64 / n,
            final_error_m: Percentiles::of(reached.iter().map(|r| r.report.final_error_m).collect()),
            true_final_error_m: Percentiles::of(
                reached.iter().map(|r| r.report.true_final_error_m).collect(),
            ),
            time_to_goal_s: Percentiles::of(reached.iter().map(|r| r.report.time_s).collect()),
            time_ratio_to_free: Percentiles::of(runs.iter().filter_map(Run::time_ratio).collect()),
            path_ratio_to_straight: Percentiles::of(runs.iter().filter_map(Run::path_ratio).collect()),
            runs_per_second: runs.len() as f64 / seconds,
            threads,
            failed,
        }
    }

    /// The rows of the text table: label and value.
    fn rows(&self) -> Vec<(&'static str, String)> {
        let pct = |rate: f64| format!("{:.1} %", rate * 100.0);
        vec![
            ("strategy", self.strategy.clone()),
            ("runs", self.runs.to_string()),
            ("reached", pct(self.success_rate)),
            ("collision", pct(self.collision_rate)),
            (
                "  at fault (moving)",
                format!("{} ({} contacts)", pct(self.at_fault_rate), self.contacts_at_fault),
            ),
            ("struck", format!("{} ({} contacts)", pct(self.struck_rate), self.contacts_struck)),
            ("timeout", pct(self.timeout_rate)),
            ("final error", self.final_error_m.render(&|v| format!("{:.2} mm", v * 1e3))),
            ("true final error", self.true_final_error_m.render(&|v| format!("{:.2} mm", v * 1e3))),
            ("time to goal", self.time_to_goal_s.render(&|v| format!("{v:.1} s"))),
            ("time / no obstacles", self.time_ratio_to_free.render(&|v| format!("{v:.2}"))),
            ("path / straight line", self.path_ratio_to_straight.render(&|v| format!("{v:.2}"))),
            ("throughput", format!("{:.0} runs/s on {} threads", self.runs_per_second, self.threads)),
        ]
    }
}

/// The `--json` output of several strategies' sweeps.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Strategies<'a> {
    pub strategies: &'a [Summary],
}

/// Summaries as text, side by side (one column per strategy), then the failed runs of each.
pub fn render(summaries: &[Summary]) -> String {
    let columns: Vec<_> = summaries.iter().map(Summary::rows).collect();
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
    for summary in summaries.iter().filter(|s| !s.failed.is_empty()) {
        out += &format!(
            "{}: failed runs ({}), replay with `detour-sim sweep --emit SEED`:\n",
            summary.strategy,
            summary.failed.len()
        );
        for f in &summary.failed {
            out += &format!("  {} {}\n", f.seed, f.outcome.name());
        }
    }
    out
}
