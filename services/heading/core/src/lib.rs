//! Heading fusion for PNS as pure code (Ladetto & Merminod): attitude from
//! filtered accelerations, the tilt-compensated compass with its horizontal
//! calibration, gyro integration and step detection. Time comes in as data
//! (sample timestamps); no IPC, clocks or files.
//!
//! [`HeadingEstimator::update`] takes one IMU sample and returns the fused
//! heading for it and, when a step is confirmed, the step with its azimuth
//! of walk.

pub mod angles;
pub mod attitude;
pub mod calibration;
pub mod compass;
pub mod steps;

use angles::{CircularMean, wrap_pi, wrap_two_pi};
use attitude::{Attitude, LowPass3};
use calibration::{CalibrationFit, fit_horizontal};
use compass::{Horizontal, HorizontalCalibration, tilt_compensate};
use nalgebra::Vector3;
use steps::{StepDetector, StepSettings};

/// A setting out of its range.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum SettingsError {
    /// The named setting is outside the stated range.
    #[error("heading setting {0} is out of range (expected {1})")]
    OutOfRange(&'static str, &'static str),
}

/// Heading fusion settings, in human units.
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[cfg_attr(feature = "serde", serde(deny_unknown_fields, default))]
pub struct HeadingSettings {
    /// Magnetic declination, degrees east (true = magnetic + declination).
    pub declination_deg: f64,
    /// Azimuth of the unit's x axis minus the walking direction, degrees.
    pub mounting_yaw_deg: f64,
    /// Time constant of the low-pass filter on the specific force that gives pitch and roll, s.
    pub attitude_tau_s: f64,
    /// 1-sigma of an undisturbed compass azimuth, degrees (paper: 3°).
    pub compass_sigma_deg: f64,
    /// Horizontal calibration from the user profile, eq. (1.6).
    pub calibration: HorizontalCalibration,
    /// Fit the calibration automatically from a turn on the spot.
    pub auto_calibration: bool,
    /// Largest relative RMS radius residual a calibration fit may have.
    pub calibration_max_residual: f64,
    /// Yaw rate above which the unit counts as turning, °/s.
    pub turn_rate_dps: f64,
    /// Rotation of one turn beyond which its steps are steps on the spot, degrees.
    pub turn_on_spot_deg: f64,
    /// Step detection.
    pub steps: StepSettings,
}

impl Default for HeadingSettings {
    fn default() -> Self {
        Self {
            declination_deg: 0.0,
            mounting_yaw_deg: 0.0,
            attitude_tau_s: 1.0,
            compass_sigma_deg: 3.0,
            calibration: HorizontalCalibration::IDENTITY,
            auto_calibration: true,
            calibration_max_residual: 0.05,
            turn_rate_dps: 8.0,
            turn_on_spot_deg: 120.0,
            steps: StepSettings::default(),
        }
    }
}

impl HeadingSettings {
    /// Checks every range.
    pub fn validate(&self) -> Result<(), SettingsError> {
        use SettingsError::OutOfRange;
        if !(self.declination_deg.abs() <= 180.0) {
            return Err(OutOfRange("declination_deg", "-180..180"));
        }
        if !(self.mounting_yaw_deg.abs() <= 180.0) {
            return Err(OutOfRange("mounting_yaw_deg", "-180..180"));
        }
        if !(self.attitude_tau_s > 0.0 && self.attitude_tau_s < 60.0) {
            return Err(OutOfRange("attitude_tau_s", "0 < tau < 60 s"));
        }
        if !(self.compass_sigma_deg > 0.0 && self.compass_sigma_deg < 90.0) {
            return Err(OutOfRange("compass_sigma_deg", "0 < sigma < 90"));
        }
        if !self.calibration.is_valid() {
            return Err(OutOfRange("calibration", "finite, positive scale factors"));
        }
        if !(self.calibration_max_residual > 0.0 && self.calibration_max_residual < 1.0) {
            return Err(OutOfRange("calibration_max_residual", "0 < r < 1"));
        }
        if !(self.turn_rate_dps > 0.0 && self.turn_on_spot_deg > 0.0) {
            return Err(OutOfRange("turn_rate_dps/turn_on_spot_deg", "> 0"));
        }
        self.steps.validate()
    }
}

/// One IMU sample, body frame FRD, SI units.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ImuInput {
    /// Sensor time, ns.
    pub t_ns: u64,
    /// Specific force, m/s².
    pub acc_mps2: [f64; 3],
    /// Angular rate, rad/s.
    pub gyro_radps: [f64; 3],
    /// Magnetic field, µT.
    pub mag_ut: [f64; 3],
    /// False when the sample failed its plausibility checks.
    pub valid: bool,
}

