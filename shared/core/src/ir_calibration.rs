//! IR raw-to-distance model of Eq. (4.15), d = c1·exp(−c2·√V_raw), fitted by least squares to
//! Table 4.2 (shipped as `shared/core/data/table_4_2.csv`).
//!
//! Two fits are offered: the closed-form log-linear fit (ln d = ln c1 − c2·√V is linear in
//! (ln c1, c2)), and a Levenberg–Marquardt refinement that minimises the residuals in metres,
//! which is the error the controller actually sees. The log fit weights every point by 1/d²
//! and so over-fits the near range; the refinement is the default.
//!
//! On Table 4.2 (residuals d − model, metres):
//!
//! | fit | c1 | c2 | RMS | max |
//! |---|---|---|---|---|
//! | log-linear | 0.620877 | 0.0539568 | 0.00528 | 0.01210 |
//! | Levenberg–Marquardt (default) | 0.650897 | 0.0565337 | 0.00270 | 0.00601 |
//!
//! ```
//! use detour_core::ir_calibration::{IrCalibration, RAW_MAX};
//! let ir = IrCalibration::default();
//! let d = ir.distance(1084).unwrap();          // Table 4.2: 1084 counts at 0.10 m
//! assert!((d - 0.10).abs() < 0.01);
//! assert_eq!(ir.distance(0).unwrap(), 0.40);   // beyond range reads as the far limit: free
//! assert!(ir.distance(RAW_MAX + 1).is_err());  // not a 12-bit ADC count
//! ```

use nalgebra::{Matrix2, Vector2};
use serde::{Deserialize, Serialize};

/// The largest raw value of the 12-bit ADC.
pub const RAW_MAX: u16 = 4095;

/// Table 4.2 of the handout as CSV (`v_raw,d_m`).
pub const TABLE_4_2_CSV: &str = include_str!("../data/table_4_2.csv");

/// c1 of the default calibration: the Levenberg–Marquardt fit to Table 4.2 (metres).
pub const DEFAULT_C1: f64 = 0.650_896_937_114_100;
/// c2 of the default calibration: the Levenberg–Marquardt fit to Table 4.2 (1/√count).
pub const DEFAULT_C2: f64 = 0.056_533_684_726_277;

/// One row of a calibration table: a raw ADC value and the distance it was measured at.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CalibrationPoint {
    pub raw: f64,
    pub distance_m: f64,
}

/// Why a calibration table cannot be used. Line numbers count from 1, header included.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum TableError {
    #[error("line {line}: expected two comma-separated numbers `V_raw,d_m`, found {text:?}")]
    Malformed { line: usize, text: String },
    #[error("line {line}: the distance {distance_m} m must be positive (metres, not centimetres)")]
    NonPositiveDistance { line: usize, distance_m: f64 },
    #[error("line {line}: the raw value {raw} must be between 0 and {RAW_MAX}")]
    RawOutOfRange { line: usize, raw: f64 },
    #[error("the table has {rows} data rows; a fit of c1 and c2 needs at least 3")]
    TooFewRows { rows: usize },
}

/// Why a fit failed.
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
pub enum FitError {
    #[error("the table needs at least 3 rows with at least two different raw values")]
    Degenerate,
    #[error("the least-squares iteration did not converge; check the table for outliers")]
    NoConvergence,
}

/// A raw value that is not a 12-bit ADC count.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
#[error("raw IR value {0} exceeds the 12-bit ADC range 0..={RAW_MAX}")]
pub struct InvalidRaw(pub u16);

