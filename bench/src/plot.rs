//! Latency distributions as SVG: one CDF per figure, its baseline dashed in the same colour.

use std::path::{Path, PathBuf};

use plotters::prelude::*;

use super::Figure;

const COLOURS: [RGBColor; 8] = [
    RGBColor(31, 119, 180),
    RGBColor(214, 39, 40),
    RGBColor(44, 160, 44),
    RGBColor(148, 103, 189),
    RGBColor(255, 127, 14),
    RGBColor(23, 190, 207),
    RGBColor(140, 86, 75),
    RGBColor(227, 119, 194),
];

/// (x, percentile) points of a sorted sample, thinned to at most 400 points.
fn cdf_points(sorted: &[f64]) -> Vec<(f64, f64)> {
    let step = (sorted.len() / 400).max(1);
    (0..sorted.len())
        .step_by(step)
        .chain(std::iter::once(sorted.len().saturating_sub(1)))
        .map(|i| (sorted[i].max(1.0) / 1e3, (i + 1) as f64 / sorted.len() as f64 * 100.0))
        .collect()
}

/// Why a distribution plot could not be drawn.
#[derive(Debug, thiserror::Error)]
#[error("cannot draw {path}: {message}; check that --out is a writable directory")]
pub struct PlotError {
    pub path: PathBuf,
    /// The drawing back end's own words.
    pub message: String,
}

/// Draws the cumulative distributions of `figures` (and their baselines) into an SVG at `path`.
pub fn cdf(path: &Path, title: &str, figures: &[&Figure]) -> Result<(), PlotError> {
    draw(path, title, figures).map_err(|e| PlotError { path: path.to_path_buf(), message: e.to_string() })
}

fn draw(path: &Path, title: &str, figures: &[&Figure]) -> Result<(), Box<dyn std::error::Error>> {
    let all = figures
        .iter()
        .flat_map(|f| std::iter::once(&f.value.sorted).chain(f.baseline.as_ref().map(|b| &b.value.sorted)));
    let (lo, hi) = all
        .flat_map(|s| s.first().into_iter().chain(s.last()))
        .fold((f64::MAX, 0.0f64), |(lo, hi), &v| (lo.min(v.max(1.0)), hi.max(v)));
    let (lo_us, hi_us) = ((lo / 1e3 * 0.8).max(1e-3), (hi / 1e3 * 1.25).max(lo / 1e3 * 2.0));
    let root = SVGBackend::new(path, (900, 560)).into_drawing_area();
    root.fill(&WHITE)?;
    let mut chart = ChartBuilder::on(&root)
        .caption(format!("{title}: cumulative distribution (dashed: baseline)"), ("sans-serif", 18))
        .margin(12)
        .x_label_area_size(40)
        .y_label_area_size(50)
        .build_cartesian_2d((lo_us..hi_us).log_scale(), 0.0..100.0)?;
    chart.configure_mesh().x_desc("microseconds (log)").y_desc("percent of samples ≤ x").draw()?;
    for (i, f) in figures.iter().enumerate().filter(|(_, f)| !f.value.sorted.is_empty()) {
        let colour = COLOURS[i % COLOURS.len()];
        chart
            .draw_series(LineSeries::new(cdf_points(&f.value.sorted), colour.stroke_width(2)))?
            .label(f.name.clone())
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], colour.stroke_width(2)));
        if let Some(b) = f.baseline.as_ref().filter(|b| !b.value.sorted.is_empty()) {
            let points = cdf_points(&b.value.sorted);
            // Dashes: every other pair of thinned points.
            let dashes =
                points.chunks(2).step_by(2).map(|c| PathElement::new(c.to_vec(), colour.stroke_width(1)));
            chart.draw_series(dashes)?.label(format!("{} (baseline)", b.name)).legend(move |(x, y)| {
                PathElement::new(vec![(x, y), (x + 8, y), (x + 12, y), (x + 20, y)], colour.stroke_width(1))
            });
        }
    }
    chart
        .configure_series_labels()
        .position(SeriesLabelPosition::LowerRight)
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK)
        .draw()?;
    root.present()?;
    Ok(())
}