/// Which source carries the azimuth.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Mode {
    /// No azimuth yet.
    #[default]
    Initialising,
    /// Compass.
    Compass,
    /// Gyroscope bridging a disturbed compass.
    GyroBridge,
    /// GNSS course.
    Gnss,
}

/// State flags of the heading.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Flags {
    /// Magnetic disturbance detected.
    pub disturbed: bool,
    /// The unit stands still.
    pub standstill: bool,
    /// A turn on the spot is in progress.
    pub turning_on_spot: bool,
    /// A calibration fitted on this run is in use.
    pub calibrated: bool,
    /// The input sample was invalid.
    pub input_invalid: bool,
}

/// The heading after one sample.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct HeadingState {
    /// Fused azimuth of the unit, rad, true north, [0, 2π).
    pub azimuth_rad: f64,
    /// Its 1-sigma, rad.
    pub sigma_azimuth_rad: f64,
    /// Compass azimuth, rad, true north.
    pub compass_azimuth_rad: f64,
    /// Its 1-sigma, rad.
    pub compass_sigma_rad: f64,
    /// Gyro azimuth, rad, true north.
    pub gyro_azimuth_rad: f64,
    /// Its 1-sigma, rad.
    pub gyro_sigma_rad: f64,
    /// Gyro bias estimate, rad/s.
    pub gyro_bias_radps: f64,
    /// Its 1-sigma, rad/s.
    pub gyro_bias_sigma_radps: f64,
    /// Pitch, rad.
    pub pitch_rad: f64,
    /// Roll, rad.
    pub roll_rad: f64,
    /// Calibrated field magnitude, µT.
    pub field_norm_ut: f64,
    /// RMS of the field magnitude over the last three steps, µT.
    pub field_rms_ut: f64,
    /// Seconds since the last bias update.
    pub since_bias_update_s: f64,
    /// Redundancy number (Table 1), %.
    pub redundancy_pct: f64,
    /// Azimuth source.
    pub mode: Mode,
    /// Flags.
    pub flags: Flags,
}

/// A step with its azimuth of walk.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StepOutput {
    /// The detection.
    pub step: steps::DetectedStep,
    /// Azimuth of walk over the step, rad, true north.
    pub azimuth_rad: f64,
    /// Its 1-sigma, rad.
    pub sigma_azimuth_rad: f64,
    /// Mean pitch over the step, rad.
    pub pitch_rad: f64,
    /// Mean roll over the step, rad.
    pub roll_rad: f64,
    /// Redundancy number at the step, %.
    pub redundancy_pct: f64,
    /// Seconds since the last gyro bias update, at the step.
    pub since_bias_update_s: f64,
    /// Largest azimuth error the disturbance detection would miss, rad.
    pub undetectable_azimuth_rad: f64,
    /// Azimuth source at the step.
    pub mode: Mode,
    /// Flags at the step.
    pub flags: Flags,
}

/// What one sample produced.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct HeadingUpdate {
    /// The heading for this sample.
    pub heading: HeadingState,
    /// A step confirmed by this sample.
    pub step: Option<StepOutput>,
}

/// Samples kept for a calibration fit: 60 s at 100 Hz.
const CALIBRATION_CAPACITY: usize = 6000;

/// Tracks rotations (turns) and collects the horizontal field during them.
#[derive(Debug, Clone)]
struct TurnTracker {
    rate: Option<f64>,
    angle_rad: f64,
    quiet_s: f64,
    points: Vec<Horizontal>,
}

impl TurnTracker {
    fn new() -> Self {
        Self {
            rate: None,
            angle_rad: 0.0,
            quiet_s: 0.0,
            points: Vec::with_capacity(CALIBRATION_CAPACITY),
        }
    }

    /// Feeds the yaw rate and the raw horizontal field; returns the points
    /// of a turn that just ended.
    fn update(
        &mut self,
        yaw_rate: f64,
        dt_s: f64,
        h: Horizontal,
        settings: &HeadingSettings,
    ) -> bool {
        let alpha = dt_s / (0.3 + dt_s);
        let rate = match self.rate {
            None => yaw_rate,
            Some(r) => r + (yaw_rate - r) * alpha,
        };
        self.rate = Some(rate);
        let threshold = settings.turn_rate_dps.to_radians();
        if rate.abs() > threshold {
            self.angle_rad += yaw_rate * dt_s;
            self.quiet_s = 0.0;
            if self.points.len() < self.points.capacity() {
                self.points.push(h);
            }
            false
        } else if self.angle_rad != 0.0 {
            self.quiet_s += dt_s;
            if self.quiet_s > 1.0 {
                return true;
            }
            if self.points.len() < self.points.capacity() {
                self.points.push(h);
            }
            false
        } else {
            false
        }
    }

    fn on_spot(&self, settings: &HeadingSettings) -> bool {
        self.angle_rad.abs() > settings.turn_on_spot_deg.to_radians()
    }