/// Parses a `V_raw,d_m` table. A first line that is not numeric is taken as a header; blank
/// lines and lines starting with `#` are skipped.
pub fn parse_table(csv: &str) -> Result<Vec<CalibrationPoint>, TableError> {
    let mut points = Vec::new();
    for (index, text) in csv.lines().enumerate() {
        let line = index + 1;
        let trimmed = text.trim();
        if trimmed.is_empty() || trimmed.starts_with('#') {
            continue;
        }
        let fields: Vec<&str> = trimmed.split(',').map(str::trim).collect();
        let parsed = match fields.as_slice() {
            [raw, d] => raw.parse::<f64>().ok().zip(d.parse::<f64>().ok()),
            _ => None,
        };
        let Some((raw, distance_m)) = parsed else {
            let is_header = line == 1 && fields[0].parse::<f64>().is_err();
            if is_header {
                continue;
            }
            return Err(TableError::Malformed { line, text: text.to_owned() });
        };
        if !(0.0..=f64::from(RAW_MAX)).contains(&raw) {
            return Err(TableError::RawOutOfRange { line, raw });
        }
        if !(distance_m > 0.0 && distance_m.is_finite()) {
            return Err(TableError::NonPositiveDistance { line, distance_m });
        }
        points.push(CalibrationPoint { raw, distance_m });
    }
    if points.len() < 3 {
        return Err(TableError::TooFewRows { rows: points.len() });
    }
    Ok(points)
}

/// Table 4.2 as calibration points.
pub fn table_4_2() -> Vec<CalibrationPoint> {
    parse_table(TABLE_4_2_CSV).expect("the shipped Table 4.2 is valid")
}

/// The coefficients of Eq. (4.15).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct IrModel {
    pub c1: f64,
    pub c2: f64,
}

impl IrModel {
    /// Eq. (4.15), unclamped.
    pub fn distance(&self, raw: f64) -> f64 {
        self.c1 * (-self.c2 * raw.sqrt()).exp()
    }

    /// Distance residuals d_i − model(V_i) over a table, in metres.
    pub fn residuals(&self, points: &[CalibrationPoint]) -> Residuals {
        let (sum_sq, max_abs) = points.iter().fold((0.0, 0.0f64), |(sum, max), p| {
            let r = p.distance_m - self.distance(p.raw);
            (sum + r * r, max.max(r.abs()))
        });
        Residuals { rms_m: (sum_sq / points.len() as f64).sqrt(), max_abs_m: max_abs }
    }
}

/// How well a model fits a table, in metres.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Residuals {
    pub rms_m: f64,
    pub max_abs_m: f64,
}

/// Closed-form least squares on ln d = ln c1 − c2·√V (the normal equations of a line).
pub fn fit_log_linear(points: &[CalibrationPoint]) -> Result<IrModel, FitError> {
    let n = points.len() as f64;
    let (sx, sy, sxx, sxy) = points.iter().fold((0.0, 0.0, 0.0, 0.0), |(sx, sy, sxx, sxy), p| {
        let (x, y) = (p.raw.sqrt(), p.distance_m.ln());
        (sx + x, sy + y, sxx + x * x, sxy + x * y)
    });
    let denominator = n * sxx - sx * sx;
    if points.len() < 3 || denominator.abs() < 1e-12 {
        return Err(FitError::Degenerate);
    }
    let slope = (n * sxy - sx * sy) / denominator;
    let intercept = (sy - slope * sx) / n;
    Ok(IrModel { c1: intercept.exp(), c2: -slope })
}

/// Levenberg–Marquardt on the distance residuals r_i = d_i − c1·exp(−c2·√V_i), started from
/// `initial` (the log-linear fit is a good start).
pub fn fit_nonlinear(points: &[CalibrationPoint], initial: IrModel) -> Result<IrModel, FitError> {
    let cost = |m: &IrModel| points.iter().map(|p| (p.distance_m - m.distance(p.raw)).powi(2)).sum::<f64>();
    let mut model = initial;
    let mut current = cost(&model);
    let mut lambda = 1e-3;
    for _ in 0..200 {
        let (mut jtj, mut jtr) = (Matrix2::zeros(), Vector2::zeros());
        for p in points {
            let e = (-model.c2 * p.raw.sqrt()).exp();
            // Jacobian of the model with respect to (c1, c2).
            let j = Vector2::new(e, -model.c1 * p.raw.sqrt() * e);
            jtj += j * j.transpose();
            jtr += j * (p.distance_m - model.c1 * e);
        }
        let damped = jtj + Matrix2::from_diagonal(&jtj.diagonal()) * lambda;
        let step = damped.lu().solve(&jtr).ok_or(FitError::Degenerate)?;
        let candidate = IrModel { c1: model.c1 + step.x, c2: model.c2 + step.y };
        let candidate_cost = cost(&candidate);
        if candidate_cost.is_finite() && candidate_cost <= current {
            model = candidate;
            current = candidate_cost;
            lambda = (lambda / 10.0).max(1e-12);
            if step.x.abs() <= 1e-15 * model.c1.abs() && step.y.abs() <= 1e-15 * model.c2.abs() {
                return Ok(model);
            }
        } else {
            lambda *= 10.0;
            if lambda > 1e12 {
                // No damped step lowers the cost any more: `model` is the minimum.
                return Ok(model);
            }
        }
    }
    Err(FitError::NoConvergence)
}

