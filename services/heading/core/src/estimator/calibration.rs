//! Calibration of the horizontal compass: from the profile, fitted from a
//! turn on the spot, carried over a restart, or learnt while walking; and
//! what the compass knows until one of them is there.

use super::HeadingEstimator;
use crate::calibration::{CalibrationFit, fit_horizontal_with};
use crate::compass::{Horizontal, HorizontalCalibration};
use crate::walking_calibration::{Learnt, WalkingCalibration, WindowField};
use crate::{
    CalibrationPhase, CalibrationReason, CalibrationSource, CalibrationStatus, HeadingSettings,
};

/// The horizontal intensity a turn fit's residual is scaled by when the
/// Earth field here is not known, µT (mid latitudes).
const DEFAULT_HORIZONTAL_UT: f64 = 20.0;

/// Short chords a long chord may span (two minutes of 15 m chords).
const SHORT_CHORDS: usize = 16;

/// The short chords the walking fit used, by their first fix's time, with
/// what each knew (1/σ², rad⁻²): what a long chord over the same fixes has
/// already told it.
#[derive(Debug, Clone, Copy, Default)]
struct ShortChords {
    used: [(u64, f64); SHORT_CHORDS],
    len: usize,
}

impl ShortChords {
    fn push(&mut self, start_ns: u64, information: f64) {
        if self.len == SHORT_CHORDS {
            self.used.copy_within(1.., 0);
            self.len -= 1;
        }
        if let Some(slot) = self.used.get_mut(self.len) {
            *slot = (start_ns, information);
            self.len += 1;
        }
    }

    /// What the short chords from `start_ns` on knew; all are forgotten
    /// (the next long chord starts where this one ends).
    fn take_since(&mut self, start_ns: u64) -> f64 {
        let known = self
            .used
            .get(..self.len)
            .unwrap_or_default()
            .iter()
            .filter(|(t, _)| *t >= start_ns)
            .map(|(_, information)| information)
            .sum();
        self.len = 0;
        known
    }
}

/// The calibration in use and where it came from.
#[derive(Debug, Clone)]
pub(super) struct CalibrationState {
    pub(super) current: HorizontalCalibration,
    pub(super) source: CalibrationSource,
    pub(super) last_fit: Option<CalibrationFit>,
    /// The last full turn on the spot was refused.
    turn_refused: bool,
    /// The fit while walking (also the prior's sigma before it learnt).
    pub(super) walking: WalkingCalibration,
    diverged: bool,
    /// The state as of the last change.
    pub(super) status: CalibrationStatus,
    /// The last GNSS course and long chord the walking fit used, ns.
    course_used_ns: Option<u64>,
    long_chord_used_ns: Option<u64>,
    short_chords: ShortChords,
}

impl CalibrationState {
    /// The profile's calibration, when it has one; none otherwise.
    pub(super) fn new(settings: &HeadingSettings) -> Self {
        let profile = settings.calibration != HorizontalCalibration::IDENTITY
            || settings.iron != crate::IronCalibration::default();
        Self {
            current: settings.calibration,
            source: if profile {
                CalibrationSource::Profile
            } else {
                CalibrationSource::None
            },
            last_fit: None,
            turn_refused: false,
            walking: WalkingCalibration::new(settings.walking_calibration, settings.calibration)
                .with_misalignment_prior(if settings.gnss.estimate_misalignment {
                    settings.compass_bias_deg.to_radians()
                } else {
                    0.0
                }),
            diverged: false,
            status: CalibrationStatus::default(),
            course_used_ns: None,
            long_chord_used_ns: None,
            short_chords: ShortChords::default(),
        }
        .with_status(settings)
    }

    fn with_status(mut self, settings: &HeadingSettings) -> Self {
        self.status = self.status(settings, DEFAULT_HORIZONTAL_UT);
        self
    }

    /// No static calibration (turn, profile, restart): the walk's own
    /// calibration is in use, learnt or still being learnt.
    pub(super) fn learning(&self) -> bool {
        matches!(
            self.source,
            CalibrationSource::None | CalibrationSource::Online
        )
    }

    /// The walk's own fit is learning (and with it the misalignment).
    pub(super) fn walking_in_use(&self, settings: &HeadingSettings) -> bool {
        self.learning() && settings.walking_calibration.enabled
    }

    /// A calibration fitted on this run is in use.
    pub(super) fn fitted_on_this_run(&self) -> bool {
        matches!(
            self.source,
            CalibrationSource::Turn | CalibrationSource::Online
        )
    }

    /// 1-sigma of the azimuth the calibration in use gives `raw`, rad: what
    /// the walk has not yet taught; 0 for a static calibration (its
    /// residual is the compass's residual setting).
    pub(super) fn sigma_rad(&self, raw: Horizontal) -> f64 {
        if self.learning() {
            self.walking.azimuth_sigma(raw)
        } else {
            0.0
        }
    }