    fn reset(&mut self) {
        self.angle_rad = 0.0;
        self.quiet_s = 0.0;
        self.points.clear();
    }
}

/// The per-sample heading pipeline.
#[derive(Debug, Clone)]
pub struct HeadingEstimator {
    settings: HeadingSettings,
    last_t_ns: Option<u64>,
    specific_force: LowPass3,
    attitude: Attitude,
    calibration: HorizontalCalibration,
    calibrated: bool,
    last_fit: Option<CalibrationFit>,
    steps: StepDetector,
    turn: TurnTracker,
    gyro_azimuth: Option<f64>,
    step_azimuth: CircularMean,
    step_pitch: f64,
    step_roll: f64,
    step_samples: u32,
    last: HeadingState,
}

impl HeadingEstimator {
    /// An estimator with `settings` (validated).
    pub fn new(settings: HeadingSettings) -> Result<Self, SettingsError> {
        settings.validate()?;
        Ok(Self {
            settings,
            last_t_ns: None,
            specific_force: LowPass3::new(settings.attitude_tau_s),
            attitude: Attitude::default(),
            calibration: settings.calibration,
            calibrated: false,
            last_fit: None,
            steps: StepDetector::new(settings.steps),
            turn: TurnTracker::new(),
            gyro_azimuth: None,
            step_azimuth: CircularMean::default(),
            step_pitch: 0.0,
            step_roll: 0.0,
            step_samples: 0,
            last: HeadingState::default(),
        })
    }

    /// The settings in use.
    pub fn settings(&self) -> &HeadingSettings {
        &self.settings
    }

    /// Replaces the magnetic declination (e.g. with the recording's own), degrees east.
    pub fn set_declination_deg(&mut self, declination_deg: f64) {
        if declination_deg.is_finite() && declination_deg.abs() <= 180.0 {
            self.settings.declination_deg = declination_deg;
        }
    }

    /// The horizontal calibration in use.
    pub fn calibration(&self) -> HorizontalCalibration {
        self.calibration
    }

    /// The last accepted calibration fit of this run.
    pub fn last_fit(&self) -> Option<CalibrationFit> {
        self.last_fit
    }

    /// Processes one sample.
    pub fn update(&mut self, imu: &ImuInput) -> HeadingUpdate {
        let dt_s = match self.last_t_ns {
            Some(last) if imu.t_ns > last => ((imu.t_ns - last) as f64 * 1e-9).min(0.2),
            _ => 0.01,
        };
        let finite = imu
            .acc_mps2
            .iter()
            .chain(&imu.gyro_radps)
            .chain(&imu.mag_ut)
            .all(|v| v.is_finite());
        if !imu.valid || !finite {
            let mut held = self.last;
            held.flags.input_invalid = true;
            return HeadingUpdate {
                heading: held,
                step: None,
            };
        }
        self.last_t_ns = Some(imu.t_ns);

        let f = Vector3::from(imu.acc_mps2);
        let f_lp = self.specific_force.update(f, dt_s);
        if let Some(a) = Attitude::from_specific_force(&f_lp) {
            self.attitude = a;
        }
        let gravity = f_lp.norm();
        let up_accel = if gravity > 1e-6 {
            f.dot(&f_lp) / gravity - gravity
        } else {
            0.0
        };
        let gyro = Vector3::from(imu.gyro_radps);
        let yaw_rate = self.attitude.yaw_rate(&gyro);

        let b = Vector3::from(imu.mag_ut);
        let raw = tilt_compensate(&b, &self.attitude);
        if self.turn.update(yaw_rate, dt_s, raw, &self.settings) {
            self.finish_turn();
        }
        let h = self.calibration.apply(raw);
        let declination = self.settings.declination_deg.to_radians();
        let compass = wrap_two_pi(h.azimuth() + declination);
        let compass_sigma = self.settings.compass_sigma_deg.to_radians();

        let gyro_azimuth = match self.gyro_azimuth {
            None => compass,
            Some(a) => wrap_two_pi(a + yaw_rate * dt_s),
        };
        self.gyro_azimuth = Some(gyro_azimuth);

        let flags = Flags {
            disturbed: false,
            standstill: false,
            turning_on_spot: self.turn.on_spot(&self.settings),
            calibrated: self.calibrated,
            input_invalid: false,
        };
        let heading = HeadingState {
            azimuth_rad: compass,
            sigma_azimuth_rad: compass_sigma,
            compass_azimuth_rad: compass,
            compass_sigma_rad: compass_sigma,
            gyro_azimuth_rad: gyro_azimuth,
            gyro_sigma_rad: compass_sigma,
            gyro_bias_radps: 0.0,
            gyro_bias_sigma_radps: 0.0,
            pitch_rad: self.attitude.pitch_rad,
            roll_rad: self.attitude.roll_rad,
            field_norm_ut: (b.norm_squared() - raw.norm().powi(2) + h.norm().powi(2))
                .max(0.0)
                .sqrt(),
            field_rms_ut: 0.0,
            since_bias_update_s: 0.0,
            redundancy_pct: redundancy_pct(false, false, false),
            mode: Mode::Compass,
            flags,
        };
        self.step_azimuth.add(heading.azimuth_rad);
        self.step_pitch += heading.pitch_rad;
        self.step_roll += heading.roll_rad;
        self.step_samples += 1;

        let step = self
            .steps
            .update(imu.t_ns, up_accel, dt_s)
            .map(|detected| self.finish_step(detected, &heading));
        self.last = heading;
        HeadingUpdate { heading, step }
    }

