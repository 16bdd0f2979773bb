//! Dynamic calibration (paper §1): the per-person constant pitch and roll
//! offsets that make the attitude from filtered accelerations give the
//! right horizontal plane while walking (the paper found 1.48° and 3.92°).
//! An attitude error (Δθ roll, Δφ pitch) turns into an azimuth error that
//! depends on the azimuth itself, eq. (1.5); over a walk in many directions
//! the two offsets are observable.

use crate::compass::azimuth_error_from_attitude;
use nalgebra::{Matrix2, Vector2};

/// One step of a calibration walk.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StepSample {
    /// Compass azimuth of walk for the step, rad.
    pub azimuth_rad: f64,
    /// Magnetic azimuth (without declination) the compass computed, rad.
    pub magnetic_azimuth_rad: f64,
    /// tan of the field inclination at the step.
    pub tan_inclination: f64,
    /// Step length, m (any constant works for a closed loop).
    pub length_m: f64,
}

/// Offsets to add to the measured attitude, degrees.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AttitudeOffsets {
    /// Add to the measured pitch, degrees.
    pub pitch_deg: f64,
    /// Add to the measured roll, degrees.
    pub roll_deg: f64,
    /// RMS azimuth residual after the correction, degrees (truth fit) or
    /// remaining loop closure, m (loop fit).
    pub residual: f64,
}

/// Why the offsets cannot be estimated.
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
pub enum DynamicError {
    /// Too few steps.
    #[error("{0} steps are too few (needs 50)")]
    TooFewSteps(usize),
    /// The walk does not go in enough directions for the two offsets.
    #[error("the walk does not cover enough directions to separate pitch and roll")]
    PoorGeometry,
    /// The iteration did not settle.
    #[error("the loop-closure fit did not converge")]
    NoConvergence,
}

fn corrected(s: &StepSample, roll_err: f64, pitch_err: f64) -> f64 {
    s.azimuth_rad
        - azimuth_error_from_attitude(
            roll_err,
            pitch_err,
            s.tan_inclination,
            s.magnetic_azimuth_rad,
        )
}

/// From a walk with a known azimuth per step (straight legs of known
/// direction, or the truth of a simulated walk): least squares of the
/// azimuth errors on eq. (1.5).
pub fn from_known_azimuths(
    steps: &[StepSample],
    true_azimuths_rad: &[f64],
) -> Result<AttitudeOffsets, DynamicError> {
    if steps.len() < 50 || steps.len() != true_azimuths_rad.len() {
        return Err(DynamicError::TooFewSteps(
            steps.len().min(true_azimuths_rad.len()),
        ));
    }
    let mut ata = Matrix2::<f64>::zeros();
    let mut atb = Vector2::<f64>::zeros();
    for (s, truth) in steps.iter().zip(true_azimuths_rad) {
        let (sin, cos) = s.magnetic_azimuth_rad.sin_cos();
        let row = Vector2::new(s.tan_inclination * cos, -s.tan_inclination * sin);
        let e = crate::angles::wrap_pi(s.azimuth_rad - truth);
        ata += row * row.transpose();
        atb += row * e;
    }
    // The mean error (a mounting yaw) is not an attitude error: remove it.
    let errors = solve(ata, atb)?;
    let residual = (steps
        .iter()
        .zip(true_azimuths_rad)
        .map(|(s, t)| crate::angles::wrap_pi(corrected(s, errors.x, errors.y) - t).powi(2))
        .sum::<f64>()
        / steps.len() as f64)
        .sqrt();
    Ok(AttitudeOffsets {
        roll_deg: -errors.x.to_degrees(),
        pitch_deg: -errors.y.to_degrees(),
        residual: residual.to_degrees(),
    })
}

fn solve(ata: Matrix2<f64>, atb: Vector2<f64>) -> Result<Vector2<f64>, DynamicError> {
    let det = ata.determinant();
    if !(det.abs() > 1e-6 * ata.norm_squared().max(1e-30)) {
        return Err(DynamicError::PoorGeometry);
    }
    ata.lu().solve(&atb).ok_or(DynamicError::PoorGeometry)
}

