//! Full 3-D hard- and soft-iron calibration: the measured field m = S·b + h
//! lies on an ellipsoid; the fit returns the offset h and the correction
//! W ≈ S⁻¹ (symmetric) so that W·(m − h) lies on a sphere of the measured
//! mean radius. Needs samples over many attitudes, not only a horizontal
//! turn; the fit says so when they do not cover enough.

use crate::calibration::semi_axes_product;
use nalgebra::{Matrix3, SMatrix, SVector, SymmetricEigen, Vector3};

/// A 3-D magnetometer calibration: b = W·(m − h).
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[cfg_attr(feature = "serde", serde(deny_unknown_fields, default))]
#[derive(documented::DocumentedFields)]
pub struct IronCalibration {
    /// Use it (otherwise the horizontal calibration of eq. 1.6 applies alone).
    pub enabled: bool,
    /// Hard-iron offset h, µT (body frame).
    pub offset_ut: [f64; 3],
    /// Soft-iron correction W, rows.
    pub matrix: [[f64; 3]; 3],
}

impl Default for IronCalibration {
    fn default() -> Self {
        Self {
            enabled: false,
            offset_ut: [0.0; 3],
            matrix: [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]],
        }
    }
}

impl IronCalibration {
    /// Applies it (identity when disabled).
    pub fn apply(&self, m: &Vector3<f64>) -> Vector3<f64> {
        if !self.enabled {
            return *m;
        }
        let w = Matrix3::from_row_slice(&[
            self.matrix[0][0],
            self.matrix[0][1],
            self.matrix[0][2],
            self.matrix[1][0],
            self.matrix[1][1],
            self.matrix[1][2],
            self.matrix[2][0],
            self.matrix[2][1],
            self.matrix[2][2],
        ]);
        w * (m - Vector3::from(self.offset_ut))
    }

    /// True when every entry is finite.
    pub fn is_valid(&self) -> bool {
        self.offset_ut
            .iter()
            .chain(self.matrix.iter().flatten())
            .all(|v| v.is_finite())
    }
}

/// A fit and its quality.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EllipsoidFit {
    /// The calibration (enabled).
    pub calibration: IronCalibration,
    /// RMS of the corrected radius about its mean, relative.
    pub residual: f64,
    /// Variance of the directions along their weakest axis (1/3 for a full sphere, 0 for one turn).
    pub coverage: f64,
}

/// Why a 3-D fit was refused.
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
pub enum EllipsoidError {
    /// Not enough samples.
    #[error("{0} samples are too few for a 3-D calibration (needs 100)")]
    TooFewSamples(usize),
    /// The samples span too few attitudes (e.g. only a horizontal turn).
    #[error(
        "the samples cover too few attitudes for a 3-D calibration (spread {0:.3}, needs 0.03)"
    )]
    PoorCoverage(f64),
    /// The samples do not describe an ellipsoid.
    #[error("the samples do not describe an ellipsoid")]
    Degenerate,
    /// The corrected samples are far from a sphere.
    #[error("corrected radius varies by {:.1} %", .0 * 100.0)]
    PoorResidual(f64),
}

/// Least-squares fit of a·x² + b·y² + c·z² + 2d·xy + 2e·xz + 2f·yz + 2g·x
/// + 2h·y + 2i·z = 1 to the samples (µT).
pub fn fit_ellipsoid(
    points: &[Vector3<f64>],
    max_residual: f64,
) -> Result<EllipsoidFit, EllipsoidError> {
    if points.len() < 100 {
        return Err(EllipsoidError::TooFewSamples(points.len()));
    }
    let n = points.len() as f64;
    let mean = points.iter().fold(Vector3::zeros(), |a, p| a + p) / n;
    // Centre and scale for conditioning.
    let scale = (points
        .iter()
        .map(|p| (p - mean).norm_squared())
        .sum::<f64>()
        / n)
        .sqrt();
    if !(scale > 1e-9) {
        return Err(EllipsoidError::Degenerate);
    }
    let (ata, atb) = quadric_normal_equations(points, mean, scale);
    let v = ata.lu().solve(&atb).ok_or(EllipsoidError::Degenerate)?;
    let calibration = calibration_of_quadric(v.into(), mean, scale)?;
    let (coverage, residual) = coverage_and_residual(points, &calibration, n);
    if coverage < 0.03 {
        return Err(EllipsoidError::PoorCoverage(coverage));
    }
    if residual > max_residual {
        return Err(EllipsoidError::PoorResidual(residual));
    }
    Ok(EllipsoidFit {
        calibration,
        residual,
        coverage,
    })
}

/// The normal equations of the quadric's least squares, the points
/// centred on `mean` and divided by `scale`.
fn quadric_normal_equations(
    points: &[Vector3<f64>],
    mean: Vector3<f64>,
    scale: f64,
) -> (SMatrix<f64, 9, 9>, SVector<f64, 9>) {
    let mut ata = SMatrix::<f64, 9, 9>::zeros();
    let mut atb = SVector::<f64, 9>::zeros();
    for p in points {
        let q = (p - mean) / scale;
        let row = SVector::<f64, 9>::from_column_slice(&[
            q.x * q.x,
            q.y * q.y,
            q.z * q.z,
            2.0 * q.x * q.y,
            2.0 * q.x * q.z,
            2.0 * q.y * q.z,
            2.0 * q.x,
            2.0 * q.y,
            2.0 * q.z,
        ]);
        ata += row * row.transpose();
        atb += row;
    }
    (ata, atb)
}