    fn finish_turn(&mut self) {
        let full_turn = self.turn.angle_rad.abs() >= 330f64.to_radians();
        if self.settings.auto_calibration
            && full_turn
            && let Ok(fit) =
                fit_horizontal(&self.turn.points, self.settings.calibration_max_residual)
        {
            self.calibration = fit.calibration;
            self.calibrated = true;
            self.last_fit = Some(fit);
        }
        self.turn.reset();
    }

    fn finish_step(&mut self, detected: steps::DetectedStep, heading: &HeadingState) -> StepOutput {
        let mounting = self.settings.mounting_yaw_deg.to_radians();
        let unit_azimuth = self.step_azimuth.mean().unwrap_or(heading.azimuth_rad);
        let n = f64::from(self.step_samples.max(1));
        let out = StepOutput {
            step: detected,
            azimuth_rad: wrap_two_pi(unit_azimuth - mounting),
            sigma_azimuth_rad: heading.sigma_azimuth_rad,
            pitch_rad: self.step_pitch / n,
            roll_rad: self.step_roll / n,
            redundancy_pct: heading.redundancy_pct,
            since_bias_update_s: heading.since_bias_update_s,
            undetectable_azimuth_rad: 0.0,
            mode: heading.mode,
            flags: heading.flags,
        };
        self.step_azimuth.reset();
        self.step_pitch = 0.0;
        self.step_roll = 0.0;
        self.step_samples = 0;
        out
    }
}

/// Redundancy number of the azimuth, Table 1 of the paper: 0 % disturbed
/// without a recent bias update, 25 % disturbed with one, 50 % stable
/// without, 75 % stable with; +25 % when a GPS azimuth was computed.
pub fn redundancy_pct(disturbed: bool, recent_bias_update: bool, gnss_azimuth: bool) -> f64 {
    let base = match (disturbed, recent_bias_update) {
        (true, false) => 0.0,
        (true, true) => 25.0,
        (false, false) => 50.0,
        (false, true) => 75.0,
    };
    base + if gnss_azimuth { 25.0 } else { 0.0 }
}

/// Difference of two azimuths in (−π, π].
pub fn azimuth_difference(a: f64, b: f64) -> f64 {
    wrap_pi(a - b)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn table_1_redundancy_numbers() {
        assert_eq!(redundancy_pct(true, false, false), 0.0);
        assert_eq!(redundancy_pct(true, true, false), 25.0);
        assert_eq!(redundancy_pct(false, false, false), 50.0);
        assert_eq!(redundancy_pct(false, true, false), 75.0);
        assert_eq!(redundancy_pct(false, true, true), 100.0);
        assert_eq!(redundancy_pct(true, false, true), 25.0);
    }

    #[test]
    fn default_settings_are_valid_and_nonsense_is_refused() {
        assert!(HeadingSettings::default().validate().is_ok());
        let bad = HeadingSettings {
            attitude_tau_s: -1.0,
            ..HeadingSettings::default()
        };
        assert_eq!(
            bad.validate(),
            Err(SettingsError::OutOfRange(
                "attitude_tau_s",
                "0 < tau < 60 s"
            ))
        );
    }

    #[test]
    fn invalid_sample_holds_the_last_heading_and_says_so() {
        let mut est = HeadingEstimator::new(HeadingSettings::default()).unwrap();
        let good = ImuInput {
            t_ns: 0,
            acc_mps2: [0.0, 0.0, -9.81],
            gyro_radps: [0.0; 3],
            mag_ut: [20.0, 0.0, 40.0],
            valid: true,
        };
        let first = est.update(&good).heading;
        let bad = ImuInput {
            t_ns: 10_000_000,
            mag_ut: [f64::NAN, 0.0, 0.0],
            ..good
        };
        let held = est.update(&bad).heading;
        assert!(held.flags.input_invalid);
        assert_eq!(held.azimuth_rad, first.azimuth_rad);
    }
}
