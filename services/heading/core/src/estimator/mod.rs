//! The per-sample heading pipeline (paper §1 and §3 together).
//!
//! Per sample: attitude from the filtered specific force, the
//! tilt-compensated and calibrated compass with its sigma (1.5), the field
//! magnitude for the disturbance test, the gyro azimuth propagated by the
//! bias filter, and the fused azimuth: the compass while the field is
//! stable, the gyroscope bridging from the last good compass value while it
//! is disturbed.
//!
//! Per step: attitude and compass from the step's mean specific force and
//! field (gait accelerations average out over a step), the disturbance
//! verdict over the last steps, the bias filter's prediction and update,
//! online hard-iron refinement, GNSS course use, and the step's azimuth of
//! walk.
//!
//! One file per step, each with its own state, in the order they run:
//! [`propagation`] (sample checks, attitude, gyro), [`measurement`] (the
//! compass and its sigma), [`window`] (step windows and their history),
//! [`gate`] (disturbance verdict, quarantine, refusals, realignment),
//! [`fusion`] (the bias filter's prediction and fixes), [`calibration`]
//! (turn, profile, online hard iron), [`course`] (GNSS-course aiding) and
//! [`output`] (the fused azimuth, the step's azimuth and flags).

mod calibration;
mod course;
mod fusion;
mod gate;
mod measurement;
mod output;
mod propagation;
mod window;

use crate::bias::{AzimuthFix, BiasFilter};
use crate::calibration::CalibrationFit;
use crate::compass::HorizontalCalibration;
use crate::disturbance::Verdict;
use crate::standstill::StandstillDetector;
use crate::steps::{DetectedStep, StepDetector};
use crate::turn::{TurnTracker, WalkingPeak};
use crate::walking_calibration::WindowField;
use crate::{HeadingSettings, HeadingState, HeadingUpdate, ImuInput, SettingsError, StepOutput};
use calibration::CalibrationState;
use course::CourseAiding;
use fusion::BiasFusion;
use gate::CompassGate;
use measurement::CompassState;
use output::StepWindow;
use propagation::Propagation;
use window::{StepRecord, Windows};

/// Counters of what the estimator saw and did.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct EstimatorStats {
    /// Samples processed.
    pub samples: u64,
    /// Samples with at least one invalid reading.
    pub invalid_samples: u64,
    /// Samples that followed a gap in time.
    pub gaps: u64,
    /// Calibrations fitted (turns on the spot).
    pub calibrations: u32,
    /// Calibration updates learnt while walking.
    pub walking_calibration_updates: u64,
    /// GNSS courses the calibration learnt while walking used.
    pub calibration_course_updates: u64,
    /// Bias updates from the compass.
    pub compass_updates: u64,
    /// Bias updates from the GNSS course.
    pub gnss_updates: u64,
    /// Bias initialisations at rest or on a straight line (eq. 3.5).
    pub bias_initialisations: u64,
    /// Step windows judged disturbed.
    pub disturbed_windows: u64,
    /// Fixes the Kalman gate left out (undetected disturbances).
    pub rejected_fixes: u64,
    /// Gyro azimuths set back on a steady compass that the gates kept refusing.
    pub realignments: u64,
}

/// The per-sample heading pipeline: named steps, each with its own state
/// (see the submodules), run in order by [`HeadingEstimator::update`] and,
/// at the end of each step window, by `close_window`.
#[derive(Debug, Clone)]
pub struct HeadingEstimator {
    settings: HeadingSettings,
    /// Attitude and propagation.
    motion: Propagation,
    /// The compass measurement and its sigma.
    compass: CompassState,
    /// The compass gate: disturbance, quarantine, refusals, realignment.
    gate: CompassGate,
    /// Calibration: profile, turn, restart, learnt while walking.
    calibration: CalibrationState,
    /// Bias fusion.
    fusion: BiasFusion,
    /// GNSS-course aiding.
    course: CourseAiding,
    /// The step windows: current, held and closed.
    windows: Windows,
    steps: StepDetector,
    turn: TurnTracker,
    standstill: StandstillDetector,
    /// Heel-strike peak of steps outside turns.
    walking_peak: WalkingPeak,
    last: HeadingState,
    stats: EstimatorStats,
}

