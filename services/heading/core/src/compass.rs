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

/// The four-parameter horizontal calibration of eq. (1.6):
/// Hx = X_sf·Hx_mes + X0, Hy = Y_sf·Hy_mes + Y0.
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[cfg_attr(feature = "serde", serde(deny_unknown_fields, default))]
pub struct HorizontalCalibration {
    /// Scale factor of Hx.
    pub x_sf: f64,
    /// Scale factor of Hy.
    pub y_sf: f64,
    /// Offset of Hx, µT.
    pub x0_ut: f64,
    /// Offset of Hy, µT.
    pub y0_ut: f64,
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
    };

    /// Applies eq. (1.6).
    pub fn apply(&self, h: Horizontal) -> Horizontal {
        Horizontal {
            hx_ut: self.x_sf * h.hx_ut + self.x0_ut,
            hy_ut: self.y_sf * h.hy_ut + self.y0_ut,
        }
    }

    /// True when every parameter is finite and the scale factors positive.
    pub fn is_valid(&self) -> bool {
        [self.x_sf, self.y_sf, self.x0_ut, self.y0_ut]
            .iter()
            .all(|v| v.is_finite())
            && self.x_sf > 0.0
            && self.y_sf > 0.0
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
    fn calibration_applies_scale_then_offset() {
        let c = HorizontalCalibration {
            x_sf: 2.0,
            y_sf: 0.5,
            x0_ut: 1.0,
            y0_ut: -1.0,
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
