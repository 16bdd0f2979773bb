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

use crate::angles::{CircularMean, wrap_pi, wrap_two_pi};
use crate::attitude::{Attitude, GravityTracker, YawIntegrator};
use crate::bias::{AzimuthFix, BiasFilter, Considered, initial_bias};
use crate::calibration::{CalibrationFit, fit_horizontal_with};
use crate::compass::{Horizontal, HorizontalCalibration, azimuth_sigma, tilt_compensate, vertical};
use crate::disturbance::{DisturbanceDetector, Verdict};
use crate::hard_iron::OnlineHardIron;
use crate::standstill::StandstillDetector;
use crate::steps::{DetectedStep, StepDetector};
use crate::turn::{TurnTracker, WalkingPeak};
use crate::{
    AzimuthSource, CourseInput, Flags, HeadingSettings, HeadingState, HeadingUpdate, ImuInput,
    Mode, SettingsError, StepOutput, redundancy_pct,
};
use nalgebra::Vector3;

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
    /// Online hard-iron corrections.
    pub hard_iron_corrections: u64,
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

/// What one step window (a step, or a second without steps) looked like.
#[derive(Debug, Clone, Copy)]
struct StepRecord {
    t_ns: u64,
    /// Compass azimuth from the window's mean field and attitude, true north.
    compass: Option<f64>,
    /// Mean of the gyro integrated without updates (ψ): differences of it
    /// are rotations, free of the filter's update jumps.
    pure: f64,
    /// The bias filter at the end of the window, and the raw yaw integral,
    /// time and samples so far: a disturbance found later restarts the
    /// bridge from here.
    filter: BiasFilter,
    raw_integral: f64,
    seconds: f64,
    samples: u64,
}

/// Sums over the current step window.
#[derive(Debug, Clone, Copy, Default)]
struct Window {
    start_ns: u64,
    samples: u32,
    /// Sum of the tracked direction of gravity, and its samples.
    down_sum: Vector3<f64>,
    down_samples: u32,
    b_sum: Vector3<f64>,
    b_samples: u32,
    gyro: CircularMean,
    pure: CircularMean,
    fused: CircularMean,
    /// The compass of every sample (true north) and the sum of its sigmas.
    compass: CircularMean,
    compass_sigma_sum: f64,
    raw_yaw_integral: f64,
    seconds: f64,
}

impl Window {
    /// Adds a later window to this one.
    fn merge(&mut self, later: &Window) {
        if self.samples == 0 {
            self.start_ns = later.start_ns;
        }
        self.samples += later.samples;
        self.down_sum += later.down_sum;
        self.down_samples += later.down_samples;
        self.b_sum += later.b_sum;
        self.b_samples += later.b_samples;
        self.gyro.merge(&later.gyro);
        self.pure.merge(&later.pure);
        self.fused.merge(&later.fused);
        self.compass.merge(&later.compass);
        self.compass_sigma_sum += later.compass_sigma_sum;
        self.raw_yaw_integral += later.raw_yaw_integral;
        self.seconds += later.seconds;
    }
}

/// Places for the windows of held peaks: a bout's opening completes with
/// three at once, a fourth is margin (beyond, the oldest two are merged:
/// nothing is lost).
const HELD_WINDOWS: usize = 4;

/// Longest a peak's window is held, ns. An opening's first peak waits for
/// its third at most two of the longest step intervals of a bout and a
/// refractory interval (4.35 s by default); a step released after this
/// still comes out, with the window it is given out in.
const HELD_LONGEST_NS: u64 = 10_000_000_000;

/// The windows of confirmed peaks not yet given out as steps, oldest first,
/// each with the time of the peak that ended it, ns.
#[derive(Debug, Clone, Copy, Default)]
struct HeldWindows {
    /// (peak time ns, window, angle turned at its end rad).
    windows: [Option<(u64, Window, f64)>; HELD_WINDOWS],
}

impl HeldWindows {
    fn push(&mut self, peak_ns: u64, window: Window, turned_rad: f64) {
        if self.windows.iter().all(Option::is_some) {
            let [first, second, ..] = &mut self.windows;
            if let (Some((_, older, _)), Some((_, newer, _))) = (first.take(), second.as_mut()) {
                let mut merged = older;
                merged.merge(newer);
                *newer = merged;
            }
            self.windows.rotate_left(1);
        }
        if let Some(slot) = self.windows.iter_mut().find(|w| w.is_none()) {
            *slot = Some((peak_ns, window, turned_rad));
        }
    }

    /// The held windows of peaks up to `peak_ns`, merged, with the angle
    /// turned at the end of the last; None if none.
    fn take_until(&mut self, peak_ns: u64) -> Option<(Window, f64)> {
        let mut merged: Option<(Window, f64)> = None;
        while let Some(Some((t, _, _))) = self.windows.first()
            && *t <= peak_ns
        {
            let (_, window, turned_rad) = self.windows.first_mut()?.take()?;
            self.windows.rotate_left(1);
            match &mut merged {
                Some((m, turned)) => {
                    m.merge(&window);
                    *turned = turned_rad;
                }
                None => merged = Some((window, turned_rad)),
            }
        }
        merged
    }

    /// Lets go of the windows of peaks up to `peak_ns` that were no steps:
    /// merged into the oldest window still held, or returned (merged) when
    /// none is, for the window that follows them.
    fn release_until(&mut self, peak_ns: u64) -> Option<Window> {
        let (mut rejected, _) = self.take_until(peak_ns)?;
        match self.windows.first_mut() {
            Some(Some((_, next, _))) => {
                rejected.merge(next);
                *next = rejected;
                None
            }
            _ => Some(rejected),
        }
    }

    fn is_empty(&self) -> bool {
        self.windows.iter().all(Option::is_none)
    }
}

const HISTORY: usize = 8;

/// Windows in a row a compass must agree with the bridged gyro to requalify.
const REQUALIFY_WINDOWS: u32 = 3;

/// Least sigma of a bias measured at rest, °/s.
const REST_BIAS_FLOOR_DPS: f64 = 0.02;

/// Clean compass windows refused in a row.
const REALIGN_AFTER_REFUSALS: u32 = 10;

/// Consecutive refused fixes of a steady field: their innovations.
#[derive(Debug, Clone, Copy, Default)]
struct Refused {
    count: u32,
    first: f64,
    low: f64,
    high: f64,
    sum: f64,
    sigma_sum: f64,
}