/// An estimator's state worth carrying across a process restart.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[cfg_attr(feature = "serde", serde(deny_unknown_fields))]
pub struct ResumeState {
    /// Gyro bias and its 1-sigma, rad/s.
    pub gyro_bias_radps: Option<(f64, f64)>,
    /// The horizontal calibration, when the run changed it.
    pub calibration: Option<HorizontalCalibration>,
}

impl HeadingEstimator {
    /// An estimator with `settings` (validated).
    pub fn new(settings: HeadingSettings) -> Result<Self, SettingsError> {
        settings.validate()?;
        Ok(Self {
            settings,
            motion: Propagation::new(&settings),
            compass: CompassState::default(),
            gate: CompassGate::new(&settings),
            calibration: CalibrationState::new(&settings),
            fusion: BiasFusion::new(&settings),
            course: CourseAiding::default(),
            windows: Windows::default(),
            steps: StepDetector::new(settings.steps),
            turn: TurnTracker::new(),
            standstill: StandstillDetector::new(settings.standstill),
            walking_peak: WalkingPeak::default(),
            last: HeadingState::default(),
            stats: EstimatorStats::default(),
        })
    }

    /// The settings in use.
    pub fn settings(&self) -> &HeadingSettings {
        &self.settings
    }

    /// Counters.
    pub fn stats(&self) -> EstimatorStats {
        self.stats
    }

    /// Replaces the magnetic declination (e.g. with the recording's own), degrees east.
    pub fn set_declination_deg(&mut self, declination_deg: f64) {
        if declination_deg.is_finite() && declination_deg.abs() <= 180.0 {
            self.settings.declination_deg = declination_deg;
        }
    }

    /// Sets the Earth's field magnitude expected here (World Magnetic Model), µT.
    pub fn set_expected_field_ut(&mut self, field_ut: f64) {
        self.gate.disturbance.set_expected_field(field_ut);
    }

    /// Sets the Earth's field expected here (World Magnetic Model): its
    /// magnitude (µT) for the disturbance test, and with its inclination
    /// (degrees, down positive) the horizontal intensity a deflection is
    /// judged by. Non-finite values leave the setting alone.
    pub fn set_expected_field(&mut self, field_ut: f64, inclination_deg: f64) {
        self.gate.disturbance.set_expected_field(field_ut);
        if field_ut.is_finite() && field_ut > 0.0 && inclination_deg.abs() < 90.0 {
            let horizontal = field_ut * inclination_deg.to_radians().cos();
            self.gate.expected_horizontal_ut = Some(horizontal);
            let vertical = field_ut * inclination_deg.to_radians().sin();
            self.calibration
                .walking
                .set_expected_field(horizontal, vertical);
        }
    }

    /// The horizontal calibration in use.
    pub fn calibration(&self) -> HorizontalCalibration {
        self.calibration.current
    }

    /// What a restarted estimator should resume from: the gyro bias with
    /// its sigma once known, and the calibration when the run changed it
    /// (fitted from a turn or refined online).
    pub fn resume_state(&self) -> ResumeState {
        let filter = &self.fusion.filter;
        let calibration = self.calibration.current;
        ResumeState {
            gyro_bias_radps: filter
                .bias_known()
                .then(|| (filter.bias(), filter.sigma_bias())),
            calibration: (calibration != self.settings.calibration).then_some(calibration),
        }
    }

    /// Carries on from a predecessor's state (after a restart): its bias
    /// instead of waiting for a standstill, and its calibration.
    pub fn resume(&mut self, state: &ResumeState) {
        if let Some((bias, sigma)) = state.gyro_bias_radps {
            self.fusion.filter.initialise_bias(bias, sigma);
        }
        if let Some(calibration) = state.calibration {
            self.resume_calibration(calibration);
        }
    }

