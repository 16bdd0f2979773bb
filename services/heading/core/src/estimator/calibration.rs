//! Calibration of the horizontal compass: from the profile, fitted from a
//! turn on the spot, carried over a restart, or refined online (hard iron).

use super::HeadingEstimator;
use crate::HeadingSettings;
use crate::calibration::{CalibrationFit, fit_horizontal_with};
use crate::compass::{Horizontal, HorizontalCalibration};
use crate::hard_iron::OnlineHardIron;

/// The calibration in use and where it came from.
#[derive(Debug, Clone)]
pub(super) struct CalibrationState {
    pub(super) current: HorizontalCalibration,
    /// Fitted from a turn or carried over (not the profile's alone).
    pub(super) calibrated: bool,
    pub(super) last_fit: Option<CalibrationFit>,
    pub(super) online: OnlineHardIron,
}

impl CalibrationState {
    /// The profile's calibration.
    pub(super) fn new(settings: &HeadingSettings) -> Self {
        Self {
            current: settings.calibration,
            calibrated: false,
            last_fit: None,
            online: OnlineHardIron::new(settings.online_hard_iron),
        }
    }
}

impl HeadingEstimator {
    /// A predecessor's calibration, when valid.
    pub(super) fn resume_calibration(&mut self, calibration: HorizontalCalibration) {
        if calibration.is_valid() {
            self.calibration.current = calibration;
            self.calibration.calibrated = true;
            self.gate.disturbance.relearn_reference();
        }
    }

    /// A turn ended: a full one calibrates the compass (when enabled). The
    /// compass changed, so whatever the filter learnt from the uncalibrated
    /// one goes, its azimuth comes back at the next fix, and windows
    /// measured with the old compass are forgotten.
    pub(super) fn finish_turn(&mut self) {
        let full_turn = self.turn.angle_rad().abs() >= 330f64.to_radians();
        if self.settings.auto_calibration
            && full_turn
            && let Ok(fit) = fit_horizontal_with(
                self.turn.points(),
                self.settings.calibration_max_residual,
                self.settings.calibration_model,
            )
        {
            self.calibration.current = fit.calibration;
            self.calibration.calibrated = true;
            self.calibration.last_fit = Some(fit);
            self.stats.calibrations += 1;
            self.calibration.online.reset();
            self.gate.disturbance.relearn_reference();
            self.gate.realign = true;
            self.windows.history.forget();
        }
        self.turn.reset();
    }

    /// Online hard-iron refinement from a clean window's field. A static
    /// calibration beats the online circle fit (walking tilts and soft iron
    /// bias it): the online fit is for a unit without one.
    pub(super) fn refine_hard_iron(&mut self, raw: Horizontal) {
        let uncalibrated = !self.calibration.calibrated
            && self.settings.calibration == HorizontalCalibration::IDENTITY;
        if uncalibrated
            && let Some(refined) = self
                .calibration
                .online
                .on_step(raw, &self.calibration.current)
        {
            self.calibration.current = refined;
            self.stats.hard_iron_corrections += 1;
        }
    }
}
