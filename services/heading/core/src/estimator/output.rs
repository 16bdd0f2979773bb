//! What the estimator gives out: the fused azimuth of a sample, the
//! azimuth of walk of a step (over a stride, where hip sway cancels), the
//! flags and the redundancy.

use super::HeadingEstimator;
use super::measurement::CompassReading;
use super::propagation::Sample;
use super::window::{StepRecord, Window};
use crate::angles::{wrap_pi, wrap_two_pi};
use crate::attitude::Attitude;
use crate::steps::DetectedStep;
use crate::{AzimuthSource, Flags, HeadingState, Mode, StepOutput, redundancy_pct};

/// Stride-mean azimuths at a step, rad.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(super) struct Stride {
    pub(super) compass_rad: f64,
    pub(super) gyro_rad: f64,
}

/// An azimuth with its sigma and the mode it came from.
#[derive(Debug, Clone, Copy)]
pub(super) struct Azimuth {
    pub(super) azimuth_rad: f64,
    pub(super) sigma_rad: f64,
    pub(super) mode: Mode,
}

impl Azimuth {
    fn new(azimuth_rad: f64, sigma_rad: f64, mode: Mode) -> Self {
        Self {
            azimuth_rad,
            sigma_rad,
            mode,
        }
    }
}

/// What a closed window gives a step.
#[derive(Debug, Clone, Copy)]
pub(super) struct StepWindow<'a> {
    pub(super) window: &'a Window,
    pub(super) attitude: Attitude,
    pub(super) compass: Option<CompassReading>,
    pub(super) gyro_mean: f64,
    pub(super) stride: Option<Stride>,
}

impl HeadingEstimator {
    /// The fused azimuth of the current sample, its sigma and mode. Fused:
    /// the bias filter's azimuth, the gyroscope's short-term shape kept on
    /// the compass by the updates while the field is stable.
    pub(super) fn fused(&self) -> Azimuth {
        let compass = self.compass.reading;
        let filter = &self.fusion.filter;
        let gyro = (filter.azimuth(), self.gyro_sigma());
        match self.settings.azimuth_source {
            AzimuthSource::Compass => match compass {
                Some(c) => Azimuth::new(c.azimuth_rad, c.sigma_rad, Mode::Compass),
                None => Azimuth::new(
                    self.last.azimuth_rad,
                    self.last.sigma_azimuth_rad,
                    Mode::Compass,
                ),
            },
            AzimuthSource::Gyro if filter.aligned() => {
                Azimuth::new(gyro.0, gyro.1, Mode::GyroBridge)
            }
            AzimuthSource::Fused if filter.aligned() => {
                Azimuth::new(gyro.0, gyro.1, self.fused_mode())
            }
            _ => match compass {
                Some(c) => Azimuth::new(c.azimuth_rad, core::f64::consts::PI, Mode::Initialising),
                None => Azimuth::new(
                    self.last.azimuth_rad,
                    core::f64::consts::PI,
                    Mode::Initialising,
                ),
            },
        }
    }

    /// The gyro azimuth's sigma: the bias filter's, which is relative to
    /// the compass it follows, what the calibration of that compass does
    /// not know yet (at the fixes' fields it rests on, by their shares), and the
    /// compass's error no fix averages away. The last stays whole when
    /// GNSS courses have learnt the misalignment: what the courses see
    /// of the compass's error as a constant is also the calibration's
    /// error that varies with the heading, which the walk they were
    /// taken on has not sampled evenly.
    fn gyro_sigma(&self) -> f64 {
        self.fusion
            .filter
            .sigma_azimuth()
            .hypot(self.fusion.frame_sigma_rad)
            .hypot(self.settings.compass_bias_deg.to_radians())
    }

    fn fused_mode(&self) -> Mode {
        match (self.gate.disturbed, self.course.last_update_from_gnss) {
            (false, _) => Mode::Compass,
            (true, true) => Mode::Gnss,
            (true, false) => Mode::GyroBridge,
        }
    }

    /// The heading of a sample, from its fused azimuth and field magnitude.
    pub(super) fn heading_state(
        &self,
        s: &Sample,
        fused: Azimuth,
        field_norm: f64,
    ) -> HeadingState {
        let verdict = self.gate.disturbance.verdict();
        let since_update = self.since_bias_update_s(s.t_ns);
        let (compass_azimuth, compass_sigma) = self.compass.reading.map_or(
            (self.last.compass_azimuth_rad, self.last.compass_sigma_rad),
            |c| (c.azimuth_rad, c.sigma_rad),
        );
        let filter = &self.fusion.filter;
        HeadingState {
            azimuth_rad: fused.azimuth_rad,
            sigma_azimuth_rad: fused.sigma_rad,
            compass_azimuth_rad: compass_azimuth,
            compass_sigma_rad: compass_sigma,
            gyro_azimuth_rad: filter.azimuth(),
            gyro_sigma_rad: filter.sigma_azimuth(),
            gyro_bias_radps: filter.bias(),
            gyro_bias_sigma_radps: filter.sigma_bias(),
            pitch_rad: self.motion.attitude.pitch_rad,
            roll_rad: self.motion.attitude.roll_rad,
            field_norm_ut: field_norm,
            field_rms_ut: verdict.rms_ut,
            inclination_rad: self.compass.inclination_rad,
            since_bias_update_s: since_update,
            redundancy_pct: self.redundancy(s.t_ns),
            steps_complete_ns: self.steps.complete_before_ns().saturating_sub(1),
            mode: fused.mode,
            flags: self.flags(s.invalid || s.gap),
            calibration: self.calibration.status,
        }
    }

