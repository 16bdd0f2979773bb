//! Tilt-compensated magnetic compass, paper eqs. (1.1), (1.2) and (1.6).

use crate::angles::wrap_two_pi;
use crate::attitude::Attitude;
use nalgebra::Vector3;

/// Horizontal components of the field, µT.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct Horizontal {
    /// Component along the horizontal projection of the x axis.
    pub hx_ut: f64,
    /// Component along the horizontal projection of the y axis.
    pub hy_ut: f64,
}

impl Horizontal {
    /// Magnetic azimuth of the unit's x axis, α = atan2(−Hy, Hx), in [0, 2π).
    pub fn azimuth(&self) -> f64 {
        wrap_two_pi((-self.hy_ut).atan2(self.hx_ut))
    }

    /// Horizontal intensity, µT.
    pub fn norm(&self) -> f64 {
        self.hx_ut.hypot(self.hy_ut)
    }
}

/// Projects the measured field `b` (FRD, µT) onto the horizontal plane with
/// pitch θ and roll φ, eqs. (1.1)-(1.2):
/// Hx = bx cosθ + by sinθ sinφ + bz sinθ cosφ, Hy = by cosφ − bz sinφ.
pub fn tilt_compensate(b: &Vector3<f64>, attitude: &Attitude) -> Horizontal {
    let (st, ct) = attitude.pitch_rad.sin_cos();
    let (sp, cp) = attitude.roll_rad.sin_cos();
    Horizontal {
        hx_ut: b.x * ct + b.y * st * sp + b.z * st * cp,
        hy_ut: b.y * cp - b.z * sp,
    }
}

/// Vertical (down) component of the field in the level frame, µT.
pub fn vertical(b: &Vector3<f64>, attitude: &Attitude) -> f64 {
    b.dot(&attitude.down())
}

/// Eq. (1.5): the azimuth error caused by attitude errors, first order:
/// Δα = −Δθ·tanδ·cosα − Δφ·tanδ·sinα, with δ the inclination, α the
/// magnetic azimuth and Δθ (roll), Δφ (pitch) the errors of the attitude
/// used for the tilt compensation (used − true). The paper's roll is
/// positive left side down; with FRD's roll (right side down) the roll term
/// changes sign: Δα = +Δθ·tanδ·cosα − Δφ·tanδ·sinα (a numeric perturbation
/// test pins this).
pub fn azimuth_error_from_attitude(
    roll_error: f64,
    pitch_error: f64,
    tan_inclination: f64,
    azimuth: f64,
) -> f64 {
    let (s, c) = azimuth.sin_cos();
    roll_error * tan_inclination * c - pitch_error * tan_inclination * s
}

/// 1-sigma of the compass azimuth: eq. (1.5) with independent roll and
/// pitch errors, plus the field noise across the horizontal field.
pub fn azimuth_sigma(
    sigma_roll: f64,
    sigma_pitch: f64,
    tan_inclination: f64,
    azimuth: f64,
    sigma_noise: f64,
) -> f64 {
    let (s, c) = azimuth.sin_cos();
    let attitude = tan_inclination.powi(2) * ((sigma_roll * c).powi(2) + (sigma_pitch * s).powi(2));
    (attitude + sigma_noise.powi(2)).sqrt()
}

/// The horizontal calibration of eq. (1.6): Hx = X_sf·Hx_mes + X0,
/// Hy = Y_sf·Hy_mes + Y0, with an optional symmetric cross term
/// (Hx += XY·Hy_mes, Hy += XY·Hx_mes) for the soft iron that is not aligned
/// with the unit's axes; XY = 0 is the paper's four-parameter model.
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[cfg_attr(feature = "serde", serde(deny_unknown_fields, default))]
#[derive(documented::DocumentedFields)]
pub struct HorizontalCalibration {
    /// Scale factor of Hx.
    pub x_sf: f64,
    /// Scale factor of Hy.
    pub y_sf: f64,
    /// Offset of Hx, µT.
    pub x0_ut: f64,
    /// Offset of Hy, µT.
    pub y0_ut: f64,
    /// Cross term of the symmetric soft-iron correction (0: the paper's model).
    pub xy: f64,
}

impl Default for HorizontalCalibration {
    fn default() -> Self {
        Self::IDENTITY
    }
}

impl HorizontalCalibration {
    /// No correction.
    pub const IDENTITY: Self = Self {
        x_sf: 1.0,
        y_sf: 1.0,
        x0_ut: 0.0,
        y0_ut: 0.0,
        xy: 0.0,
    };

    /// Applies eq. (1.6).
    pub fn apply(&self, h: Horizontal) -> Horizontal {
        Horizontal {
            hx_ut: self.x_sf * h.hx_ut + self.xy * h.hy_ut + self.x0_ut,
            hy_ut: self.xy * h.hx_ut + self.y_sf * h.hy_ut + self.y0_ut,
        }
    }

