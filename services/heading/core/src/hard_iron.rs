//! Online refinement of the hard-iron offsets (X0, Y0 of eq. 1.6) from the
//! turns of normal walking: in undisturbed stretches the calibrated
//! horizontal field should stay on a circle about the origin; a recursive
//! least-squares circle fit with forgetting finds where its centre really
//! is, and once the samples cover a wide enough arc the offsets move there.

use crate::compass::{Horizontal, HorizontalCalibration};
use nalgebra::{Matrix3, Vector3};

/// Online hard-iron settings.
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[cfg_attr(feature = "serde", serde(deny_unknown_fields, default))]
#[derive(documented::DocumentedFields)]
pub struct OnlineHardIronSettings {
    /// Refine the offsets online.
    pub enabled: bool,
    /// Memory of the fit, in steps (forgetting factor 1 − 1/memory).
    pub memory_steps: f64,
    /// Arc the steps in memory must cover before a correction, degrees.
    pub min_arc_deg: f64,
    /// Share of the estimated correction applied per step.
    pub gain: f64,
}

impl Default for OnlineHardIronSettings {
    fn default() -> Self {
        Self {
            enabled: true,
            memory_steps: 300.0,
            min_arc_deg: 150.0,
            gain: 0.05,
        }
    }
}

impl OnlineHardIronSettings {
    /// Checks every range.
    pub fn validate(&self) -> Result<(), crate::SettingsError> {
        use crate::SettingsError::OutOfRange;
        if !(self.memory_steps >= 10.0) {
            return Err(OutOfRange("online_hard_iron.memory_steps", ">= 10"));
        }
        if !(self.min_arc_deg > 30.0 && self.min_arc_deg <= 360.0) {
            return Err(OutOfRange("online_hard_iron.min_arc_deg", "30..360"));
        }
        if !(self.gain > 0.0 && self.gain <= 1.0) {
            return Err(OutOfRange("online_hard_iron.gain", "0 < gain <= 1"));
        }
        Ok(())
    }
}

const BINS: usize = 36;

/// Recursive circle fit x² + y² = 2cx·x + 2cy·y + c with forgetting.
#[derive(Debug, Clone)]
pub struct OnlineHardIron {
    settings: OnlineHardIronSettings,
    ata: Matrix3<f64>,
    atb: Vector3<f64>,
    /// Recency weight of each azimuth bin of the samples.
    bins: [f64; BINS],
    corrections: u64,
}

impl OnlineHardIron {
    /// A fit with `settings`.
    pub fn new(settings: OnlineHardIronSettings) -> Self {
        Self {
            settings,
            ata: Matrix3::zeros(),
            atb: Vector3::zeros(),
            bins: [0.0; BINS],
            corrections: 0,
        }
    }

    /// Corrections applied so far.
    pub fn corrections(&self) -> u64 {
        self.corrections
    }

    /// Arc covered by the samples in memory, degrees.
    pub fn arc_deg(&self) -> f64 {
        let occupied = self.bins.iter().filter(|w| **w > 0.05).count();
        360.0 * occupied as f64 / BINS as f64
    }

    /// Forgets everything (after a new static calibration).
    pub fn reset(&mut self) {
        *self = Self::new(self.settings);
    }

    /// Feeds the step-mean *raw* horizontal field (tilt-compensated, before
    /// eq. 1.6) of an undisturbed step; returns the refined calibration when
    /// it moved. The fit works on the raw field scaled by the calibration's
    /// scale factors, so its centre is the offsets themselves, whatever
    /// offsets were in use when each sample came.
    pub fn on_step(
        &mut self,
        raw: Horizontal,
        calibration: &HorizontalCalibration,
    ) -> Option<HorizontalCalibration> {
        // The calibration without its offsets.
        let h = HorizontalCalibration {
            x0_ut: 0.0,
            y0_ut: 0.0,
            ..*calibration
        }
        .apply(raw);
        if !(self.settings.enabled && h.hx_ut.is_finite() && h.hy_ut.is_finite()) {
            return None;
        }
        let lambda = 1.0 - 1.0 / self.settings.memory_steps;
        self.ata *= lambda;
        self.atb *= lambda;
        for w in &mut self.bins {
            *w *= lambda;
        }
        let row = Vector3::new(2.0 * h.hx_ut, 2.0 * h.hy_ut, 1.0);
        self.ata += row * row.transpose();
        self.atb += row * (h.hx_ut * h.hx_ut + h.hy_ut * h.hy_ut);
        let centred = calibration.apply(raw);
        let angle = centred
            .hy_ut
            .atan2(centred.hx_ut)
            .to_degrees()
            .rem_euclid(360.0);
        let bin = ((angle / 360.0 * BINS as f64) as usize).min(BINS - 1);
        if let Some(w) = self.bins.get_mut(bin) {
            *w = 1.0;
        }
        if self.arc_deg() < self.settings.min_arc_deg {
            return None;
        }
        let solution = self.ata.lu().solve(&self.atb)?;
        let (cx, cy) = (solution.x, solution.y);
        let radius_sq = solution.z + cx * cx + cy * cy;
        // A centre outside the circle is no circle fit but a straight walk.
        if !(radius_sq > 0.0) || cx.hypot(cy) > 0.5 * radius_sq.sqrt() {
            return None;
        }
        let gain = self.settings.gain;
        self.corrections += 1;
        Some(HorizontalCalibration {
            x0_ut: calibration.x0_ut + gain * (-cx - calibration.x0_ut),
            y0_ut: calibration.y0_ut + gain * (-cy - calibration.y0_ut),
            ..*calibration
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn converges_to_an_offset_circle_from_walking_turns() {
        let mut fit = OnlineHardIron::new(OnlineHardIronSettings::default());
        let mut cal = HorizontalCalibration::IDENTITY;
        // True offsets: the raw field circles about (6, −4).
        for k in 0..3000 {
            let heading = (k as f64 * 0.02).sin() * 2.5; // swings through ±143°
            let raw = Horizontal {
                hx_ut: 21.6 * heading.cos() + 6.0,
                hy_ut: -21.6 * heading.sin() - 4.0,
            };
            if let Some(c) = fit.on_step(raw, &cal) {
                cal = c;
            }
        }
        assert!((cal.x0_ut + 6.0).abs() < 0.3, "{cal:?}");
        assert!((cal.y0_ut - 4.0).abs() < 0.3, "{cal:?}");
    }

    #[test]
    fn a_straight_walk_moves_nothing() {
        let mut fit = OnlineHardIron::new(OnlineHardIronSettings::default());
        let cal = HorizontalCalibration::IDENTITY;
        for _ in 0..500 {
            let h = Horizontal {
                hx_ut: 21.6,
                hy_ut: 0.3,
            };
            assert!(fit.on_step(h, &cal).is_none());
        }
        assert!(fit.arc_deg() < 30.0);
    }
}