impl Refused {
    /// Adds one refusal (innovations relative to the first, so they do not
    /// wrap); true once enough of them agree within what the compass's own
    /// sigma explains (3σ on average).
    fn add(&mut self, innovation_rad: f64, sigma_rad: f64) -> bool {
        if self.count == 0 {
            self.first = innovation_rad;
        }
        let d = wrap_pi(innovation_rad - self.first);
        if self.count == 0 {
            (self.low, self.high) = (d, d);
        }
        self.count += 1;
        self.low = self.low.min(d);
        self.high = self.high.max(d);
        self.sum += d;
        self.sigma_sum += sigma_rad;
        let agree = 3.0 * self.sigma_sum / f64::from(self.count);
        if self.spread() > agree.max(6f64.to_radians()) {
            // Not one steady disagreement: start over from this one.
            *self = Refused::default();
            self.add(innovation_rad, sigma_rad);
            return false;
        }
        self.count >= REALIGN_AFTER_REFUSALS
    }

    fn spread(&self) -> f64 {
        self.high - self.low
    }

    fn mean(&self) -> f64 {
        wrap_pi(self.first + self.sum / f64::from(self.count.max(1)))
    }
}

/// Stride-mean azimuths at a step.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Stride {
    compass: f64,
    gyro: f64,
}

/// GNSS course minus the unit's compass azimuth, averaged on straight walking.
#[derive(Debug, Clone, Copy, Default)]
struct Misalignment {
    n: u32,
    mean: f64,
    m2: f64,
}

impl Misalignment {
    fn add(&mut self, x: f64) {
        self.n += 1;
        let d = x - self.mean;
        self.mean += d / f64::from(self.n);
        self.m2 += d * (x - self.mean);
    }

    /// The estimate once it is both well sampled and significant.
    fn applied(&self, min_samples: u32) -> f64 {
        if self.n < min_samples.max(2) {
            return 0.0;
        }
        let n = f64::from(self.n);
        let standard_error = (self.m2 / (n - 1.0)).max(0.0).sqrt() / n.sqrt();
        if self.mean.abs() > 2.0 * standard_error {
            self.mean
        } else {
            0.0
        }
    }
}