    pub(super) fn flags(&self, input_invalid: bool) -> Flags {
        Flags {
            disturbed: self.gate.flagged(),
            standstill: self.standstill.still(),
            turning_on_spot: self.on_spot(None, self.turn.angle_rad()),
            pivot: false,
            calibrated: self.calibration.fitted_on_this_run(),
            input_invalid,
        }
    }

    /// Turning on the spot, `turned_rad` into the current turn: a long turn
    /// (beyond `turn_on_spot_deg`) and, for a step, a step as on the spot
    /// would be.
    pub(super) fn on_spot(&self, step_peak_mps2: Option<f64>, turned_rad: f64) -> bool {
        let long_turn = turned_rad.abs() > self.settings.turn_on_spot_deg.to_radians();
        long_turn && step_peak_mps2.is_none_or(|peak| self.pivot_step(peak, turned_rad))
    }

    /// A step in a turn (or less than a second after it) whose acceleration
    /// peak is well below the walking one (any, before the walking one is
    /// known): on the spot, if the turn goes on long enough.
    fn pivot_step(&self, peak_mps2: f64, turned_rad: f64) -> bool {
        turned_rad != 0.0
            && self
                .walking_peak
                .get()
                .is_none_or(|walking| peak_mps2 < self.settings.turn_on_spot_peak_ratio * walking)
    }

    fn redundancy(&self, t_ns: u64) -> f64 {
        let recent = self.since_bias_update_s(t_ns) <= self.settings.recent_update_s;
        let gnss = self
            .recent_course(t_ns, self.settings.gnss.recent_s)
            .is_some();
        redundancy_pct(self.gate.flagged(), recent, gnss)
    }

    /// Stride means (this window and the previous one) of the compass and
    /// gyro azimuths, moved forward by half a step with the gyro's rate over
    /// the last stride (same-side windows, so sway-free): the azimuth of walk
    /// at this step without the left/right alternation (hip sway alternates
    /// left and right) and without lag. Rotations come from ψ: the filter's
    /// azimuth may have jumped at an update.
    pub(super) fn stride(
        &self,
        compass: Option<f64>,
        gyro: f64,
        pure: f64,
        previous: Option<StepRecord>,
    ) -> Option<Stride> {
        let previous = previous?;
        let before = self.windows.history.back(1)?;
        let c = compass?;
        let pc = previous.compass_rad?;
        let turn = wrap_pi(pure - before.pure_rad) / 4.0;
        Some(Stride {
            compass_rad: wrap_two_pi(c - wrap_pi(c - pc) / 2.0 + turn),
            gyro_rad: wrap_two_pi(gyro - wrap_pi(pure - previous.pure_rad) / 2.0 + turn),
        })
    }

    /// The unit's azimuth over a step, its sigma and mode.
    fn step_azimuth(&self, sw: &StepWindow) -> Azimuth {
        let stride = sw.stride;
        let compass = sw.compass.map(|c| {
            (
                stride.map_or(c.azimuth_rad, |st| st.compass_rad),
                c.sigma_rad,
            )
        });
        let gyro_mean = stride.map_or(sw.gyro_mean, |st| st.gyro_rad);
        let filter = &self.fusion.filter;
        let gyro = (gyro_mean, self.gyro_sigma());
        let pi = core::f64::consts::PI;
        match (self.settings.azimuth_source, compass) {
            (AzimuthSource::Compass, Some((c, s))) => Azimuth::new(c, s, Mode::Compass),
            (AzimuthSource::Compass, None) => Azimuth::new(
                sw.window.fused.mean().unwrap_or(gyro_mean),
                pi,
                Mode::Compass,
            ),
            (AzimuthSource::Fused, _) if filter.aligned() => {
                Azimuth::new(gyro.0, gyro.1, self.fused_mode())
            }
            (AzimuthSource::Gyro, _) if filter.aligned() => {
                Azimuth::new(gyro.0, gyro.1, Mode::GyroBridge)
            }
            (_, Some((c, _))) => Azimuth::new(c, pi, Mode::Initialising),
            (_, None) => Azimuth::new(gyro_mean, pi, Mode::Initialising),
        }
    }

    /// The step given out with its window, `turned_rad` into the current
    /// turn as of the window's end.
    pub(super) fn step_output(
        &self,
        t_ns: u64,
        detected: DetectedStep,
        sw: &StepWindow,
        turned_rad: f64,
    ) -> StepOutput {
        let unit = self.step_azimuth(sw);
        let sigma = unit.sigma_rad.min(core::f64::consts::PI);
        let mounting = self.settings.mounting_yaw_deg.to_radians() + self.misalignment_rad();
        let horizontal = sw
            .compass
            .map_or(20.0, |c| self.calibration.current.apply(c.raw).norm());
        let undetectable_compass = (self.settings.disturbance.rms_threshold_ut / horizontal).atan();
        let undetectable = if unit.mode == Mode::Compass {
            undetectable_compass
        } else {
            self.fusion.filter.sigma_azimuth().min(undetectable_compass)
        };
        StepOutput {
            step: detected,
            azimuth_rad: wrap_two_pi(unit.azimuth_rad - mounting),
            sigma_azimuth_rad: sigma,
            pitch_rad: sw.attitude.pitch_rad,
            roll_rad: sw.attitude.roll_rad,
            redundancy_pct: self.redundancy(t_ns),
            since_bias_update_s: self.since_bias_update_s(t_ns),
            undetectable_azimuth_rad: undetectable,
            tilt_rate_radps: self.motion.attitude_gravity.tilt_rate_radps(),
            mode: unit.mode,
            flags: Flags {
                turning_on_spot: self.on_spot(Some(detected.peak_mps2), turned_rad),
                pivot: self.pivot_step(detected.peak_mps2, turned_rad),
                ..self.flags(false)
            },
        }
    }
}