fn closure(steps: &[StepSample], roll_err: f64, pitch_err: f64) -> Vector2<f64> {
    steps.iter().fold(Vector2::zeros(), |acc, s| {
        let a = corrected(s, roll_err, pitch_err);
        acc + Vector2::new(s.length_m * a.sin(), s.length_m * a.cos())
    })
}

/// From a closed loop (the walk ends where it started): the two offsets
/// that close the loop, by Gauss-Newton on the end-point misclosure.
pub fn from_closed_loop(steps: &[StepSample]) -> Result<AttitudeOffsets, DynamicError> {
    if steps.len() < 50 {
        return Err(DynamicError::TooFewSteps(steps.len()));
    }
    let mut x = Vector2::<f64>::zeros();
    let h = 1e-6;
    for _ in 0..30 {
        let f = closure(steps, x.x, x.y);
        let j0 = (closure(steps, x.x + h, x.y) - f) / h;
        let j1 = (closure(steps, x.x, x.y + h) - f) / h;
        let j = Matrix2::from_columns(&[j0, j1]);
        let step = solve(j.transpose() * j, -(j.transpose() * f))?;
        x += step;
        if !(x.x.abs() < 0.5 && x.y.abs() < 0.5) {
            return Err(DynamicError::NoConvergence);
        }
        if step.norm() < 1e-9 {
            break;
        }
    }
    Ok(AttitudeOffsets {
        roll_deg: -x.x.to_degrees(),
        pitch_deg: -x.y.to_degrees(),
        residual: closure(steps, x.x, x.y).norm(),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A walk around a rectangle whose compass suffers known attitude errors.
    fn rectangle(roll_err: f64, pitch_err: f64) -> (Vec<StepSample>, Vec<f64>) {
        let mut steps = Vec::new();
        let mut truth = Vec::new();
        for (leg, n) in [(10f64, 60), (100.0, 40), (190.0, 60), (280.0, 40)] {
            for _ in 0..n {
                let true_az = leg.to_radians();
                let tan_incl = 2.0;
                let measured =
                    true_az + azimuth_error_from_attitude(roll_err, pitch_err, tan_incl, true_az);
                steps.push(StepSample {
                    azimuth_rad: measured,
                    magnetic_azimuth_rad: true_az,
                    tan_inclination: tan_incl,
                    length_m: 0.7,
                });
                truth.push(true_az);
            }
        }
        (steps, truth)
    }

    #[test]
    fn recovers_the_offsets_from_known_azimuths() {
        let (steps, truth) = rectangle(1.5f64.to_radians(), -2.0f64.to_radians());
        let o = from_known_azimuths(&steps, &truth).unwrap();
        assert!((o.roll_deg + 1.5).abs() < 0.01, "{o:?}");
        assert!((o.pitch_deg - 2.0).abs() < 0.01, "{o:?}");
    }

    #[test]
    fn closes_a_loop_with_the_right_offsets() {
        let (steps, _) = rectangle(1.5f64.to_radians(), -2.0f64.to_radians());
        let before = closure(&steps, 0.0, 0.0).norm();
        let o = from_closed_loop(&steps).unwrap();
        assert!(before > 1.0, "the errors must open the loop: {before}");
        assert!(o.residual < 0.01, "{o:?}");
        assert!((o.roll_deg + 1.5).abs() < 0.05, "{o:?}");
        assert!((o.pitch_deg - 2.0).abs() < 0.05, "{o:?}");
    }

    #[test]
    fn a_straight_walk_cannot_separate_pitch_and_roll() {
        let steps: Vec<StepSample> = (0..100)
            .map(|_| StepSample {
                azimuth_rad: 0.3,
                magnetic_azimuth_rad: 0.3,
                tan_inclination: 2.0,
                length_m: 0.7,
            })
            .collect();
        let truth = vec![0.3; 100];
        assert_eq!(
            from_known_azimuths(&steps, &truth),
            Err(DynamicError::PoorGeometry)
        );
    }
}
