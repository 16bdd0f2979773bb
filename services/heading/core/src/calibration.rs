//! Static horizontal calibration, eq. (1.6), fitted from a turn on the spot
//! or a walked circle: the measured horizontal field traces an axis-aligned
//! ellipse (soft iron as two scale factors, hard iron as two offsets) that
//! the calibration maps back onto a circle.

use crate::compass::{Horizontal, HorizontalCalibration};
use nalgebra::{Matrix4, Vector4};

/// A fitted calibration and how well it fits.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CalibrationFit {
    /// The parameters.
    pub calibration: HorizontalCalibration,
    /// RMS of the calibrated radius about its mean, relative to it.
    pub residual: f64,
    /// Angular coverage of the samples about the fitted centre, degrees.
    pub coverage_deg: f64,
    /// Samples used.
    pub samples: usize,
}

/// Why a fit was refused.
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
pub enum FitError {
    /// Not enough samples.
    #[error("{0} samples are too few for a calibration")]
    TooFewSamples(usize),
    /// The samples do not go around the circle.
    #[error("the samples cover {0:.0}° of the circle, a calibration needs 300°")]
    PoorCoverage(f64),
    /// The samples do not describe an ellipse.
    #[error("the samples do not describe an ellipse")]
    Degenerate,
    /// The calibrated samples are far from a circle.
    #[error("calibrated radius varies by {:.1} %, more than the {:.1} % allowed", .residual * 100.0, .limit * 100.0)]
    PoorResidual {
        /// The residual found.
        residual: f64,
        /// The limit.
        limit: f64,
    },
}

const MIN_SAMPLES: usize = 50;
const MIN_COVERAGE_DEG: f64 = 300.0;

/// Least-squares fit of x² + A y² + B x + C y + D = 0 (an axis-aligned
/// ellipse), then X_sf = R/a, Y_sf = R/b, X0 = −X_sf·cx, Y0 = −Y_sf·cy with
/// R = √(ab) so the calibrated horizontal intensity stays the measured one.
pub fn fit_horizontal(
    points: &[Horizontal],
    max_residual: f64,
) -> Result<CalibrationFit, FitError> {
    if points.len() < MIN_SAMPLES {
        return Err(FitError::TooFewSamples(points.len()));
    }
    // Normal equations of the linear model, centred for conditioning.
    let n = points.len() as f64;
    let (mx, my) = points
        .iter()
        .fold((0.0, 0.0), |(x, y), p| (x + p.hx_ut / n, y + p.hy_ut / n));
    let mut ata = Matrix4::<f64>::zeros();
    let mut atb = Vector4::<f64>::zeros();
    for p in points {
        let (x, y) = (p.hx_ut - mx, p.hy_ut - my);
        let row = Vector4::new(y * y, x, y, 1.0);
        ata += row * row.transpose();
        atb -= row * (x * x);
    }
    let sol = ata.lu().solve(&atb).ok_or(FitError::Degenerate)?;
    let (a_coef, b_coef, c_coef, d_coef) = (sol.x, sol.y, sol.z, sol.w);
    if !(a_coef > 0.0) {
        return Err(FitError::Degenerate);
    }
    let cx = -b_coef / 2.0;
    let cy = -c_coef / (2.0 * a_coef);
    let a_sq = cx * cx + a_coef * cy * cy - d_coef;
    if !(a_sq > 0.0) {
        return Err(FitError::Degenerate);
    }
    let a = a_sq.sqrt();
    let b = (a_sq / a_coef).sqrt();
    let radius = (a * b).sqrt();
    let calibration = HorizontalCalibration {
        x_sf: radius / a,
        y_sf: radius / b,
        x0_ut: -(radius / a) * (cx + mx),
        y0_ut: -(radius / b) * (cy + my),
    };
    if !calibration.is_valid() {
        return Err(FitError::Degenerate);
    }
    let coverage_deg = coverage_deg(points, cx + mx, cy + my);
    if coverage_deg < MIN_COVERAGE_DEG {
        return Err(FitError::PoorCoverage(coverage_deg));
    }
    let (sum, sum_sq) = points.iter().fold((0.0, 0.0), |(s, s2), p| {
        let r = calibration.apply(*p).norm();
        (s + r, s2 + r * r)
    });
    let mean = sum / n;
    let residual = ((sum_sq / n - mean * mean).max(0.0)).sqrt() / mean;
    if residual > max_residual {
        return Err(FitError::PoorResidual {
            residual,
            limit: max_residual,
        });
    }
    Ok(CalibrationFit {
        calibration,
        residual,
        coverage_deg,
        samples: points.len(),
    })
}