/// The per-sample heading pipeline.
#[derive(Debug, Clone)]
pub struct HeadingEstimator {
    settings: HeadingSettings,
    first_t_ns: Option<u64>,
    last_t_ns: Option<u64>,
    last_yaw_rate: f64,
    /// Direction of gravity for the vertical specific force (steps, rest).
    gravity: GravityTracker,
    /// Direction of gravity for pitch and roll (`gravity_tau_s`, `gravity_swing_tau_s`).
    attitude_gravity: GravityTracker,
    attitude: Attitude,
    /// The azimuth's change from the gyroscope (the whole orientation).
    yaw: YawIntegrator,
    calibration: HorizontalCalibration,
    calibrated: bool,
    last_fit: Option<CalibrationFit>,
    online: OnlineHardIron,
    steps: StepDetector,
    turn: TurnTracker,
    standstill: StandstillDetector,
    filter: BiasFilter,
    disturbance: DisturbanceDetector,
    disturbed: bool,
    window: Window,
    history: [Option<StepRecord>; HISTORY],
    history_head: usize,
    course: Option<CourseInput>,
    last_update_from_gnss: bool,
    last_bias_update_ns: Option<u64>,
    misalignment: Misalignment,
    raw_integral: f64,
    seconds: f64,
    samples_total: u64,
    restart_offset: f64,
    inclination: f64,
    pure_gyro: f64,
    /// Heel-strike peak of steps outside turns.
    walking_peak: WalkingPeak,
    /// The windows of confirmed peaks not yet given out as steps (a bout's
    /// opening), each with the time of the peak that ended it.
    held: HeldWindows,
    /// Share of recent windows judged disturbed (exponential, ~20 windows).
    disturbed_share: f64,
    /// Largest deflection of a steady field whose magnitude is off, rad (0: on).
    field_deflection_rad: f64,
    /// Horizontal intensity of the Earth's field here, µT, when known.
    expected_horizontal_ut: Option<f64>,
    /// After a disturbance the compass must requalify: this many windows in
    /// a row within the update threshold of the bridged gyro; since when.
    quarantine: Option<(u64, u32)>,
    realign: bool,
    refused: Refused,
    last_rest: Option<(u64, f64, f64)>,
    compass: Option<(f64, f64, Horizontal)>,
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
            first_t_ns: None,
            last_t_ns: None,
            last_yaw_rate: 0.0,
            gravity: GravityTracker::new(settings.attitude_tau_s),
            attitude_gravity: GravityTracker::with_swing(
                settings.gravity_tau_s,
                settings.gravity_swing_tau_s,
            ),
            attitude: Attitude::default(),
            yaw: YawIntegrator::new(settings.gravity_swing_tau_s),
            calibration: settings.calibration,
            calibrated: false,
            last_fit: None,
            online: OnlineHardIron::new(settings.online_hard_iron),
            steps: StepDetector::new(settings.steps),
            turn: TurnTracker::new(),
            standstill: StandstillDetector::new(settings.standstill),
            filter: BiasFilter::new(settings.bias),
            disturbance: DisturbanceDetector::new(settings.disturbance),
            disturbed: false,
            window: Window::default(),
            history: [None; HISTORY],
            history_head: 0,
            course: None,
            last_update_from_gnss: false,
            last_bias_update_ns: None,
            misalignment: Misalignment::default(),
            raw_integral: 0.0,
            seconds: 0.0,
            samples_total: 0,
            restart_offset: 0.0,
            inclination: 0.0,
            pure_gyro: 0.0,
            disturbed_share: 0.0,
            field_deflection_rad: 0.0,
            expected_horizontal_ut: None,
            walking_peak: WalkingPeak::default(),
            held: HeldWindows::default(),
            quarantine: None,
            realign: false,
            refused: Refused::default(),
            last_rest: None,
            compass: None,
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
        self.disturbance.set_expected_field(field_ut);
    }

    /// Sets the Earth's field expected here (World Magnetic Model): its
    /// magnitude (µT) for the disturbance test, and with its inclination
    /// (degrees, down positive) the horizontal intensity a deflection is
    /// judged by. Non-finite values leave the setting alone.
    pub fn set_expected_field(&mut self, field_ut: f64, inclination_deg: f64) {
        self.disturbance.set_expected_field(field_ut);
        if field_ut.is_finite() && field_ut > 0.0 && inclination_deg.abs() < 90.0 {
            self.expected_horizontal_ut = Some(field_ut * inclination_deg.to_radians().cos());
        }
    }

    /// The horizontal calibration in use.
    pub fn calibration(&self) -> HorizontalCalibration {
        self.calibration
    }

    /// What a restarted estimator should resume from: the gyro bias with
    /// its sigma once known, and the calibration when the run changed it
    /// (fitted from a turn or refined online).
    pub fn resume_state(&self) -> ResumeState {
        ResumeState {
            gyro_bias_radps: self
                .filter
                .bias_known()
                .then(|| (self.filter.bias(), self.filter.sigma_bias())),
            calibration: (self.calibration != self.settings.calibration)
                .then_some(self.calibration),
        }
    }

    /// Carries on from a predecessor's state (after a restart): its bias
    /// instead of waiting for a standstill, and its calibration.
    pub fn resume(&mut self, state: &ResumeState) {
        if let Some((bias, sigma)) = state.gyro_bias_radps {
            self.filter.initialise_bias(bias, sigma);
        }
        if let Some(calibration) = state.calibration
            && calibration.is_valid()
        {
            self.calibration = calibration;
            self.calibrated = true;
            self.disturbance.relearn_reference();
        }
    }

    /// The last accepted calibration fit of this run.
    pub fn last_fit(&self) -> Option<CalibrationFit> {
        self.last_fit
    }

    /// The bias filter (telemetry, tests).
    pub fn bias_filter(&self) -> &BiasFilter {
        &self.filter
    }

    /// The latest disturbance verdict.
    pub fn verdict(&self) -> Verdict {
        self.disturbance.verdict()
    }

    /// The misalignment of the unit against the walking direction estimated
    /// from GNSS course and applied, rad.
    pub fn misalignment_rad(&self) -> f64 {
        if self.settings.gnss.estimate_misalignment {
            self.misalignment
                .applied(self.settings.gnss.misalignment_min_samples)
        } else {
            0.0
        }
    }

    /// The attitude offsets of the profile applied to a raw attitude.
    fn with_offsets(&self, a: Attitude) -> Attitude {
        Attitude {
            pitch_rad: a.pitch_rad + self.settings.pitch_offset_deg.to_radians(),
            roll_rad: a.roll_rad + self.settings.roll_offset_deg.to_radians(),
        }
    }

    /// Compass from a field (iron-corrected) and an attitude: azimuth (true
    /// north), sigma and the raw horizontal components.
    fn compass_of(&self, b: &Vector3<f64>, attitude: &Attitude) -> Option<(f64, f64, Horizontal)> {
        let raw = tilt_compensate(b, attitude);
        let h = self.calibration.apply(raw);
        let horizontal = h.norm();
        if !(horizontal > 1.0) {
            return None;
        }
        let tan_incl = vertical(b, attitude).abs() / horizontal;
        let s = &self.settings;
        let sigma = azimuth_sigma(
            s.attitude_sigma_deg.to_radians(),
            s.attitude_sigma_deg.to_radians(),
            tan_incl,
            h.azimuth(),
            s.mag_noise_ut / horizontal,
        )
        .hypot(s.compass_residual_deg.to_radians());
        Some((
            wrap_two_pi(h.azimuth() + s.declination_deg.to_radians()),
            sigma,
            raw,
        ))
    }

    fn field_norm(&self, b: &Vector3<f64>, raw: Horizontal) -> f64 {
        let h = self.calibration.apply(raw);
        (h.norm().powi(2) + vertical(b, &self.attitude).powi(2)).sqrt()
    }

    /// A GNSS course over ground (used at the next steps).
    pub fn on_course(&mut self, course: CourseInput) {
        let g = &self.settings.gnss;
        if g.enabled && course.course_rad.is_finite() && course.speed_mps >= g.min_speed_mps {
            self.course = Some(course);
        }
    }

    fn course_sigma(&self, course: &CourseInput) -> f64 {
        let g = &self.settings.gnss;
        (g.speed_sigma_mps / course.speed_mps.max(0.1)).max(g.min_course_sigma_deg.to_radians())
    }

    fn recent_course(&self, t_ns: u64, within_s: f64) -> Option<CourseInput> {
        self.course
            .filter(|c| t_ns.abs_diff(c.t_ns) as f64 * 1e-9 <= within_s)
    }

    fn since_bias_update_s(&self, t_ns: u64) -> f64 {
        self.last_bias_update_ns
            .map_or(f64::INFINITY, |u| t_ns.saturating_sub(u) as f64 * 1e-9)
    }

    /// Processes one sample.
    pub fn update(&mut self, imu: &ImuInput) -> HeadingUpdate {
        self.stats.samples += 1;
        let f = Vector3::from(imu.acc_mps2);
        let g = Vector3::from(imu.gyro_radps);
        let b_meas = Vector3::from(imu.mag_ut);
        let acc_ok = imu.acc_valid && f.iter().all(|v| v.is_finite()) && f.norm() > 1.0;
        let gyro_ok = imu.gyro_valid && g.iter().all(|v| v.is_finite());
        let mag_ok = imu.mag_valid && b_meas.iter().all(|v| v.is_finite()) && b_meas.norm() > 1.0;
        let invalid = !(acc_ok && gyro_ok && mag_ok);
        if invalid {
            self.stats.invalid_samples += 1;
        }
        let (dt_s, gap) = match self.last_t_ns {
            Some(last) if imu.t_ns > last => {
                let dt = (imu.t_ns - last) as f64 * 1e-9;
                (dt.min(0.2), imu.after_gap || dt > 0.2)
            }
            Some(_) => {
                // Not after the previous sample: nothing to integrate.
                let mut held = self.last;
                held.flags.input_invalid = true;
                self.stats.invalid_samples += 1;
                return HeadingUpdate {
                    heading: held,
                    step: None,
                };
            }
            None => (0.01, false),
        };
        if gap {
            self.stats.gaps += 1;
        }
        if !acc_ok && !gyro_ok && !mag_ok {
            let mut held = self.last;
            held.flags.input_invalid = true;
            return HeadingUpdate {
                heading: held,
                step: None,
            };
        }
        self.last_t_ns = Some(imu.t_ns);
        let t0 = *self.first_t_ns.get_or_insert(imu.t_ns);

        // Attitude and the vertical specific force: the filtered direction
        // of gravity, turned with the gyroscope between samples.
        let mut up_accel = 0.0;
        let step_down = self
            .gravity
            .update(acc_ok.then_some(&f), gyro_ok.then_some(&g), dt_s);
        let down = self
            .attitude_gravity
            .update(acc_ok.then_some(&f), gyro_ok.then_some(&g), dt_s);
        let attitude = if acc_ok
            && let Some(down) = down
            && let Some(a) = Attitude::from_down(&down)
        {
            self.attitude = self.with_offsets(a);
            Some(self.attitude)
        } else {
            None
        };
        if acc_ok && let Some(step_down) = step_down {
            let gravity = self.gravity.filtered().map_or(0.0, |v| v.norm());
            up_accel = -f.dot(&step_down) - gravity;
        }

        // Gyro: raw yaw rate, standstill bias (3.5), propagation. Over a gap
        // the last rate stands in for the missing samples.
        let yaw_rate = if gyro_ok {
            self.yaw
                .update(&g, attitude.as_ref(), dt_s)
                .map_or_else(|| self.attitude.yaw_rate(&g), |turned| turned / dt_s)
        } else {
            self.filter.bias()
        };
        if gyro_ok
            && acc_ok
            && let Some(rest) =
                self.standstill
                    .update(imu.t_ns, imu.gyro_radps, up_accel, yaw_rate, dt_s)
        {
            let (b, sigma) = initial_bias(
                rest.mean_rate_radps,
                rest.samples,
                self.settings.bias.gyro_noise_dps.to_radians(),
            );
            // Standing is never perfectly still: a floor for what
            // residual sway and settling leave in the mean, and what the
            // rest's own slow wander says (batch means).
            let sigma = sigma
                .max(rest.batch_sigma_radps)
                .max(REST_BIAS_FLOOR_DPS.to_radians());
            self.filter.observe_bias(b, sigma);
            self.last_rest = Some((imu.t_ns, b, sigma));
            self.last_bias_update_ns = Some(imu.t_ns);
            self.stats.bias_initialisations += 1;
        }
        let integrated_rate = if gap {
            0.5 * (yaw_rate + self.last_yaw_rate)
        } else {
            yaw_rate
        };
        self.filter.propagate(integrated_rate, dt_s);
        self.raw_integral += integrated_rate * dt_s;
        self.pure_gyro =
            wrap_two_pi(self.pure_gyro + (integrated_rate - self.filter.bias()) * dt_s);
        self.seconds += dt_s;
        self.samples_total += 1;
        self.last_yaw_rate = yaw_rate;

        // Compass.
        let b = self.settings.iron.apply(&b_meas);
        self.compass = if mag_ok {
            self.compass_of(&b, &self.attitude)
        } else {
            None
        };
        let mut field_norm = self.last.field_norm_ut;
        if let Some((_, _, raw)) = self.compass {
            let h = self.calibration.apply(raw).norm();
            self.inclination = vertical(&b, &self.attitude).atan2(h);
            if self.turn.update(
                yaw_rate,
                dt_s,
                raw,
                self.settings.turn_rate_dps.to_radians(),
            ) {
                self.finish_turn();
            }
            field_norm = self.field_norm(&b, raw);
            self.disturbance.on_sample(field_norm);
        }
        // Align the gyro azimuth once the attitude filter has settled.
        let settled =
            imu.t_ns.saturating_sub(t0) as f64 * 1e-9 > 2.0 * self.settings.attitude_tau_s;
        if !self.filter.aligned()
            && settled
            && let Some((azimuth, sigma, _)) = self.compass
        {
            self.filter.align(AzimuthFix {
                azimuth_rad: azimuth,
                sigma_rad: sigma,
                t_ns: imu.t_ns,
            });
            // Windows before the alignment carry no gyro azimuth.
            self.history = [None; HISTORY];
            self.window.gyro.reset();
        }

        // The step window.
        let w = &mut self.window;
        if w.samples == 0 {
            w.start_ns = imu.t_ns;
        }
        w.samples += 1;
        if acc_ok && let Some(d) = down {
            w.down_sum += d;
            w.down_samples += 1;
        }
        if mag_ok {
            w.b_sum += b;
            w.b_samples += 1;
        }
        w.gyro.add(self.filter.azimuth());
        if let Some((c, sigma, _)) = self.compass {
            w.compass.add(c);
            w.compass_sigma_sum += sigma;
        }
        w.pure.add(self.pure_gyro);
        w.raw_yaw_integral += yaw_rate * dt_s;
        w.seconds += dt_s;

        let (azimuth, sigma, mode) = self.fused();
        // Beyond π the azimuth is simply unknown.
        let sigma = sigma.min(core::f64::consts::PI);
        self.window.fused.add(azimuth);

        let step = if acc_ok {
            self.steps.update(imu.t_ns, up_accel, dt_s)
        } else {
            None
        };
        // A second without steps (standing, turning) closes a window too, so
        // that the disturbance test and the bias updates go on.
        let window_s = imu.t_ns.saturating_sub(self.window.start_ns) as f64 * 1e-9;
        let step_output = self.on_detector(imu.t_ns, step, window_s);

        let verdict = self.disturbance.verdict();
        let since_update = self.since_bias_update_s(imu.t_ns);
        let (compass_azimuth, compass_sigma) = self.compass.map_or(
            (self.last.compass_azimuth_rad, self.last.compass_sigma_rad),
            |(a, s, _)| (a, s),
        );
        let heading = HeadingState {
            azimuth_rad: azimuth,
            sigma_azimuth_rad: sigma,
            compass_azimuth_rad: compass_azimuth,
            compass_sigma_rad: compass_sigma,
            gyro_azimuth_rad: self.filter.azimuth(),
            gyro_sigma_rad: self.filter.sigma_azimuth(),
            gyro_bias_radps: self.filter.bias(),
            gyro_bias_sigma_radps: self.filter.sigma_bias(),
            pitch_rad: self.attitude.pitch_rad,
            roll_rad: self.attitude.roll_rad,
            field_norm_ut: field_norm,
            field_rms_ut: verdict.rms_ut,
            inclination_rad: self.inclination,
            since_bias_update_s: since_update,
            redundancy_pct: self.redundancy(imu.t_ns),
            steps_complete_ns: self.steps.complete_before_ns().saturating_sub(1),
            mode,
            flags: self.flags(invalid || gap),
        };
        self.last = heading;
        HeadingUpdate {
            heading,
            step: step_output,
        }
    }

    fn flags(&self, input_invalid: bool) -> Flags {
        Flags {
            // A compass in use with a magnitude off is still disturbed.
            disturbed: self.disturbed || self.field_deflection_rad > 0.0,
            standstill: self.standstill.still(),
            turning_on_spot: self.on_spot(None, self.turn.angle_rad()),
            pivot: false,
            calibrated: self.calibrated,
            input_invalid,
        }
    }

    /// Largest compass error of a disturbance below the detection
    /// thresholds: atan(threshold / horizontal field), rad.
    fn missed_disturbance_rad(&self, raw: Horizontal) -> f64 {
        let d = &self.settings.disturbance;
        (d.rms_threshold_ut.max(d.norm_threshold_ut) / self.calibration.apply(raw).norm().max(1.0))
            .atan()
    }

    /// Turning on the spot, `turned_rad` into the current turn: a long turn
    /// (beyond `turn_on_spot_deg`) and, for a step, a step as on the spot
    /// would be.
    fn on_spot(&self, step_peak_mps2: Option<f64>, turned_rad: f64) -> bool {
        let long_turn = turned_rad.abs() > self.settings.turn_on_spot_deg.to_radians();
        long_turn && step_peak_mps2.is_none_or(|peak| self.pivot_step(peak, turned_rad))
    }

    /// A step in a turn whose acceleration peak is well below the walking
    /// one (any, before the walking one is known): on the spot, if the
    /// turn goes on long enough.
    fn pivot_step(&self, peak_mps2: f64, turned_rad: f64) -> bool {
        // In a turn (or less than a second after it).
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
        redundancy_pct(
            self.disturbed || self.field_deflection_rad > 0.0,
            recent,
            gnss,
        )
    }

    /// The fused azimuth of the current sample, its sigma and mode.
    fn fused(&self) -> (f64, f64, Mode) {
        let compass = self.compass.map(|(a, s, _)| (a, s));
        let gyro = (self.filter.azimuth(), self.filter.sigma_azimuth());
        match self.settings.azimuth_source {
            AzimuthSource::Compass => match compass {
                Some((a, s)) => (a, s, Mode::Compass),
                None => (
                    self.last.azimuth_rad,
                    self.last.sigma_azimuth_rad,
                    Mode::Compass,
                ),
            },
            AzimuthSource::Gyro if self.filter.aligned() => (gyro.0, gyro.1, Mode::GyroBridge),
            // The bias filter's azimuth: the gyroscope's short-term shape,
            // kept on the compass by the updates while the field is stable.
            AzimuthSource::Fused if self.filter.aligned() => (gyro.0, gyro.1, self.fused_mode()),
            _ => match compass {
                Some((a, _)) => (a, core::f64::consts::PI, Mode::Initialising),
                None => (
                    self.last.azimuth_rad,
                    core::f64::consts::PI,
                    Mode::Initialising,
                ),
            },
        }
    }

    fn fused_mode(&self) -> Mode {
        match (self.disturbed, self.last_update_from_gnss) {
            (false, _) => Mode::Compass,
            (true, true) => Mode::Gnss,
            (true, false) => Mode::GyroBridge,
        }
    }

    fn finish_turn(&mut self) {
        let full_turn = self.turn.angle_rad().abs() >= 330f64.to_radians();
        if self.settings.auto_calibration
            && full_turn
            && let Ok(fit) = fit_horizontal_with(
                self.turn.points(),
                self.settings.calibration_max_residual,
                self.settings.calibration_model,
            )
        {
            self.calibration = fit.calibration;
            self.calibrated = true;
            self.last_fit = Some(fit);
            self.stats.calibrations += 1;
            self.online.reset();
            self.disturbance.relearn_reference();
            // The compass changed: whatever the filter learnt from the
            // uncalibrated one goes, its azimuth comes back at the next fix,
            // and windows measured with the old compass are forgotten.
            self.realign = true;
            self.history = [None; HISTORY];
        }
        self.turn.reset();
    }

    fn history_back(&self, k: usize) -> Option<StepRecord> {
        let index = (self.history_head + HISTORY - 1 - k % HISTORY) % HISTORY;
        self.history.get(index).copied().flatten()
    }

    fn push_history(&mut self, record: StepRecord) {
        if let Some(slot) = self.history.get_mut(self.history_head) {
            *slot = Some(record);
        }
        self.history_head = (self.history_head + 1) % HISTORY;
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
        let w = self.window;
        self.window = Window::default();
        let n = f64::from(w.down_samples.max(1));
        let step_attitude = Attitude::from_down(&(w.down_sum / n))
            .map(|a| self.with_offsets(a))
            .unwrap_or(self.attitude);
        let b_mean = w.b_sum / f64::from(w.b_samples.max(1));
        // The window's compass is the mean of the samples' compasses: each
        // with the attitude of its own sample, so a unit that turns within
        // a step (a hand, a pocket) gives the mean azimuth the gyro's mean
        // is compared with. The mean field's horizontal components stay for
        // the calibrations.
        let compass = if w.b_samples > 0 {
            self.compass_of(&b_mean, &step_attitude)
                .map(|(c, sigma, raw)| {
                    let n = f64::from(w.compass.count().max(1));
                    match w.compass.mean() {
                        Some(mean) => (mean, w.compass_sigma_sum / n, raw),
                        None => (c, sigma, raw),
                    }
                })
        } else {
            None
        };
        let gyro_mean = w.gyro.mean().unwrap_or_else(|| self.filter.azimuth());
        let pure_mean = w.pure.mean().unwrap_or(self.pure_gyro);
        let previous = self.history_back(0);
        let (dc, dg) = match (previous, compass) {
            (Some(p), Some((c, _, _))) => (
                p.compass.map_or(0.0, |pc| wrap_pi(c - pc)),
                wrap_pi(pure_mean - p.pure),
            ),
            _ => (0.0, 0.0),
        };
        let verdict = self.disturbance.on_step(dc, dg);
        self.disturbed_share =
            0.95 * self.disturbed_share + if verdict.disturbed { 0.05 } else { 0.0 };
        // Hip sway alternates left and right: the azimuth of walk and the
        // bias innovation are taken over a stride (this window and the
        // previous one), where it cancels.
        let stride = self.stride(compass.map(|c| c.0), gyro_mean, pure_mean, previous);
        let was_disturbed = self.disturbed;
        // A field that is steady (RMS) and turns with the gyroscope (rate)
        // but whose magnitude is not the Earth's — most buildings — is a
        // compass with an unknown deflection, not no compass: it stays in
        // use with that deflection in its sigma. A disturbance that changes
        // the horizontal intensity H by d is at least d strong in the
        // horizontal plane, where it turns the field by asin(d/H); the
        // vertical part of a disturbance (steel floors shield mostly that)
        // does not turn the compass. Held out for good, the gyro would have
        // to bridge a whole walk.
        let magnitude_only = verdict.by_norm && !verdict.by_rms && !verdict.by_rate;
        self.field_deflection_rad = match compass {
            Some((_, _, raw)) if verdict.by_norm => {
                let h = self.calibration.apply(raw).norm().max(1.0);
                let deviation = self
                    .expected_horizontal_ut
                    .map_or(verdict.norm_deviation_ut, |expected| (h - expected).abs());
                // At least the compass's residual: the test did fire.
                (deviation / h)
                    .min(1.0)
                    .asin()
                    .max(self.settings.compass_residual_deg.to_radians())
            }
            _ => 0.0,
        };
        // What the fixes share from one to the next is the compass deviation
        // the Kalman filter carries (correlated, so that it is not read as a
        // bias), not noise of each fix: the calibration residual, what the
        // detection missed (likelier in a mostly disturbed stretch), and a
        // steady field's deflection, a bound (up to asin(d/H)) within which
        // any angle is as likely, so its sigma is bound/√3.
        let residual = self.settings.compass_residual_deg.to_radians();
        let missed = compass.map_or(0.0, |(_, _, raw)| self.missed_disturbance_rad(raw));
        self.filter.set_systematic_sigma(
            residual
                .hypot(self.disturbed_share * missed)
                .hypot(self.field_deflection_rad / 3f64.sqrt()),
        );
        self.disturbed = (verdict.disturbed && !magnitude_only) || compass.is_none();
        if self.disturbed {
            self.stats.disturbed_windows += 1;
        }
        let duration = previous.map_or(w.seconds, |p| t_ns.saturating_sub(p.t_ns) as f64 * 1e-9);
        let fusing = self.settings.azimuth_source == AzimuthSource::Fused;
        if self.settings.azimuth_source != AzimuthSource::Compass {
            self.filter.predict_step(duration);
        }

        if fusing && self.filter.aligned() && self.disturbed {
            if !was_disturbed {
                self.restart_bridge();
            }
            // Also a walk that starts disturbed (aligned on a disturbed
            // compass) has a compass to requalify.
            if self.quarantine.is_none() {
                self.quarantine = Some((t_ns, 0));
            }
        }
        if let Some((c, sigma, _)) = compass
            && !self.disturbed
            && self.realign
            && fusing
        {
            // This window's compass only: the previous one used the old calibration.
            self.realign = false;
            let fix = AzimuthFix {
                azimuth_rad: c,
                sigma_rad: sigma,
                t_ns,
            };
            let shift = wrap_pi(c - gyro_mean);
            self.filter.align(AzimuthFix {
                azimuth_rad: wrap_two_pi(self.filter.azimuth() + shift),
                ..fix
            });
            self.restart_offset += shift;
        }
        let gyro_mean = if fusing {
            self.window_gyro_after_restart(gyro_mean)
        } else {
            gyro_mean
        };
        if let Some((c, sigma, raw)) = compass
            && !self.disturbed
        {
            self.last_update_from_gnss = false;
            if fusing {
                let (c_stride, g_stride) = stride.map_or((c, gyro_mean), |s| (s.compass, s.gyro));
                // A clean window amid disturbed ones is less trustworthy
                // than one in a clean stretch: what the detection missed
                // is likelier there, and a field off by less than the
                // thresholds deflects the compass by up to
                // atan(threshold / horizontal field).
                // A field whose magnitude wanders by `rms` below the
                // threshold may turn by as much: atan(rms / H) joins the
                // compass's sigma (the fixes of a hand-held unit in a
                // building are not the clean ones of a belt outdoors).
                let wander = (verdict.rms_ut / self.calibration.apply(raw).norm().max(1.0)).atan();
                let fix = AzimuthFix {
                    azimuth_rad: c_stride,
                    // The residual and the deflection are in the filter's deviation.
                    sigma_rad: white_sigma(sigma, self.settings.compass_residual_deg.to_radians())
                        .hypot(wander),
                    t_ns,
                };
                // The field is stable again, but it may be stably wrong (the
                // paper resumes the compass here): until it agrees with the
                // bridged gyro within the update threshold for a few windows,
                // or the bridge is as long as a gyro can be trusted, the
                // statistical gate does not apply. The agreement asked for
                // is the threshold, or what the bridged gyro itself may be
                // off by (2σ) when that is more: a hand-held unit's gyro
                // bridging a turn with a bias still uncertain cannot agree
                // within the threshold with the right compass either.
                let threshold = self
                    .settings
                    .bias
                    .kalman_update_threshold_deg
                    .to_radians()
                    .max(2.0 * self.filter.sigma_azimuth());
                let quarantined = self.quarantine.filter(|(since, _)| {
                    t_ns.saturating_sub(*since) as f64 * 1e-9 < self.settings.max_bridge_s
                });
                // A requalifying compass corrects the azimuth only: a bias
                // learned from a fix that may still be disturbed, over the
                // long baseline of a bridge, would carry its error into
                // every bridge after it.
                let kalman = self.settings.bias.method == crate::BiasMethod::Kalman;
                let considered = if self.standstill.still() {
                    self.filter.consider_at_rest(fix, g_stride)
                } else if quarantined.is_some() && kalman {
                    let innovation = wrap_pi(c_stride - g_stride - self.filter.deviation());
                    if innovation.abs() > threshold {
                        self.filter.consider_gated(fix, g_stride, Some(threshold))
                    } else {
                        self.filter.consider_at_rest(fix, g_stride)
                    }
                } else {
                    self.filter
                        .consider_gated(fix, g_stride, quarantined.map(|_| threshold))
                };
                self.quarantine = match (quarantined, considered) {
                    (None, _) => None,
                    (Some((since, n)), Considered::Updated(_)) if n + 1 >= REQUALIFY_WINDOWS => {
                        let _ = since;
                        None
                    }
                    (Some((since, n)), Considered::Updated(_)) => Some((since, n + 1)),
                    (Some((since, _)), _) => Some((since, 0)),
                };
                match considered {
                    Considered::Updated(_) => {
                        self.last_bias_update_ns = Some(t_ns);
                        self.stats.compass_updates += 1;
                        self.refused = Refused::default();
                    }
                    Considered::Rejected { innovation_rad } => {
                        self.stats.rejected_fixes += 1;
                        // Only a disagreement the bridged gyro's own
                        // uncertainty can explain (3σ): a gyro known to a
                        // few degrees is right against a field that is
                        // steadily, but wrongly, deflected.
                        let due = self.refused.add(innovation_rad, fix.sigma_rad);
                        if due && self.refused.mean().abs() <= 3.0 * self.filter.sigma_azimuth() {
                            // A steady field the gates kept refusing, window
                            // after window, with one and the same innovation:
                            // the gyro azimuth is what is off (aligned during
                            // a disturbance, or bridged too long), not the
                            // compass. It is set back on the compass; the
                            // bias stays.
                            let sigma = fix.sigma_rad.hypot(self.refused.spread());
                            self.filter.align(AzimuthFix {
                                azimuth_rad: wrap_two_pi(
                                    self.filter.azimuth()
                                        + self.filter.deviation()
                                        + self.refused.mean(),
                                ),
                                sigma_rad: sigma,
                                t_ns,
                            });
                            self.quarantine = None;
                            self.refused = Refused::default();
                            self.last_bias_update_ns = Some(t_ns);
                            self.stats.realignments += 1;
                        }
                    }
                    Considered::NotDue => {}
                }
            }
            // A static calibration beats the online circle fit (walking
            // tilts and soft iron bias it); the online fit is for a unit
            // without one.
            let uncalibrated =
                !self.calibrated && self.settings.calibration == HorizontalCalibration::IDENTITY;
            if uncalibrated && let Some(refined) = self.online.on_step(raw, &self.calibration) {
                self.calibration = refined;
                self.stats.hard_iron_corrections += 1;
            }
            if let Some(course) = self.recent_course(t_ns, 1.0)
                && dg.abs() < 2f64.to_radians()
            {
                self.misalignment.add(wrap_pi(c - course.course_rad));
            }
        } else if fusing
            && self.filter.method() == crate::BiasMethod::Kalman
            && let Some(course) = self.recent_course(t_ns, 1.0)
        {
            // Only the Kalman filter weighs a fix: the other methods take it
            // as truth, and a course at walking speed is too noisy for that.
            // The compass is disturbed: the GNSS course keeps the gyro honest.
            let sigma = self.course_sigma(&course);
            let fix = AzimuthFix {
                azimuth_rad: wrap_two_pi(course.course_rad + self.misalignment_rad()),
                sigma_rad: sigma,
                t_ns,
            };
            let reference = stride.map_or(gyro_mean, |s| s.gyro);
            if let Considered::Updated(_) = self.filter.consider_course(fix, reference) {
                self.last_update_from_gnss = true;
                self.last_bias_update_ns = Some(t_ns);
                self.stats.gnss_updates += 1;
            }
        }
        self.straight_line_initialisation(&w, compass.map(|c| c.0));
        self.push_history(StepRecord {
            t_ns,
            compass: compass.map(|c| c.0),
            pure: pure_mean,
            filter: self.filter,
            raw_integral: self.raw_integral,
            seconds: self.seconds,
            samples: self.samples_total,
        });

        let detected = step?;
        self.walking_peak.on_step(detected.peak_mps2, turned_rad);
        let (unit_azimuth, sigma, mode) = self.step_azimuth(compass, gyro_mean, &w, stride);
        let sigma = sigma.min(core::f64::consts::PI);
        let mounting = self.settings.mounting_yaw_deg.to_radians() + self.misalignment_rad();
        let horizontal = compass.map_or(20.0, |(_, _, raw)| self.calibration.apply(raw).norm());
        let undetectable_compass = (self.settings.disturbance.rms_threshold_ut / horizontal).atan();
        let undetectable = if mode == Mode::Compass {
            undetectable_compass
        } else {
            self.filter.sigma_azimuth().min(undetectable_compass)
        };
        Some(StepOutput {
            step: detected,
            azimuth_rad: wrap_two_pi(unit_azimuth - mounting),
            sigma_azimuth_rad: sigma,
            pitch_rad: step_attitude.pitch_rad,
            roll_rad: step_attitude.roll_rad,
            redundancy_pct: self.redundancy(t_ns),
            since_bias_update_s: self.since_bias_update_s(t_ns),
            undetectable_azimuth_rad: undetectable,
            mode,
            flags: Flags {
                turning_on_spot: self.on_spot(Some(detected.peak_mps2), turned_rad),
                pivot: self.pivot_step(detected.peak_mps2, turned_rad),
                ..self.flags(false)
            },
        })
    }

    /// Windows follow the step detector: each confirmed peak ends one, and
    /// a step is given out with the window of its own peak (merged with
    /// those of the peaks before it that were not steps), even when the
    /// detector gives it out later (a bout's opening confirms three at
    /// once). A second without peaks closes a window too, so that the
    /// disturbance test and the bias updates go on.
    fn on_detector(
        &mut self,
        t_ns: u64,
        step: Option<DetectedStep>,
        window_s: f64,
    ) -> Option<StepOutput> {
        if let Some(peak_ns) = self.steps.confirmed_peak_ns() {
            let window = core::mem::take(&mut self.window);
            self.held.push(peak_ns, window, self.turn.angle_rad());
        }
        if let Some(step) = step {
            let Some((own, turned_rad)) = self.held.take_until(step.t_ns) else {
                return self.close_window(t_ns, Some(step), self.turn.angle_rad());
            };
            let current = core::mem::replace(&mut self.window, own);
            let output = self.close_window(t_ns, Some(step), turned_rad);
            self.window = current;
            return output;
        }
        // Peaks the detector has let go without a step: their windows
        // belong to what follows. Held windows older than any opening can
        // be are let go too (the detector sees no samples while the
        // accelerometer is invalid).
        let resolved_ns = self
            .steps
            .complete_before_ns()
            .saturating_sub(1)
            .max(t_ns.saturating_sub(HELD_LONGEST_NS));
        if let Some(rejected) = self.held.release_until(resolved_ns) {
            let later = core::mem::replace(&mut self.window, rejected);
            self.window.merge(&later);
        }
        if self.held.is_empty() && window_s >= 1.0 {
            return self.close_window(t_ns, None, self.turn.angle_rad());
        }
        None
    }

    /// Stride means (this window and the previous one) of the compass and
    /// gyro azimuths, moved forward by half a step with the gyro's rate over
    /// the last stride (same-side windows, so sway-free): the azimuth of walk
    /// at this step without the left/right alternation and without lag.
    fn stride(
        &self,
        compass: Option<f64>,
        gyro: f64,
        pure: f64,
        previous: Option<StepRecord>,
    ) -> Option<Stride> {
        let previous = previous?;
        let before = self.history_back(1)?;
        let c = compass?;
        let pc = previous.compass?;
        // Rotations from ψ: the filter's azimuth may have jumped at an update.
        let turn = wrap_pi(pure - before.pure) / 4.0;
        Some(Stride {
            compass: wrap_two_pi(c - wrap_pi(c - pc) / 2.0 + turn),
            gyro: wrap_two_pi(gyro - wrap_pi(pure - previous.pure) / 2.0 + turn),
        })
    }

    /// The unit's azimuth over a step, its sigma and mode.
    fn step_azimuth(
        &self,
        compass: Option<(f64, f64, Horizontal)>,
        gyro_mean: f64,
        w: &Window,
        stride: Option<Stride>,
    ) -> (f64, f64, Mode) {
        let compass = compass.map(|(c, s, h)| (stride.map_or(c, |st| st.compass), s, h));
        let gyro_mean = stride.map_or(gyro_mean, |st| st.gyro);
        let gyro = (gyro_mean, self.filter.sigma_azimuth());
        match (self.settings.azimuth_source, compass) {
            (AzimuthSource::Compass, Some((c, s, _))) => (c, s, Mode::Compass),
            (AzimuthSource::Compass, None) => (
                w.fused.mean().unwrap_or(gyro_mean),
                core::f64::consts::PI,
                Mode::Compass,
            ),
            (AzimuthSource::Fused, _) if self.filter.aligned() => {
                (gyro.0, gyro.1, self.fused_mode())
            }
            (AzimuthSource::Gyro, _) if self.filter.aligned() => (gyro.0, gyro.1, Mode::GyroBridge),
            (_, Some((c, _, _))) => (c, core::f64::consts::PI, Mode::Initialising),
            (_, None) => (gyro_mean, core::f64::consts::PI, Mode::Initialising),
        }
    }

    /// A disturbance just began. The detection looks at the last windows,
    /// so the compass may already have pulled the filter for a few of them:
    /// the bias filter restarts from its state at the end of the last good
    /// window and carries on with the gyroscope alone (paper §3.1: from the
    /// last good azimuth).
    fn restart_bridge(&mut self) {
        let back = self
            .settings
            .disturbance
            .window_steps
            .max(self.settings.disturbance.rate_window_steps);
        // The current window is not in the history yet: `back - 1` back is
        // the oldest window of the detection, one more is the last good one.
        let Some(good) = self.history_back(back.saturating_sub(1)) else {
            return;
        };
        let mut filter = good.filter;
        // A bias measured at rest since then owes nothing to the compass:
        // it applies first, so that the bridge integrates with it.
        if let Some((t, b, sigma)) = self.last_rest
            && t > good.t_ns
        {
            filter.observe_bias(b, sigma);
        }
        filter.propagate_block(
            self.raw_integral - good.raw_integral,
            self.seconds - good.seconds,
            self.samples_total.saturating_sub(good.samples) as f64,
        );
        filter.predict_step(self.seconds - good.seconds);
        self.restart_offset = wrap_pi(filter.azimuth() - self.filter.azimuth());
        self.filter = filter;
    }

    /// The window's mean gyro azimuth, moved by a bridge restart.
    fn window_gyro_after_restart(&mut self, gyro_mean: f64) -> f64 {
        let moved = wrap_two_pi(gyro_mean + self.restart_offset);
        self.restart_offset = 0.0;
        moved
    }

    /// Eq. (3.5) on a straight line: while the bias is still unknown, a few
    /// steps walked straight (the compass steady) give the mean raw rate
    /// over the whole stretch, less the compass's own change over it. One
    /// window alone would not do: a hand-held or pocketed unit sways by
    /// tens of degrees within a step, so one window's mean rate is off by
    /// degrees per second. The sigma is what the compass can tell over the
    /// stretch (its spread, at least the residual, at both ends).
    fn straight_line_initialisation(&mut self, w: &Window, compass: Option<f64>) {
        if self.filter.bias_known() || self.disturbed || w.seconds <= 0.0 {
            return;
        }
        let Some(now) = compass else {
            return;
        };
        const STEPS: usize = 6;
        let mut spread: f64 = 0.0;
        let mut oldest = None;
        for k in 0..STEPS {
            match self.history_back(k) {
                Some(r) if r.compass.is_some() => {
                    spread = spread.max(r.compass.map_or(0.0, |c| wrap_pi(c - now).abs()));
                    oldest = Some(r);
                }
                _ => return,
            }
        }
        let Some(start) = oldest else {
            return;
        };
        let seconds = self.seconds - start.seconds;
        let turned = start.compass.map_or(0.0, |c| wrap_pi(now - c));
        let rate = (self.raw_integral - start.raw_integral - turned) / seconds;
        if spread < 3f64.to_radians() && seconds > 0.0 && rate.is_finite() {
            let samples = self.samples_total.saturating_sub(start.samples);
            let (b, sigma) = initial_bias(
                rate,
                samples,
                self.settings.bias.gyro_noise_dps.to_radians(),
            );
            let compass = std::f64::consts::SQRT_2
                * spread.max(self.settings.compass_residual_deg.to_radians())
                / seconds;
            self.filter
                .initialise_bias(b, sigma.hypot(compass).max(0.2f64.to_radians()));
            self.last_bias_update_ns = Some(w.start_ns);
            self.stats.bias_initialisations += 1;
        }
    }
}