/// Both least-squares fits of one table, with their residuals.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CalibrationReport {
    pub log_linear: (IrModel, Residuals),
    pub nonlinear: (IrModel, Residuals),
}

impl CalibrationReport {
    pub fn fit(points: &[CalibrationPoint]) -> Result<Self, FitError> {
        let log = fit_log_linear(points)?;
        let refined = fit_nonlinear(points, log)?;
        Ok(Self { log_linear: (log, log.residuals(points)), nonlinear: (refined, refined.residuals(points)) })
    }

    /// The fit with the smaller RMS distance residual.
    pub fn best(&self) -> IrModel {
        if self.nonlinear.1.rms_m <= self.log_linear.1.rms_m { self.nonlinear.0 } else { self.log_linear.0 }
    }
}

/// The calibration the controller uses: Eq. (4.15) clamped to the sensor's valid range.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct IrCalibration {
    /// c1 of Eq. (4.15), metres. Default: the Levenberg–Marquardt fit to Table 4.2.
    pub c1: f64,
    /// c2 of Eq. (4.15), 1/√count. Default: the Levenberg–Marquardt fit to Table 4.2.
    pub c2: f64,
    /// Nearest distance the sensor resolves, metres (default 0.03, Table 4.2's first row).
    pub min_distance_m: f64,
    /// Farthest distance the sensor resolves, metres (default 0.40, Table 4.2's last row).
    /// Anything farther reads as this value, which the avoidance treats as free.
    pub max_distance_m: f64,
}

impl Default for IrCalibration {
    fn default() -> Self {
        Self { c1: DEFAULT_C1, c2: DEFAULT_C2, min_distance_m: 0.03, max_distance_m: 0.40 }
    }
}

impl IrCalibration {
    /// `Vraw_to_distance` of the handout: Eq. (4.15), clamped to
    /// [`min_distance_m`, `max_distance_m`].
    pub fn distance(&self, raw: u16) -> Result<f64, InvalidRaw> {
        if raw > RAW_MAX {
            return Err(InvalidRaw(raw));
        }
        let d = IrModel { c1: self.c1, c2: self.c2 }.distance(f64::from(raw));
        Ok(d.clamp(self.min_distance_m, self.max_distance_m))
    }
}