/// 360° minus the largest angular gap between samples seen from the centre.
fn coverage_deg(points: &[Horizontal], cx: f64, cy: f64) -> f64 {
    const BINS: usize = 72;
    let mut occupied = [false; BINS];
    for p in points {
        let angle = (p.hy_ut - cy)
            .atan2(p.hx_ut - cx)
            .to_degrees()
            .rem_euclid(360.0);
        let bin = ((angle / 360.0 * BINS as f64) as usize).min(BINS - 1);
        if let Some(slot) = occupied.get_mut(bin) {
            *slot = true;
        }
    }
    // Longest run of empty bins, circularly.
    let mut longest = 0;
    let mut run = 0;
    for k in 0..2 * BINS {
        if occupied.get(k % BINS).copied().unwrap_or(false) {
            run = 0;
        } else {
            run += 1;
            longest = longest.max(run.min(BINS));
        }
    }
    360.0 * (BINS - longest) as f64 / BINS as f64
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_relative_eq;

    fn ellipse(cal_truth: (f64, f64, f64, f64), n: usize, sweep_deg: f64) -> Vec<Horizontal> {
        // Measured = (true − offset) / sf, so that eq. (1.6) recovers the truth.
        let (xsf, ysf, x0, y0) = cal_truth;
        (0..n)
            .map(|k| {
                let a = (k as f64 / n as f64 * sweep_deg).to_radians();
                let (hx, hy) = (21.6 * a.cos(), -21.6 * a.sin());
                Horizontal {
                    hx_ut: (hx - x0) / xsf,
                    hy_ut: (hy - y0) / ysf,
                }
            })
            .collect()
    }

    #[test]
    fn recovers_known_scale_factors_and_offsets() {
        let truth = (1.05, 0.93, 6.0, -4.0);
        let fit = fit_horizontal(&ellipse(truth, 400, 360.0), 0.02).unwrap();
        // The fit is defined up to a common scale: compare the ratio and the
        // offsets in calibrated units.
        let c = fit.calibration;
        assert_relative_eq!(c.x_sf / c.y_sf, truth.0 / truth.1, max_relative = 1e-9);
        let k = c.x_sf / truth.0;
        assert_relative_eq!(c.x0_ut, truth.2 * k, max_relative = 1e-9);
        assert_relative_eq!(c.y0_ut, truth.3 * k, max_relative = 1e-9);
        assert!(fit.residual < 1e-9);
        assert!(fit.coverage_deg > 350.0);
    }

    #[test]
    fn refuses_a_half_turn() {
        let err = fit_horizontal(&ellipse((1.0, 1.0, 3.0, 2.0), 400, 180.0), 0.02).unwrap_err();
        assert!(matches!(err, FitError::PoorCoverage(_)), "{err}");
    }

    #[test]
    fn refuses_too_few_samples() {
        assert_eq!(
            fit_horizontal(&ellipse((1.0, 1.0, 0.0, 0.0), 10, 360.0), 0.02),
            Err(FitError::TooFewSamples(10))
        );
    }

    #[test]
    fn refuses_a_poor_fit() {
        let mut points = ellipse((1.0, 1.0, 0.0, 0.0), 400, 360.0);
        for (k, p) in points.iter_mut().enumerate() {
            let wobble = if k % 2 == 0 { 1.15 } else { 0.85 };
            p.hx_ut *= wobble;
            p.hy_ut *= wobble;
        }
        let err = fit_horizontal(&points, 0.03).unwrap_err();
        assert!(matches!(err, FitError::PoorResidual { .. }), "{err}");
    }
}
