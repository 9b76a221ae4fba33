//! Exact percentiles of a sample of durations.

use serde::Serialize;

/// A distribution of durations, nanoseconds, from the sorted raw samples.
#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub struct Distribution {
    pub count: usize,
    pub min_ns: f64,
    pub p50_ns: f64,
    pub p90_ns: f64,
    pub p99_ns: f64,
    pub p999_ns: f64,
    pub max_ns: f64,
    pub mean_ns: f64,
    /// The sorted samples, for plots (not serialised).
    #[serde(skip)]
    pub sorted: Vec<f64>,
}

/// Reads one summary value of a distribution.
pub type Pick = fn(&Distribution) -> f64;

/// The percentiles every figure reports, with their column names.
pub const PERCENTILES: [(&str, Pick); 6] = [
    ("min", |d| d.min_ns),
    ("p50", |d| d.p50_ns),
    ("p90", |d| d.p90_ns),
    ("p99", |d| d.p99_ns),
    ("p99.9", |d| d.p999_ns),
    ("max", |d| d.max_ns),
];

impl Distribution {
    pub fn from_samples(mut samples: Vec<f64>) -> Self {
        samples.retain(|s| s.is_finite());
        samples.sort_by(f64::total_cmp);
        if samples.is_empty() {
            return Self::default();
        }
        let q = |p: f64| samples[((p * samples.len() as f64).ceil() as usize).clamp(1, samples.len()) - 1];
        Self {
            count: samples.len(),
            min_ns: samples[0],
            p50_ns: q(0.5),
            p90_ns: q(0.9),
            p99_ns: q(0.99),
            p999_ns: q(0.999),
            max_ns: samples[samples.len() - 1],
            mean_ns: samples.iter().sum::<f64>() / samples.len() as f64,
            sorted: samples,
        }
    }

    pub fn from_u64(samples: impl IntoIterator<Item = u64>) -> Self {
        Self::from_samples(samples.into_iter().map(|v| v as f64).collect())
    }
}

/// A duration for tables: ns, µs or ms with three significant digits.
pub fn human(ns: f64) -> String {
    match ns.abs() {
        v if v < 1e3 => format!("{ns:.0} ns"),
        v if v < 1e6 => format!("{:.3} us", ns / 1e3),
        _ => format!("{:.3} ms", ns / 1e6),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn percentiles_are_nearest_rank() {
        let d = Distribution::from_u64(1..=1000);
        assert_eq!(
            (d.min_ns, d.p50_ns, d.p90_ns, d.p99_ns, d.p999_ns, d.max_ns),
            (1.0, 500.0, 900.0, 990.0, 999.0, 1000.0)
        );
        assert_eq!(d.mean_ns, 500.5);
        assert_eq!(Distribution::from_samples(vec![]).count, 0);
    }
}