/// `Vraw_to_distance(Vraw)` with the default calibration.
pub fn vraw_to_distance(raw: u16) -> Result<f64, InvalidRaw> {
    IrCalibration::default().distance(raw)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn table_4_2_ships_ten_rows_from_3_to_40_cm() {
        let table = table_4_2();
        assert_eq!(table.len(), 10);
        assert_eq!(table[0], CalibrationPoint { raw: 3106.0, distance_m: 0.03 });
        assert_eq!(table[9], CalibrationPoint { raw: 76.0, distance_m: 0.40 });
    }

    #[test]
    fn log_linear_fit_matches_a_hand_computation() {
        // A table generated exactly from c1 = 0.5, c2 = 0.05 must be recovered exactly.
        let exact: Vec<_> = [100.0, 400.0, 900.0, 1600.0]
            .map(|raw: f64| CalibrationPoint { raw, distance_m: 0.5 * (-0.05 * raw.sqrt()).exp() })
            .to_vec();
        let m = fit_log_linear(&exact).unwrap();
        assert!((m.c1 - 0.5).abs() < 1e-12 && (m.c2 - 0.05).abs() < 1e-12);
        // Three points on √V = 10, 20, 30 with ln d = −1, −2, −2.5 (hand-solved normal
        // equations: slope −0.075, intercept −1/3).
        let pts: Vec<_> = [(100.0, -1.0), (400.0, -2.0), (900.0, -2.5)]
            .map(|(raw, ln_d): (f64, f64)| CalibrationPoint { raw, distance_m: ln_d.exp() })
            .to_vec();
        let m = fit_log_linear(&pts).unwrap();
        assert!((m.c2 - 0.075).abs() < 1e-12);
        assert!((m.c1.ln() - (-1.0 / 3.0)).abs() < 1e-12);
    }

    #[test]
    fn nonlinear_fit_lowers_the_distance_residual_of_table_4_2() {
        let report = CalibrationReport::fit(&table_4_2()).unwrap();
        let (log, log_res) = report.log_linear;
        let (lm, lm_res) = report.nonlinear;
        assert!(lm_res.rms_m < log_res.rms_m);
        assert_eq!(report.best(), lm);
        // Both fits are of the shape the handout's Figure 4.5 shows.
        for m in [log, lm] {
            assert!(m.c1 > 0.3 && m.c1 < 1.0 && m.c2 > 0.03 && m.c2 < 0.08, "{m:?}");
        }
        // At the minimum the gradient of the cost vanishes.
        let grad = table_4_2().iter().fold(Vector2::zeros(), |g, p| {
            let e = (-lm.c2 * p.raw.sqrt()).exp();
            g + Vector2::new(e, -lm.c1 * p.raw.sqrt() * e) * (p.distance_m - lm.distance(p.raw))
        });
        assert!(grad.norm() < 1e-10, "gradient {grad}");
        assert!(lm_res.max_abs_m < 0.0065 && lm_res.rms_m < 0.003, "{lm_res:?}");
    }

    #[test]
    fn default_calibration_is_the_best_fit_of_table_4_2() {
        let best = CalibrationReport::fit(&table_4_2()).unwrap().best();
        assert!((best.c1 - DEFAULT_C1).abs() < 1e-9, "c1 = {}", best.c1);
        assert!((best.c2 - DEFAULT_C2).abs() < 1e-9, "c2 = {}", best.c2);
    }

    #[test]
    fn distance_clamps_to_the_table_span_and_rejects_non_adc_values() {
        let ir = IrCalibration::default();
        assert_eq!(ir.distance(4095), Ok(0.03));
        assert_eq!(ir.distance(0), Ok(0.40));
        assert_eq!(ir.distance(4096), Err(InvalidRaw(4096)));
        let mid = ir.distance(662).unwrap(); // Table 4.2: 0.15 m
        assert!((mid - 0.15).abs() < 0.02, "{mid}");
    }

    #[test]
    fn parse_table_names_the_bad_line() {
        let err = |s| parse_table(s).unwrap_err();
        assert_eq!(
            err("v,d\n1,0.1\n2,0.2\nx,0.3\n"),
            TableError::Malformed { line: 4, text: "x,0.3".into() }
        );
        assert_eq!(
            err("1,0.1\n2,-0.2\n3,0.3\n"),
            TableError::NonPositiveDistance { line: 2, distance_m: -0.2 }
        );
        assert_eq!(err("1,0.1\n-2,0.2\n3,0.3\n"), TableError::RawOutOfRange { line: 2, raw: -2.0 });
        assert_eq!(err("v,d\n1,0.1\n2,0.2\n"), TableError::TooFewRows { rows: 2 });
        assert!(matches!(err("1,0.1,7\n2,0.2\n3,0.3\n"), TableError::Malformed { line: 1, .. }));
    }
}