/// The correction of the quadric fitted about `mean` at `scale`: W =
/// M^{1/2} scaled to the mean radius, a sphere of the radius the unit
/// measured on average (the geometric mean of the semi-axes).
fn calibration_of_quadric(
    [xx, yy, zz, xy, xz, yz, gx, gy, gz]: [f64; 9],
    mean: Vector3<f64>,
    scale: f64,
) -> Result<IronCalibration, EllipsoidError> {
    let a = Matrix3::new(xx, xy, xz, xy, yy, yz, xz, yz, zz);
    let g = Vector3::new(gx, gy, gz);
    let a_inv = a.try_inverse().ok_or(EllipsoidError::Degenerate)?;
    let centre_q = -(a_inv * g);
    let k = 1.0 + centre_q.dot(&(a * centre_q));
    if !(k > 0.0) {
        return Err(EllipsoidError::Degenerate);
    }
    let m = a / k;
    let eigen = SymmetricEigen::new(m);
    let radius = semi_axes_product(eigen.eigenvalues.as_slice())
        .ok_or(EllipsoidError::Degenerate)?
        .cbrt();
    let sqrt_m = eigen.eigenvectors
        * Matrix3::from_diagonal(&eigen.eigenvalues.map(f64::sqrt))
        * eigen.eigenvectors.transpose();
    let w = sqrt_m * radius;
    let offset = mean + centre_q * scale;
    // Row-major, as the configuration writes it (nalgebra's arrays are columns).
    let matrix: [[f64; 3]; 3] = w.transpose().into();
    Ok(IronCalibration {
        enabled: true,
        offset_ut: [offset.x, offset.y, offset.z],
        matrix,
    })
}

/// Coverage: spread of the corrected directions about their mean, along
/// the weakest axis (a turn about one axis leaves the directions on a
/// cone, flat along that axis, where scale and offset trade off); and the
/// relative spread of the corrected radius, over the `n` points.
fn coverage_and_residual(
    points: &[Vector3<f64>],
    calibration: &IronCalibration,
    n: f64,
) -> (f64, f64) {
    let mut directions = Vec::with_capacity(points.len());
    let (mut sum_r, mut sum_r2) = (0.0, 0.0);
    for p in points {
        let c = calibration.apply(p);
        let r = c.norm();
        sum_r += r;
        sum_r2 += r * r;
        if r > 0.0 {
            directions.push(c / r);
        }
    }
    let mean_direction = directions.iter().fold(Vector3::zeros(), |a, u| a + u) / n;
    let spread = directions.iter().fold(Matrix3::<f64>::zeros(), |a, u| {
        let d = u - mean_direction;
        a + d * d.transpose()
    }) / n;
    let coverage = SymmetricEigen::new(spread).eigenvalues.min();
    let mean_r = sum_r / n;
    let residual = (sum_r2 / n - mean_r * mean_r).max(0.0).sqrt() / mean_r;
    (coverage, residual)
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Rotation3;

    /// Field of 48 µT seen over many attitudes through soft iron S and hard iron h.
    fn samples(s: &Matrix3<f64>, h: &Vector3<f64>, tilt_deg: f64) -> Vec<Vector3<f64>> {
        let earth = Vector3::new(21.8, 0.0, 42.8);
        let mut out = Vec::new();
        for k in 0..600 {
            let yaw = k as f64 * 0.37;
            let pitch = (k as f64 * 0.13).sin() * tilt_deg.to_radians();
            let roll = (k as f64 * 0.071).cos() * tilt_deg.to_radians();
            let r = Rotation3::from_euler_angles(roll, pitch, yaw);
            out.push(s * (r.inverse() * earth) + h);
        }
        out
    }

    #[test]
    fn recovers_known_hard_and_soft_iron_within_two_percent() {
        let s = Matrix3::new(1.04, 0.02, -0.01, 0.02, 0.96, 0.015, -0.01, 0.015, 1.01);
        let h = Vector3::new(8.0, -5.0, 3.0);
        let fit = fit_ellipsoid(&samples(&s, &h, 80.0), 0.02).unwrap();
        let c = fit.calibration;
        let offset = Vector3::from(c.offset_ut);
        assert!((offset - h).norm() < 0.02 * 48.0, "offset {offset:?}");
        // W·S is a rotation-free scaling: W·S ≈ k·I, k the radius ratio.
        let w = Matrix3::from_row_slice(&c.matrix.concat());
        let ws = w * s;
        let k = ws.trace() / 3.0;
        assert!(
            ((ws / k) - Matrix3::identity()).norm() < 0.02,
            "W·S/k = {}",
            ws / k
        );
        assert!(fit.residual < 1e-6);
    }

    #[test]
    fn a_horizontal_turn_is_not_enough() {
        let err = fit_ellipsoid(&samples(&Matrix3::identity(), &Vector3::zeros(), 1.0), 0.02)
            .unwrap_err();
        assert!(
            matches!(
                err,
                EllipsoidError::PoorCoverage(_) | EllipsoidError::Degenerate
            ),
            "{err}"
        );
    }

    #[test]
    fn disabled_calibration_is_the_identity() {
        let m = Vector3::new(1.0, 2.0, 3.0);
        assert_eq!(IronCalibration::default().apply(&m), m);
    }
}