    /// The last accepted calibration fit of this run.
    pub fn last_fit(&self) -> Option<CalibrationFit> {
        self.calibration.last_fit
    }

    /// The bias filter (telemetry, tests).
    pub fn bias_filter(&self) -> &BiasFilter {
        &self.fusion.filter
    }

    /// The latest disturbance verdict.
    pub fn verdict(&self) -> Verdict {
        self.gate.disturbance.verdict()
    }

    /// Processes one sample.
    pub fn update(&mut self, imu: &ImuInput) -> HeadingUpdate {
        self.stats.samples += 1;
        let Some(sample) = self.admit(imu) else {
            return self.held_update();
        };
        let motion = self.track_motion(&sample);
        let (b, field_norm) = self.measure_compass(&sample, &motion);
        self.align_when_settled(&sample);
        self.accumulate_window(&sample, &motion, &b);
        let mut fused = self.fused();
        // Beyond π the azimuth is simply unknown.
        fused.sigma_rad = fused.sigma_rad.min(core::f64::consts::PI);
        self.windows.current.fused.add(fused.azimuth_rad);
        if let Some(v) = motion.vertical_mps2 {
            self.steps.record_vertical(sample.t_ns, v, sample.dt_s);
        }
        let step = if sample.acc_ok {
            self.steps
                .update(sample.t_ns, motion.up_accel_mps2, sample.dt_s)
        } else {
            None
        };
        let window_s = sample.t_ns.saturating_sub(self.windows.current.start_ns) as f64 * 1e-9;
        let step_output = self.on_detector(sample.t_ns, step, window_s);
        let heading = self.heading_state(&sample, fused, field_norm);
        self.last = heading;
        HeadingUpdate {
            heading,
            step: step_output,
        }
    }

    /// Aligns the gyro azimuth on the compass once the attitude filter has
    /// settled; windows before the alignment carry no gyro azimuth.
    fn align_when_settled(&mut self, s: &propagation::Sample) {
        let settled =
            s.t_ns.saturating_sub(s.first_t_ns) as f64 * 1e-9 > 2.0 * self.settings.attitude_tau_s;
        if !self.fusion.filter.aligned()
            && settled
            && let Some(reading) = self.compass.reading
        {
            self.fusion.filter.align(AzimuthFix {
                azimuth_rad: reading.azimuth_rad,
                sigma_rad: reading.sigma_rad,
                t_ns: s.t_ns,
            });
            self.fusion.anchor_on_compass(reading.raw);
            self.refresh_frame_sigma();
            self.windows.history.forget();
            self.windows.current.gyro.reset();
        }
    }