    /// True when every parameter is finite and the scale factors positive.
    pub fn is_valid(&self) -> bool {
        [self.x_sf, self.y_sf, self.x0_ut, self.y0_ut, self.xy]
            .iter()
            .all(|v| v.is_finite())
            && self.x_sf > 0.0
            && self.y_sf > 0.0
            && self.x_sf * self.y_sf > self.xy * self.xy
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_abs_diff_eq;
    use nalgebra::Rotation3;

    /// Field of a unit at azimuth `psi` (magnetic), pitch `theta`, roll `phi`
    /// under a field of horizontal intensity `h` and inclination `incl`,
    /// computed with an explicit rotation matrix R_nb = Rz(ψ) Ry(θ) Rx(φ).
    fn body_field(psi: f64, theta: f64, phi: f64, h: f64, incl: f64) -> Vector3<f64> {
        let m_ned = Vector3::new(h, 0.0, h * incl.tan());
        let r_nb = Rotation3::from_axis_angle(&Vector3::z_axis(), psi)
            * Rotation3::from_axis_angle(&Vector3::y_axis(), theta)
            * Rotation3::from_axis_angle(&Vector3::x_axis(), phi);
        r_nb.inverse() * m_ned
    }

    #[test]
    fn level_unit_facing_east_reads_ninety_degrees() {
        let b = body_field(90f64.to_radians(), 0.0, 0.0, 20.0, 1.1);
        let h = tilt_compensate(&b, &Attitude::default());
        assert_abs_diff_eq!(h.azimuth().to_degrees(), 90.0, epsilon = 1e-9);
        assert_abs_diff_eq!(h.norm(), 20.0, epsilon = 1e-9);
    }

    #[test]
    fn known_attitude_and_field_give_the_known_azimuth() {
        for psi_deg in [0.0, 37.0, 135.0, 222.0, 359.0f64] {
            let (theta, phi) = (12f64.to_radians(), -25f64.to_radians());
            let b = body_field(psi_deg.to_radians(), theta, phi, 21.6, 63f64.to_radians());
            let attitude = Attitude {
                pitch_rad: theta,
                roll_rad: phi,
            };
            let h = tilt_compensate(&b, &attitude);
            let err = crate::angles::wrap_pi(h.azimuth() - psi_deg.to_radians());
            assert_abs_diff_eq!(err, 0.0, epsilon = 1e-9);
            assert_abs_diff_eq!(h.norm(), 21.6, epsilon = 1e-9);
        }
    }

    #[test]
    fn eq_1_5_matches_a_numeric_perturbation_of_the_attitude() {
        let incl = 63f64.to_radians();
        let (theta, phi) = (4f64.to_radians(), -3f64.to_radians());
        let eps = 1e-5;
        for psi_deg in [0.0, 30.0, 90.0, 150.0, 240.0, 315.0f64] {
            let psi = psi_deg.to_radians();
            let b = body_field(psi, theta, phi, 21.6, incl);
            let exact = Attitude {
                pitch_rad: theta,
                roll_rad: phi,
            };
            let az = |a: Attitude| tilt_compensate(&b, &a).azimuth();
            let a0 = az(exact);
            let d_roll = crate::angles::wrap_pi(
                az(Attitude {
                    roll_rad: phi + eps,
                    ..exact
                }) - a0,
            ) / eps;
            let d_pitch = crate::angles::wrap_pi(
                az(Attitude {
                    pitch_rad: theta + eps,
                    ..exact
                }) - a0,
            ) / eps;
            // Using roll + ε is a roll error of +ε (used − true).
            // Eq. (1.5) is first order about level: compare at small tilt.
            let predicted_roll = azimuth_error_from_attitude(1.0, 0.0, incl.tan(), psi);
            let predicted_pitch = azimuth_error_from_attitude(0.0, 1.0, incl.tan(), psi);
            assert_abs_diff_eq!(d_roll, predicted_roll, epsilon = 0.15 * incl.tan());
            assert_abs_diff_eq!(d_pitch, predicted_pitch, epsilon = 0.15 * incl.tan());
        }
    }

    #[test]
    fn azimuth_sigma_follows_eq_1_5() {
        let t = 2.0;
        // Facing north only the roll error matters, facing east only pitch.
        assert_abs_diff_eq!(
            azimuth_sigma(0.01, 0.02, t, 0.0, 0.0),
            0.02,
            epsilon = 1e-12
        );
        assert_abs_diff_eq!(
            azimuth_sigma(0.01, 0.02, t, core::f64::consts::FRAC_PI_2, 0.0),
            0.04,
            epsilon = 1e-12
        );
        assert_abs_diff_eq!(azimuth_sigma(0.0, 0.0, t, 1.0, 0.03), 0.03, epsilon = 1e-12);
    }

    #[test]
    fn calibration_applies_scale_then_offset() {
        let c = HorizontalCalibration {
            x_sf: 2.0,
            y_sf: 0.5,
            x0_ut: 1.0,
            y0_ut: -1.0,
            xy: 0.0,
        };
        let h = c.apply(Horizontal {
            hx_ut: 3.0,
            hy_ut: 4.0,
        });
        assert_eq!((h.hx_ut, h.hy_ut), (7.0, 1.0));
        assert!(c.is_valid());
        assert!(!HorizontalCalibration { x_sf: 0.0, ..c }.is_valid());
    }
}