    /// The state a heading carries.
    /// `horizontal_ut`: the horizontal intensity a turn fit's relative
    /// residual is scaled by.
    pub(super) fn status(
        &self,
        settings: &HeadingSettings,
        horizontal_ut: f64,
    ) -> CalibrationStatus {
        let fit = self
            .last_fit
            .filter(|_| self.source == CalibrationSource::Turn);
        let walking = &self.walking;
        let (phase, reason) = match self.source {
            CalibrationSource::Turn
            | CalibrationSource::Profile
            | CalibrationSource::Resumed
            | CalibrationSource::Online => (CalibrationPhase::Calibrated, CalibrationReason::None),
            CalibrationSource::None if walking.windows() > 0 && !self.diverged => {
                (CalibrationPhase::Calibrating, CalibrationReason::None)
            }
            CalibrationSource::None => (
                CalibrationPhase::Uncalibrated,
                if self.diverged {
                    CalibrationReason::Diverged
                } else if self.turn_refused {
                    CalibrationReason::TurnRefused
                } else if !settings.walking_calibration.enabled {
                    CalibrationReason::Disabled
                } else {
                    CalibrationReason::NoData
                },
            ),
        };
        CalibrationStatus {
            phase,
            source: self.source,
            reason,
            residual_ut: fit.map_or(walking.residual_ut(), |f| f.residual * horizontal_ut),
            samples: fit.map_or(walking.windows(), |f| {
                u32::try_from(f.samples).unwrap_or(u32::MAX)
            }),
            sigma_rad: if self.learning() {
                walking.worst_sigma()
            } else {
                fit.map_or(0.0, |f| f.residual)
            },
        }
    }
}

impl HeadingEstimator {
    /// Brings the calibration state the headings carry up to date.
    pub(super) fn refresh_calibration_status(&mut self) {
        let horizontal = self
            .gate
            .expected_horizontal_ut
            .unwrap_or(DEFAULT_HORIZONTAL_UT);
        self.calibration.status = self.calibration.status(&self.settings, horizontal);
    }

    /// A predecessor's calibration, when valid.
    pub(super) fn resume_calibration(&mut self, calibration: HorizontalCalibration) {
        if calibration.is_valid() {
            self.calibration.current = calibration;
            self.calibration.source = CalibrationSource::Resumed;
            self.gate.disturbance.relearn_reference();
            self.refresh_calibration_status();
        }
    }

    /// A turn ended: a full one calibrates the compass (when enabled). The
    /// compass changed, so whatever the filter learnt from the uncalibrated
    /// one goes, its azimuth comes back at the next fix, and windows
    /// measured with the old compass are forgotten. A full turn whose fit
    /// is refused (a disturbed field) leaves the calibration as it was,
    /// with the reason.
    pub(super) fn finish_turn(&mut self) {
        let full_turn = self.turn.angle_rad().abs() >= 330f64.to_radians();
        if self.settings.auto_calibration && full_turn {
            match fit_horizontal_with(
                self.turn.points(),
                self.settings.calibration_max_residual,
                self.settings.calibration_model,
            ) {
                Ok(fit) => self.use_static_fit(fit),
                Err(_) => self.calibration.turn_refused = true,
            }
            self.refresh_calibration_status();
        }
        self.turn.reset();
    }

    fn use_static_fit(&mut self, fit: CalibrationFit) {
        // The misalignment is the unit's, whatever its calibration: what
        // the walk's own fit learnt of it carries over.
        if self.calibration.walking_in_use(&self.settings) {
            let (mean, sigma) = self.calibration.walking.misalignment();
            self.course.misalignment = super::course::Misalignment::seeded(
                mean,
                sigma,
                self.settings.compass_bias_deg.to_radians(),
            );
        }
        let c = &mut self.calibration;
        c.current = fit.calibration;
        c.source = CalibrationSource::Turn;
        c.last_fit = Some(fit);
        c.turn_refused = false;
        c.diverged = false;
        c.walking.reset_to(fit.calibration);
        self.stats.calibrations += 1;
        self.gate.disturbance.relearn_reference();
        self.gate.realign = true;
        self.windows.history.forget();
    }

    /// A window's field for the calibration while walking (when no static
    /// calibration is in use; with one, only its vertical field, for the
    /// vertical hard iron). Its disturbance verdict only counts once the
    /// calibration is known: before, the field magnitude the detection
    /// judges by wanders with the heading by as much as the hard iron,
    /// and the fit's own tests (the vertical field, the innovation) judge.
    pub(super) fn learn_calibration(&mut self, field: WindowField) {
        if self.standstill.still() {
            return;
        }
        if !self.calibration.learning() {
            self.calibration.walking.observe_vertical(&field);
            return;
        }
        if !self.settings.walking_calibration.enabled {
            return;
        }
        let was_calibrated = self.calibration.walking.calibrated();
        let field = WindowField {
            disturbed: field.disturbed && was_calibrated,
            ..field
        };
        match self.calibration.walking.learn(&field) {
            Learnt::Used => {
                self.follow_new_calibration();
                let c = &mut self.calibration;
                c.diverged = false;
                self.stats.walking_calibration_updates += 1;
                if !was_calibrated && c.walking.calibrated() {
                    c.source = CalibrationSource::Online;
                    self.gate.disturbance.relearn_reference();
                }
            }
            Learnt::Restarted => {
                self.follow_new_calibration();
                let c = &mut self.calibration;
                c.short_chords = ShortChords::default();
                c.source = CalibrationSource::None;
                c.diverged = true;
                self.gate.disturbance.relearn_reference();
            }
            Learnt::Refused(_) => {}
        }
    }

