//! `detourd calibrate TABLE.csv`: fits Eq. (4.15) to a sensor's measured table by both
//! least-squares methods of the core, and prints the `[ir]` section to paste into the config.

use std::path::Path;

use detour_core::ir_calibration::{
    CalibrationPoint, CalibrationReport, IrModel, Residuals, TableError, parse_table,
};
use plotters::prelude::*;

/// Why calibration failed.
#[derive(Debug, thiserror::Error)]
pub enum CalibrateError {
    #[error("cannot read {path}: {source}")]
    Read { path: String, source: std::io::Error },
    #[error("{path}: {source}")]
    Table { path: String, source: TableError },
    #[error("{path}: {source}")]
    Fit { path: String, source: detour_core::ir_calibration::FitError },
    #[error("cannot draw {path}: {message}")]
    Plot { path: String, message: String },
}

/// Reads and fits a `V_raw,d_m` table.
pub fn fit_file(path: &Path) -> Result<(Vec<CalibrationPoint>, CalibrationReport), CalibrateError> {
    let shown = path.display().to_string();
    let text = std::fs::read_to_string(path)
        .map_err(|source| CalibrateError::Read { path: shown.clone(), source })?;
    let points =
        parse_table(&text).map_err(|source| CalibrateError::Table { path: shown.clone(), source })?;
    let report =
        CalibrationReport::fit(&points).map_err(|source| CalibrateError::Fit { path: shown, source })?;
    Ok((points, report))
}

/// The report as text: both fits, their residuals, and the TOML to paste.
pub fn render(points: &[CalibrationPoint], report: &CalibrationReport) -> String {
    let row = |name: &str, (m, r): (IrModel, Residuals)| {
        format!(
            "{name:<22} c1 = {:.6} m   c2 = {:.7}   RMS {:.2} mm   max {:.2} mm\n",
            m.c1,
            m.c2,
            r.rms_m * 1e3,
            r.max_abs_m * 1e3
        )
    };
    let best = report.best();
    let which = if best == report.nonlinear.0 { "Levenberg-Marquardt" } else { "log-linear" };
    format!(
        "Eq. (4.15) d = c1 * exp(-c2 * sqrt(V_raw)) fitted to {} points\n{}{}\nBest fit ({which}); paste into the daemon's configuration:\n\n[ir]\nc1 = {}\nc2 = {}\n",
        points.len(),
        row("log-linear", report.log_linear),
        row("Levenberg-Marquardt", report.nonlinear),
        best.c1,
        best.c2
    )
}

/// Draws the points and both fitted curves.
pub fn plot(
    path: &Path,
    points: &[CalibrationPoint],
    report: &CalibrationReport,
) -> Result<(), CalibrateError> {
    draw(path, points, report)
        .map_err(|e| CalibrateError::Plot { path: path.display().to_string(), message: e.to_string() })
}

fn draw(
    path: &Path,
    points: &[CalibrationPoint],
    report: &CalibrationReport,
) -> Result<(), Box<dyn std::error::Error>> {
    let max_raw = points.iter().map(|p| p.raw).fold(0.0, f64::max) * 1.05;
    let max_d = points.iter().map(|p| p.distance_m).fold(0.0, f64::max) * 1.15;
    let root = SVGBackend::new(path, (800, 520)).into_drawing_area();
    root.fill(&WHITE)?;
    let mut chart = ChartBuilder::on(&root)
        .caption("IR calibration: d = c1·exp(−c2·√V_raw)", ("sans-serif", 20))
        .margin(15)
        .x_label_area_size(40)
        .y_label_area_size(55)
        .build_cartesian_2d(0.0..max_raw, 0.0..max_d)?;
    chart.configure_mesh().x_desc("V_raw (ADC counts)").y_desc("d (m)").draw()?;
    let curves = [
        ("log-linear", report.log_linear, RGBColor(255, 127, 14)),
        ("Levenberg–Marquardt", report.nonlinear, RGBColor(31, 119, 180)),
    ];
    for (name, (model, residuals), colour) in curves {
        let line = (0..=400).map(|i| {
            let raw = max_raw * i as f64 / 400.0;
            (raw, model.distance(raw).min(max_d))
        });
        chart
            .draw_series(LineSeries::new(line, colour.stroke_width(2)))?
            .label(format!(
                "{name}: c1 = {:.4}, c2 = {:.5}, RMS {:.2} mm",
                model.c1,
                model.c2,
                residuals.rms_m * 1e3
            ))
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], colour.stroke_width(2)));
    }
    chart
        .draw_series(points.iter().map(|p| Circle::new((p.raw, p.distance_m), 4, BLACK.filled())))?
        .label("measured")
        .legend(|(x, y)| Circle::new((x + 10, y), 4, BLACK.filled()));
    chart.configure_series_labels().background_style(WHITE.mix(0.85)).border_style(BLACK).draw()?;
    root.present()?;
    Ok(())
}