    /// Ends the current step window: disturbance verdict, bias filter,
    /// online calibration, GNSS course, and the step (when one was
    /// detected), `turned_rad` into the current turn as of the window's end
    /// (a step given out late: the turn has gone on since).
    fn close_window(
        &mut self,
        t_ns: u64,
        step: Option<DetectedStep>,
        turned_rad: f64,
    ) -> Option<StepOutput> {
        let w = core::mem::take(&mut self.windows.current);
        let measured = self.window_compass(&w);
        let compass = measured.reading;
        let gyro_mean = w
            .gyro
            .mean()
            .unwrap_or_else(|| self.fusion.filter.azimuth());
        let pure_mean = w.pure.mean().unwrap_or(self.motion.pure_gyro_rad);
        let previous = self.windows.history.back(0);
        // The window's own step and turn: a step handed out late was
        // taken before the turn went on.
        let on_the_spot =
            self.standstill.still() || self.on_spot(step.map(|s| s.peak_mps2), turned_rad);
        let judged = self.judge_window(compass, pure_mean, previous, on_the_spot);
        let stride = self.stride(
            compass.map(|c| c.azimuth_rad),
            gyro_mean,
            pure_mean,
            previous,
        );
        self.predict_bias(t_ns, &w, previous);
        self.on_disturbed_window(t_ns, judged.was_disturbed);
        self.realign_on_new_calibration(t_ns, compass, gyro_mean);
        let gyro_mean = self.window_gyro_after_restart(gyro_mean);
        // Over a stride, where the hip's sway cancels.
        let stride_turn = self.windows.history.back(1).map_or(f64::INFINITY, |r| {
            crate::angles::wrap_pi(pure_mean - r.pure_rad)
        });
        match compass {
            Some(reading) if !self.gate.disturbed => {
                self.course.last_update_from_gnss = false;
                if self.fusing() {
                    self.fuse_compass(t_ns, reading, stride, gyro_mean, judged.verdict.rms_ut);
                }
                self.learn_misalignment(
                    t_ns,
                    stride.map_or(reading.azimuth_rad, |s| s.compass_rad),
                    &reading,
                    stride_turn,
                );
            }
            _ if self.fusing() => self.fuse_course(t_ns, stride.map_or(gyro_mean, |s| s.gyro_rad)),
            _ => {}
        }
        self.calibrate_on_course(t_ns, pure_mean, stride_turn);
        if let Some(reading) = compass {
            self.learn_calibration(WindowField {
                t_ns,
                raw: reading.raw,
                gyro_rad: pure_mean,
                vertical_ut: measured.vertical_ut,
                bias_sigma_radps: self.fusion.filter.sigma_bias(),
                gyro_scale_sigma: self.settings.bias.gyro_scale_pct / 100.0,
                disturbed: self.gate.disturbed,
            });
        }
        self.refresh_calibration_status();
        self.refresh_frame_sigma();
        let compass_rad = compass.map(|c| c.azimuth_rad);
        self.straight_line_initialisation(&w, compass_rad);
        self.windows.history.push(StepRecord {
            t_ns,
            compass_rad,
            pure_rad: pure_mean,
            filter: self.fusion.filter,
            anchors: self.fusion.anchors,
            raw_integral_rad: self.motion.raw_integral_rad,
            seconds_s: self.motion.seconds_s,
            samples: self.motion.samples,
        });
        let detected = step?;
        self.walking_peak.on_step(detected.peak_mps2, turned_rad);
        let sw = StepWindow {
            window: &w,
            attitude: measured.attitude,
            compass,
            gyro_mean,
            stride,
        };
        Some(self.step_output(t_ns, detected, &sw, turned_rad))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::ImuInput;

    #[test]
    fn invalid_sample_holds_the_last_heading_and_says_so() {
        let mut est = HeadingEstimator::new(HeadingSettings::default()).unwrap();
        let good = ImuInput::valid(0, [0.0, 0.0, -9.81], [0.0; 3], [20.0, 0.0, 40.0]);
        let first = est.update(&good).heading;
        let bad = ImuInput {
            t_ns: 10_000_000,
            acc_mps2: [f64::NAN; 3],
            gyro_radps: [f64::INFINITY; 3],
            mag_ut: [0.0; 3],
            ..good
        };
        let held = est.update(&bad).heading;
        assert!(held.flags.input_invalid);
        assert_eq!(held.azimuth_rad, first.azimuth_rad);
        assert_eq!(est.stats().invalid_samples, 1);
    }

    #[test]
    fn a_zero_field_or_backwards_time_never_panics() {
        let mut est = HeadingEstimator::new(HeadingSettings::default()).unwrap();
        for k in 0..300u64 {
            let t = if k == 150 { 0 } else { k * 10_000_000 };
            let mag = if k % 7 == 0 {
                [0.0; 3]
            } else {
                [20.0, 1.0, 40.0]
            };
            let s = est.update(&ImuInput::valid(t, [0.1, 0.0, -9.8], [0.0, 0.0, 0.01], mag));
            assert!(s.heading.azimuth_rad.is_finite());
        }
        assert!(est.stats().invalid_samples >= 40);
    }
}