    /// The calibration learnt moved: the compass's frame with it. The
    /// bias filter follows the compass, so its azimuth moves by what the
    /// compass moved at the fields its azimuth came from, by their shares
    /// (disturbed now or not: the filter's error is those compasses');
    /// nothing else it learnt changes.
    fn follow_new_calibration(&mut self) {
        let new = self.calibration.walking.calibration();
        if self.fusion.filter.aligned() {
            let current = self.calibration.current;
            let delta = self.fusion.anchors.weighed(|raw| {
                crate::angles::wrap_pi(new.apply(raw).azimuth() - current.apply(raw).azimuth())
            });
            self.fusion.filter.shift_azimuth(delta);
            self.windows.history.shift_azimuths(delta);
            self.windows.held.shift_azimuths(delta);
            self.windows.current.shift_azimuths(delta);
        }
        self.calibration.current = new;
    }

    /// A GNSS course on a straight window, `gyro_rad` the window's
    /// relative gyro azimuth: an absolute azimuth for the walking fit
    /// (each fix once), which learns the misalignment with it. The course
    /// is the walking direction; the unit points `mounting_yaw_deg` off
    /// it, and the compass is magnetic.
    ///
    /// A receiver without courses gives short chords, soon, and long ones
    /// (with the mean gyro azimuth along them). The short chords along a
    /// long one telescope into it: together they know what it knows,
    /// though taken one by one they seem to know less. So a long chord
    /// brings what the short ones it spans did not (its information less
    /// theirs), and nothing when they knew as much.
    pub(super) fn calibrate_on_course(&mut self, t_ns: u64, gyro_rad: f64, turned_rad: f64) {
        if !self.calibration.walking_in_use(&self.settings) {
            return;
        }
        let s = &self.settings;
        let to_magnetic = (s.mounting_yaw_deg - s.declination_deg).to_radians();
        let short = self.course.latest.and_then(super::course::Latest::chord);
        // A receiver's course at the window's gyro azimuth (on a straight
        // stride), a chord at the mean one along it (straight by its making).
        if let Some(course) = self.recent_course(t_ns, 1.0)
            && (short.is_some() || turned_rad.abs() <= 2f64.to_radians())
            && self.calibration.course_used_ns != Some(course.t_ns)
        {
            self.calibration.course_used_ns = Some(course.t_ns);
            let sigma = self.course_sigma(&course);
            let gyro = short.map_or(gyro_rad, |c| c.gyro_rad);
            if self.observe_course(gyro, course.course_rad + to_magnetic, sigma)
                && let Some(chord) = short
            {
                self.calibration
                    .short_chords
                    .push(chord.start_ns, sigma.powi(-2));
            }
        }
        if short.is_some()
            && let Some(chord) = self.recent_long_chord(t_ns)
            && self.calibration.long_chord_used_ns != Some(chord.course.t_ns)
        {
            self.calibration.long_chord_used_ns = Some(chord.course.t_ns);
            let known = self.calibration.short_chords.take_since(chord.start_ns);
            let extra = chord.sigma_rad.powi(-2) - known;
            if extra > 0.0 {
                self.observe_course(
                    chord.gyro_rad,
                    chord.course.course_rad + to_magnetic,
                    extra.sqrt().recip(),
                );
            }
        }
    }

    /// An absolute magnetic azimuth at `gyro_rad` for the walking fit;
    /// true when it was used.
    fn observe_course(&mut self, gyro_rad: f64, magnetic_rad: f64, sigma_rad: f64) -> bool {
        let used = self
            .calibration
            .walking
            .observe_azimuth(gyro_rad, magnetic_rad, sigma_rad)
            == Learnt::Used;
        if used {
            self.stats.calibration_course_updates += 1;
        }
        used
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_long_chord_is_told_only_of_the_short_ones_from_its_start() {
        let mut short = ShortChords::default();
        // The street before (from 0 s), then the long chord's (from 40 s).
        for (start_s, information) in [(0u64, 1.0), (40, 2.0), (52, 3.0)] {
            short.push(start_s * 1_000_000_000, information);
        }
        assert_eq!(short.take_since(40_000_000_000), 5.0);
        assert_eq!(short.take_since(0), 0.0, "all forgotten once told");
    }
}