/// A compass sigma without its residual, which the bias filter carries as
/// the compass deviation (correlated from fix to fix), not as fix noise.
fn white_sigma(sigma_rad: f64, residual_rad: f64) -> f64 {
    (sigma_rad * sigma_rad - residual_rad * residual_rad)
        .max(0.0)
        .sqrt()
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A window of `samples` samples from `start_ns`, each 0.01 s.
    fn window(start_ns: u64, samples: u32) -> Window {
        Window {
            start_ns,
            samples,
            seconds: 0.01 * f64::from(samples),
            ..Window::default()
        }
    }

    #[test]
    fn a_held_step_gets_its_own_window_and_a_rejected_peak_joins_the_next() {
        let mut held = HeldWindows::default();
        // A bout's opening: a push-off at 1.0 s, heel strikes at 1.5 and 2.0 s.
        held.push(1_000_000_000, window(0, 130), 0.0);
        held.push(1_500_000_000, window(1_300_000_000, 50), 0.1);
        held.push(2_000_000_000, window(1_800_000_000, 50), 0.2);
        // The push-off was not a step: the first step takes both windows.
        let (first, turned) = held.take_until(1_500_000_000).unwrap();
        assert_eq!((first.start_ns, first.samples), (0, 180));
        assert!((first.seconds - 1.8).abs() < 1e-12);
        assert_eq!(turned, 0.1);
        let (second, _) = held.take_until(2_000_000_000).unwrap();
        assert_eq!((second.start_ns, second.samples), (1_800_000_000, 50));
        assert!(held.is_empty());
        assert!(held.take_until(u64::MAX).is_none());
    }

    #[test]
    fn a_rejected_peak_joins_the_window_held_after_it() {
        let mut held = HeldWindows::default();
        held.push(1_000_000_000, window(0, 100), 0.0);
        held.push(1_500_000_000, window(1_000_000_000, 50), 0.0);
        // The first peak was let go: its window goes before the second's.
        assert!(held.release_until(1_000_000_000).is_none());
        let (next, _) = held.take_until(1_500_000_000).unwrap();
        assert_eq!((next.start_ns, next.samples), (0, 150));
        // With nothing held after it, the window is handed back.
        held.push(2_000_000_000, window(1_500_000_000, 50), 0.0);
        let back = held.release_until(2_000_000_000).unwrap();
        assert_eq!((back.start_ns, back.samples), (1_500_000_000, 50));
        assert!(held.is_empty());
    }

    #[test]
    fn more_held_windows_than_places_merge_and_lose_nothing() {
        let mut held = HeldWindows::default();
        for k in 0..5u32 {
            held.push(
                u64::from(k + 1) * 500_000_000,
                window(u64::from(k) * 500_000_000, 50),
                0.0,
            );
        }
        let (all, _) = held.take_until(u64::MAX).unwrap();
        assert_eq!((all.start_ns, all.samples), (0, 250));
    }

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

    #[test]
    fn misalignment_applies_only_when_significant() {
        let mut m = Misalignment::default();
        for k in 0..40 {
            m.add(if k % 2 == 0 { 0.01 } else { -0.01 });
        }
        assert_eq!(m.applied(30), 0.0);
        let mut m = Misalignment::default();
        for k in 0..40 {
            m.add(0.05 + if k % 2 == 0 { 0.01 } else { -0.01 });
        }
        assert!((m.applied(30) - 0.05).abs() < 1e-9);
    }
}
