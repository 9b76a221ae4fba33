//! What a sweep writes for one strategy: the per-run CSV, the failed runs' scenario files (each
//! replays with `detour-sim run`) and the success rate against obstacle size and IR noise.

use std::path::{Path, PathBuf};

use super::{Run, obstacle_size_m};
use crate::plot::{PlotError, success_rate};
use crate::simulation::Outcome;

/// Why a sweep's outputs could not be written.
#[derive(Debug, thiserror::Error)]
pub enum OutputError {
    #[error("cannot write into {dir}: {source}; choose a writable directory with --out")]
    Write { dir: PathBuf, source: std::io::Error },
    #[error(transparent)]
    Plot(#[from] PlotError),
}

/// Writes one strategy's per-run CSV, success-rate plots and failed scenarios into `dir`;
/// returns the directory of the failed scenarios.
pub fn write(results: &[Run], dir: &Path) -> Result<PathBuf, OutputError> {
    let failures_dir = dir.join("failures");
    std::fs::create_dir_all(dir)
        .and_then(|()| write_csv(results, &dir.join("sweep-runs.csv")))
        .and_then(|()| write_failures(results, &failures_dir).map(drop))
        .map_err(|source| OutputError::Write { dir: dir.to_path_buf(), source })?;
    let largest = |r: &Run| r.scenario.obstacles.iter().map(obstacle_size_m).fold(0.0, f64::max);
    let by_size = bins(results, &[0.0, 0.1, 0.2, 0.3, 0.4, 10.0], &largest, " m");
    let by_noise = bins(results, &[0.0, 2.0, 4.0, 6.0, 8.0, 10.001], &|r| r.scenario.sensors.noise_raw, "");
    let plots = [
        (
            "success-vs-size.svg",
            "Success rate against the largest obstacle",
            "largest obstacle size",
            &by_size,
        ),
        (
            "success-vs-noise.svg",
            "Success rate against IR noise",
            "IR noise (raw counts, std dev)",
            &by_noise,
        ),
    ];
    for (file, title, label, data) in plots {
        success_rate(&dir.join(file), title, label, data)?;
    }
    Ok(failures_dir)
}

/// The runs binned by `value` between consecutive `edges`: (label, runs, reached) per bin.
fn bins(
    results: &[Run],
    edges: &[f64],
    value: &dyn Fn(&Run) -> f64,
    unit: &str,
) -> Vec<(String, usize, usize)> {
    edges
        .windows(2)
        .map(|w| {
            let inside: Vec<_> = results.iter().filter(|r| (w[0]..w[1]).contains(&value(r))).collect();
            let reached = inside.iter().filter(|r| r.report.outcome == Outcome::Reached).count();
            (format!("{}–{}{unit}", w[0], w[1]), inside.len(), reached)
        })
        .collect()
}

/// Per-run parameters and outcomes as CSV, for plots and analysis.
pub fn write_csv(runs: &[Run], path: &Path) -> std::io::Result<()> {
    use std::io::Write;
    let mut out = std::io::BufWriter::new(std::fs::File::create(path)?);
    writeln!(
        out,
        "seed,outcome,obstacles,largest_obstacle_m,noise_raw,start_theta_rad,final_error_m,time_s,min_clearance_m,path_length_m,free_time_s,\
         beam_half_angle_deg,walkers,contacts_at_fault,contacts_struck,true_final_error_m,max_wheel_scale_error,fault"
    )?;
    for r in runs {
        let largest = r.scenario.obstacles.iter().map(obstacle_size_m).fold(0.0, f64::max);
        write!(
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
        let s = &r.scenario;
        let scale_error = s.physics.wheel_scale.iter().map(|k| (k - 1.0).abs()).fold(0.0, f64::max);
        let fault =
            s.sensors.faults.iter().map(|f| format!("{}:{}", f.kind(), f.sensor())).collect::<Vec<_>>();
        writeln!(
            out,
            ",{:.2},{},{},{},{:.5},{:.4},{}",
            s.sensors.beam_half_angle_deg,
            s.obstacles.iter().filter(|o| o.motion.is_some()).count(),
            r.report.contacts_at_fault,
            r.report.contacts_struck,
            r.report.true_final_error_m,
            scale_error,
            fault.join(" "),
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
