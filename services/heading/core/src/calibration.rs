//! Static horizontal calibration, eq. (1.6), fitted from a turn on the spot
//! or a walked circle: the measured horizontal field traces an axis-aligned
//! ellipse (soft iron as two scale factors, hard iron as two offsets) that
//! the calibration maps back onto a circle.

use crate::compass::{Horizontal, HorizontalCalibration};
use nalgebra::{Matrix2, Matrix5, SymmetricEigen, Vector2, Vector5};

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

/// Which horizontal model a fit uses.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[cfg_attr(feature = "serde", serde(rename_all = "lowercase"))]
pub enum HorizontalModel {
    /// The paper's four parameters (X_sf, Y_sf, X0, Y0): an axis-aligned ellipse.
    Paper,
    /// Four parameters and the cross term: any ellipse (soft iron not
    /// aligned with the unit's axes).
    #[default]
    Ellipse,
}

/// Least-squares fit of the ellipse the measured horizontal field traces:
/// x² + B·xy + C·y² + D·x + E·y + F = 0 (B = 0 for the paper's model),
/// then the correction M = √(Q/k)·R (Q the quadratic form, k its level, R
/// = √(ab) the geometric mean radius, so the calibrated intensity stays the
/// measured one) and the offsets −M·c of the centre c.
pub fn fit_horizontal(
    points: &[Horizontal],
    max_residual: f64,
) -> Result<CalibrationFit, FitError> {
    fit_horizontal_with(points, max_residual, HorizontalModel::Ellipse)
}

