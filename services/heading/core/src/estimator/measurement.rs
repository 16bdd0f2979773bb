//! The compass measurement and its sigma (eq. 1.5): tilt-compensated,
//! calibrated, true north, per sample and per window; the field magnitude
//! for the disturbance test; the turn tracker fed with the raw horizontal
//! field for calibrations.

use super::HeadingEstimator;
use super::propagation::{Motion, Sample};
use super::window::Window;
use crate::angles::wrap_two_pi;
use crate::attitude::Attitude;
use crate::compass::{Horizontal, azimuth_sigma, tilt_compensate, vertical};
use nalgebra::Vector3;

/// A compass reading.
#[derive(Debug, Clone, Copy)]
pub(super) struct CompassReading {
    /// Azimuth, true north, rad.
    pub(super) azimuth_rad: f64,
    /// Its 1-sigma, rad: eq. (1.5), the residual, and what the calibration
    /// does not know yet.
    pub(super) sigma_rad: f64,
    /// The part of the sigma the calibration leaves (correlated from one
    /// reading to the next, like the residual), rad.
    pub(super) calibration_sigma_rad: f64,
    /// The raw (uncalibrated) horizontal components, µT.
    pub(super) raw: Horizontal,
}

/// The compass at the current sample.
#[derive(Debug, Clone, Copy, Default)]
pub(super) struct CompassState {
    pub(super) reading: Option<CompassReading>,
    /// Inclination of the field, rad (down positive).
    pub(super) inclination_rad: f64,
}

/// The compass of a window.
#[derive(Debug, Clone, Copy)]
pub(super) struct WindowCompass {
    /// Attitude from the window's mean direction of gravity.
    pub(super) attitude: Attitude,
    pub(super) reading: Option<CompassReading>,
    /// Vertical field of the window's mean, level frame, µT.
    pub(super) vertical_ut: f64,
}

/// Clean windows (about a minute of walking) before the vertical hard iron
/// applies to a calibration from a turn or a profile.
const STATIC_VERTICAL_MIN_WINDOWS: u32 = 100;

impl HeadingEstimator {
    /// Compass from a field (iron-corrected) and an attitude: azimuth (true
    /// north), sigma and the raw horizontal components.
    pub(super) fn compass_of(
        &self,
        b: &Vector3<f64>,
        attitude: &Attitude,
    ) -> Option<CompassReading> {
        let raw = tilt_compensate(b, attitude);
        let h = self.calibration.current.apply(raw);
        let horizontal = h.norm();
        if !(horizontal > 1.0) {
            return None;
        }
        let tan_incl = vertical(b, attitude).abs() / horizontal;
        let s = &self.settings;
        let calibration_sigma = self.calibration.sigma_rad(raw);
        let sigma = azimuth_sigma(
            s.attitude_sigma_deg.to_radians(),
            s.attitude_sigma_deg.to_radians(),
            tan_incl,
            h.azimuth(),
            s.mag_noise_ut / horizontal,
        )
        .hypot(s.compass_residual_deg.to_radians())
        .hypot(calibration_sigma);
        Some(CompassReading {
            azimuth_rad: wrap_two_pi(h.azimuth() + s.declination_deg.to_radians()),
            sigma_rad: sigma,
            calibration_sigma_rad: calibration_sigma,
            raw,
        })
    }

    /// The calibrated field's magnitude, less the vertical hard iron the
    /// walk has shown (a horizontal calibration, from a turn or not, does
    /// not know it). With a calibration from a turn or a profile, only
    /// once the walk has spread it over many places: nothing else tests
    /// the windows it is learnt from, and the first ones share the floor
    /// of the place the turn was made in.
    fn field_norm(&self, b: &Vector3<f64>, raw: Horizontal) -> f64 {
        let h = self.calibration.current.apply(raw);
        let min_windows = if self.calibration.learning() {
            1
        } else {
            STATIC_VERTICAL_MIN_WINDOWS
        };
        let offset = self.calibration.walking.vertical_offset_ut(min_windows);
        (h.norm().powi(2) + (vertical(b, &self.motion.attitude) - offset).powi(2)).sqrt()
    }

    /// The sample's compass: the reading, the inclination, the turn tracker
    /// (a finished turn may calibrate) and the field magnitude for the
    /// disturbance test. The iron-corrected field, and the field magnitude
    /// (the last one without a reading), µT.
    pub(super) fn measure_compass(&mut self, s: &Sample, motion: &Motion) -> (Vector3<f64>, f64) {
        let b = self.settings.iron.apply(&s.b_meas);
        self.compass.reading = if s.mag_ok {
            self.compass_of(&b, &self.motion.attitude)
        } else {
            None
        };
        let mut field_norm = self.last.field_norm_ut;
        if let Some(reading) = self.compass.reading {
            let raw = reading.raw;
            let h = self.calibration.current.apply(raw).norm();
            self.compass.inclination_rad = vertical(&b, &self.motion.attitude).atan2(h);
            if self.turn.update(
                motion.yaw_rate_radps,
                s.dt_s,
                raw,
                self.settings.turn_rate_dps.to_radians(),
            ) {
                self.finish_turn();
            }
            field_norm = self.field_norm(&b, raw);
            self.gate.disturbance.on_sample(field_norm);
        }
        (b, field_norm)
    }

    /// The window's compass is the mean of the samples' compasses: each with
    /// the attitude of its own sample, so a unit that turns within a step (a
    /// hand, a pocket) gives the mean azimuth the gyro's mean is compared
    /// with. The mean field's horizontal components stay for the
    /// calibrations.
    pub(super) fn window_compass(&self, w: &Window) -> WindowCompass {
        let n = f64::from(w.down_samples.max(1));
        let attitude = Attitude::from_down(&(w.down_sum / n))
            .map(|a| self.with_offsets(a))
            .unwrap_or(self.motion.attitude);
        let b_mean = w.b_sum / f64::from(w.b_samples.max(1));
        let reading = if w.b_samples > 0 {
            self.compass_of(&b_mean, &attitude).map(|reading| {
                let n = f64::from(w.compass.count().max(1));
                match w.compass.mean() {
                    Some(mean) => CompassReading {
                        azimuth_rad: mean,
                        sigma_rad: w.compass_sigma_sum_rad / n,
                        ..reading
                    },
                    None => reading,
                }
            })
        } else {
            None
        };
        WindowCompass {
            attitude,
            reading,
            vertical_ut: vertical(&b_mean, &attitude),
        }
    }
}