/// [`fit_horizontal`] with the model chosen.
pub fn fit_horizontal_with(
    points: &[Horizontal],
    max_residual: f64,
    model: HorizontalModel,
) -> Result<CalibrationFit, FitError> {
    if points.len() < MIN_SAMPLES {
        return Err(FitError::TooFewSamples(points.len()));
    }
    // Centred for conditioning.
    let n = points.len() as f64;
    let (mx, my) = points
        .iter()
        .fold((0.0, 0.0), |(x, y), p| (x + p.hx_ut / n, y + p.hy_ut / n));
    let (ata, atb) = normal_equations(points, model, mx, my);
    let sol = ata.lu().solve(&atb).ok_or(FitError::Degenerate)?;
    let (calibration, centre) = calibration_of_conic(sol.into(), model, Vector2::new(mx, my))?;
    let coverage_deg = coverage_deg(points, centre.x, centre.y);
    if coverage_deg < MIN_COVERAGE_DEG {
        return Err(FitError::PoorCoverage(coverage_deg));
    }
    let residual = radius_residual(points, &calibration, n);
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

/// The normal equations of the conic's least squares, the points centred
/// on (`mx`, `my`); the paper's model fixes the cross term at zero.
fn normal_equations(
    points: &[Horizontal],
    model: HorizontalModel,
    mx: f64,
    my: f64,
) -> (Matrix5<f64>, Vector5<f64>) {
    let mut ata = Matrix5::<f64>::zeros();
    let mut atb = Vector5::<f64>::zeros();
    for p in points {
        let (x, y) = (p.hx_ut - mx, p.hy_ut - my);
        let cross = if model == HorizontalModel::Ellipse {
            x * y
        } else {
            0.0
        };
        let row = Vector5::new(cross, y * y, x, y, 1.0);
        ata += row * row.transpose();
        atb -= row * (x * x);
    }
    if model == HorizontalModel::Paper {
        ata.m11 = 1.0;
    }
    (ata, atb)
}

/// The correction of the conic [B, C, D, E, F] fitted about `mean`, and
/// the ellipse's centre. The semi-axes are 1/√λ; their geometric mean is
/// the radius kept.
fn calibration_of_conic(
    [b, c, d, e, f]: [f64; 5],
    model: HorizontalModel,
    mean: Vector2<f64>,
) -> Result<(HorizontalCalibration, Vector2<f64>), FitError> {
    let q = Matrix2::new(1.0, b / 2.0, b / 2.0, c);
    if !(q.determinant() > 0.0) {
        return Err(FitError::Degenerate);
    }
    let q_inv = q.try_inverse().ok_or(FitError::Degenerate)?;
    let centre = -(q_inv * Vector2::new(d / 2.0, e / 2.0));
    let k = centre.dot(&(q * centre)) - f;
    if !(k > 0.0) {
        return Err(FitError::Degenerate);
    }
    let eigen = SymmetricEigen::new(q / k);
    let radius = semi_axes_product(eigen.eigenvalues.as_slice())
        .ok_or(FitError::Degenerate)?
        .sqrt();
    let m = eigen.eigenvectors
        * Matrix2::from_diagonal(&eigen.eigenvalues.map(f64::sqrt))
        * eigen.eigenvectors.transpose()
        * radius;
    let centre = centre + mean;
    let offset = -(m * centre);
    let calibration = HorizontalCalibration {
        x_sf: m.m11,
        y_sf: m.m22,
        xy: if model == HorizontalModel::Ellipse {
            0.5 * (m.m12 + m.m21)
        } else {
            0.0
        },
        x0_ut: offset.x,
        y0_ut: offset.y,
    };
    if !calibration.is_valid() {
        return Err(FitError::Degenerate);
    }
    Ok((calibration, centre))
}

/// The product of the semi-axes 1/√λ of a conic or quadric whose form has
/// the eigenvalues λ; None unless every λ is positive (an ellipse, an
/// ellipsoid). Its geometric mean is the radius a calibration keeps.
pub(crate) fn semi_axes_product(eigenvalues: &[f64]) -> Option<f64> {
    if eigenvalues.iter().any(|l| !(*l > 0.0)) {
        return None;
    }
    Some(eigenvalues.iter().map(|l| 1.0 / l.sqrt()).product::<f64>())
}

/// The relative spread of the calibrated intensity over the `n` points.
fn radius_residual(points: &[Horizontal], calibration: &HorizontalCalibration, n: f64) -> f64 {
    let (sum, sum_sq) = points.iter().fold((0.0, 0.0), |(s, s2), p| {
        let r = calibration.apply(*p).norm();
        (s + r, s2 + r * r)
    });
    let mean = sum / n;
    ((sum_sq / n - mean * mean).max(0.0)).sqrt() / mean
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
        let fit =
            fit_horizontal_with(&ellipse(truth, 400, 360.0), 0.02, HorizontalModel::Paper).unwrap();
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
    fn the_ellipse_model_recovers_a_rotated_soft_iron() {
        // Measured = S⁻¹·(true − h) with a symmetric S that has a cross term.
        let s = Matrix2::new(1.04, 0.03, 0.03, 0.97);
        let s_inv = s.try_inverse().unwrap();
        let h = Vector2::new(5.0, -3.0);
        let points: Vec<Horizontal> = (0..500)
            .map(|k| {
                let a = (k as f64 * 0.72).to_radians();
                let true_h = Vector2::new(21.6 * a.cos(), -21.6 * a.sin());
                let m = s_inv * (true_h - h);
                Horizontal {
                    hx_ut: m.x,
                    hy_ut: m.y,
                }
            })
            .collect();
        let fit = fit_horizontal(&points, 0.02).unwrap();
        // Every calibrated point is back on a circle of the true radius ratio,
        // pointing where the true field points.
        for (k, p) in points.iter().enumerate().step_by(37) {
            let a = (k as f64 * 0.72).to_radians();
            let c = fit.calibration.apply(*p);
            let err = crate::angles::wrap_pi(c.azimuth() - crate::angles::wrap_two_pi(a));
            assert!(err.abs() < 1e-6, "point {k}: {err}");
        }
        assert!(fit.residual < 1e-9);
        let paper = fit_horizontal_with(&points, 1.0, HorizontalModel::Paper).unwrap();
        assert!(
            paper.residual > 100.0 * fit.residual.max(1e-12),
            "the paper's model cannot fit the cross term"
        );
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
