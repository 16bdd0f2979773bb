//! Heading fusion for PNS as pure code, after Ladetto & Merminod: attitude
//! from filtered accelerations, the tilt-compensated compass (eqs. 1.1,
//! 1.2) with its error (1.5) and calibrations (1.6, 3-D, learnt while
//! walking, per-person attitude offsets), magnetic disturbance detection, the gyro
//! bias initialisation (3.5) and its three update methods (3.6)-(3.20), gyro
//! bridging, GNSS course as a third azimuth, the redundancy number of
//! Table 1, and step detection. Time comes in as data (sample timestamps);
//! no IPC, clocks or files.
//!
//! [`HeadingEstimator::update`] takes one IMU sample and returns the fused
//! heading for it and, when a step is confirmed, the step with its azimuth
//! of walk.

pub mod angles;
pub mod attitude;
pub mod bias;
pub mod calibration;
pub mod compass;
pub mod disturbance;
pub mod dynamic;
pub mod ellipsoid;
mod estimator;
pub mod excursion;
mod standstill;
pub mod steps;
mod turn;
pub mod walking_calibration;

pub use bias::{BiasMethod, BiasSettings};
pub use compass::HorizontalCalibration;
pub use disturbance::DisturbanceSettings;
pub use ellipsoid::IronCalibration;
pub use estimator::{EstimatorStats, HeadingEstimator, ResumeState};
pub use standstill::StandstillSettings;
use steps::StepSettings;
pub use walking_calibration::WalkingCalibrationSettings;

/// A setting out of its range.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum SettingsError {
    /// The named setting is outside the stated range.
    #[error("heading setting {0} is out of range (expected {1})")]
    OutOfRange(&'static str, &'static str),
}

/// What the fused azimuth is made of (the evaluation compares them).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[cfg_attr(feature = "serde", serde(rename_all = "lowercase"))]
pub enum AzimuthSource {
    /// Compass when undisturbed, gyroscope bridging disturbances (the paper).
    #[default]
    Fused,
    /// Compass only, disturbed or not.
    Compass,
    /// Gyroscope only, aligned once to the compass, bias from standstill only.
    Gyro,
}

/// GNSS course as a third azimuth.
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[cfg_attr(feature = "serde", serde(deny_unknown_fields, default))]
#[derive(documented::DocumentedFields)]
pub struct GnssCourseSettings {
    /// Use GNSS course at all.
    pub enabled: bool,
    /// Least ground speed for a usable course, m/s.
    pub min_speed_mps: f64,
    /// 1-sigma of the ground speed, m/s (course sigma ≈ speed sigma / speed).
    pub speed_sigma_mps: f64,
    /// Least course sigma, degrees.
    pub min_course_sigma_deg: f64,
    /// Estimate the misalignment of the unit's compass against the walking
    /// direction from GNSS courses (prior: `compass_bias_deg` about zero).
    pub estimate_misalignment: bool,
    /// A course this recent counts for the redundancy number, s.
    pub recent_s: f64,
    /// Shortest chord between two fixes a course is taken from, for a
    /// receiver that reports positions only, m (and at least three times
    /// the fixes' combined accuracy).
    pub chord_min_length_m: f64,
}

impl Default for GnssCourseSettings {
    fn default() -> Self {
        Self {
            enabled: true,
            min_speed_mps: 0.8,
            speed_sigma_mps: 0.15,
            min_course_sigma_deg: 2.0,
            estimate_misalignment: true,
            recent_s: 10.0,
            chord_min_length_m: 15.0,
        }
    }
}

/// Heading fusion settings, in human units.
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[cfg_attr(feature = "serde", serde(deny_unknown_fields, default))]
#[derive(documented::DocumentedFields)]
pub struct HeadingSettings {
    /// Magnetic declination, degrees east (true = magnetic + declination);
    /// a recording's own declination wins over this.
    pub declination_deg: f64,
    /// Azimuth of the unit's x axis minus the walking direction, degrees (profile).
    pub mounting_yaw_deg: f64,
    /// Per-person pitch offset added to the measured pitch, degrees
    /// (dynamic calibration, paper §1; profile).
    pub pitch_offset_deg: f64,
    /// Per-person roll offset added to the measured roll, degrees (profile).
    pub roll_offset_deg: f64,
    /// What the fused azimuth is made of.
    pub azimuth_source: AzimuthSource,
    /// Time constant of the low-pass filter on the specific force, s: the
    /// vertical specific force the step and standstill detectors see.
    pub attitude_tau_s: f64,
    /// Time constant with which the gyro-propagated direction of gravity
    /// behind pitch and roll (tilt compensation, yaw rate) is pulled onto
    /// the specific force, s, for a unit that barely rotates across the
    /// vertical (a belt, a phone held in front): short, so that the
    /// gyroscope's own errors turned into it stay small.
    pub gravity_tau_s: f64,
    /// The longest it grows to while the unit swings (a hand, a pocket),
    /// s: with the square of the RMS rotation rate across the vertical
    /// beyond a belt's 0.5 rad/s, so that the swing's own accelerations
    /// tilt it less.
    pub gravity_swing_tau_s: f64,
    /// 1-sigma of pitch and roll from the filtered accelerations, degrees (eq. 1.5).
    pub attitude_sigma_deg: f64,
    /// Magnetometer noise, µT.
    pub mag_noise_ut: f64,
    /// Residual compass error (calibration, undetected disturbances),
    /// degrees, added to eq. (1.5); the paper's initial 3°.
    pub compass_residual_deg: f64,
    /// 1-sigma of the compass error that stays the same for the whole walk,
    /// degrees: the magnetometer's misalignment with the IMU about the
    /// vertical (±2° for a unit of this class), the declination model's
    /// error. Averaging fixes cannot remove it (it is part of the
    /// residual, which they are taken to average down), so the fused
    /// sigma keeps it.
    pub compass_bias_deg: f64,
    /// Horizontal calibration, eq. (1.6) (profile).
    pub calibration: HorizontalCalibration,
    /// 3-D hard/soft-iron calibration, applied before the horizontal one (profile).
    pub iron: IronCalibration,
    /// Fit the horizontal calibration automatically from a turn on the spot.
    pub auto_calibration: bool,
    /// The horizontal model fitted: `paper` (four parameters) or `ellipse` (with the cross term).
    pub calibration_model: calibration::HorizontalModel,
    /// Largest relative RMS radius residual a calibration fit may have.
    pub calibration_max_residual: f64,
    /// Learn the calibration while walking (while no static calibration,
    /// fitted or from the profile, is in use), and the compass sigma until
    /// it is known.
    pub walking_calibration: WalkingCalibrationSettings,
    /// Yaw rate above which the unit counts as turning, °/s.
    pub turn_rate_dps: f64,
    /// Rotation of one turn beyond which its steps are steps on the spot, degrees.
    pub turn_on_spot_deg: f64,
    /// A step during such a turn is on the spot only if its acceleration
    /// peak is below this share of the walking peak (a walked U-turn keeps
    /// its length).
    pub turn_on_spot_peak_ratio: f64,
    /// Magnetic disturbance detection.
    pub disturbance: DisturbanceSettings,
    /// Gyro bias estimation.
    pub bias: BiasSettings,
    /// Standstill detection (bias initialisation, eq. 3.5).
    pub standstill: StandstillSettings,
    /// A bias update this recent counts as "recent" in Table 1, s.
    pub recent_update_s: f64,
    /// Longest gyro-only bridge before the azimuth counts as unreliable, s.
    pub max_bridge_s: f64,
    /// GNSS course.
    pub gnss: GnssCourseSettings,
    /// Step detection.
    pub steps: StepSettings,
}

impl Default for HeadingSettings {
    fn default() -> Self {
        Self {
            declination_deg: 0.0,
            mounting_yaw_deg: 0.0,
            pitch_offset_deg: 0.0,
            roll_offset_deg: 0.0,
            azimuth_source: AzimuthSource::Fused,
            attitude_tau_s: 1.0,
            gravity_tau_s: 2.0,
            gravity_swing_tau_s: 5.0,
            attitude_sigma_deg: 1.0,
            mag_noise_ut: 0.3,
            compass_residual_deg: 2.0,
            compass_bias_deg: 1.2,
            calibration: HorizontalCalibration::IDENTITY,
            iron: IronCalibration::default(),
            auto_calibration: true,
            calibration_model: calibration::HorizontalModel::Ellipse,
            calibration_max_residual: 0.05,
            walking_calibration: WalkingCalibrationSettings::default(),
            turn_rate_dps: 8.0,
            turn_on_spot_deg: 120.0,
            turn_on_spot_peak_ratio: 0.6,
            disturbance: DisturbanceSettings::default(),
            bias: BiasSettings::default(),
            standstill: StandstillSettings::default(),
            recent_update_s: 60.0,
            max_bridge_s: 120.0,
            gnss: GnssCourseSettings::default(),
            steps: StepSettings::default(),
        }
    }
}

impl HeadingSettings {
    /// Checks every range.
    pub fn validate(&self) -> Result<(), SettingsError> {
        use SettingsError::OutOfRange;
        for (value, name) in [
            (self.declination_deg, "declination_deg"),
            (self.mounting_yaw_deg, "mounting_yaw_deg"),
        ] {
            if !(value.abs() <= 180.0) {
                return Err(OutOfRange(name, "-180..180"));
            }
        }
        for (value, name) in [
            (self.pitch_offset_deg, "pitch_offset_deg"),
            (self.roll_offset_deg, "roll_offset_deg"),
        ] {
            if !(value.abs() <= 30.0) {
                return Err(OutOfRange(name, "-30..30"));
            }
        }
        if !(self.attitude_tau_s > 0.0 && self.attitude_tau_s < 60.0) {
            return Err(OutOfRange("attitude_tau_s", "0 < tau < 60 s"));
        }
        if !(self.gravity_tau_s > 0.0 && self.gravity_tau_s < 60.0) {
            return Err(OutOfRange("gravity_tau_s", "0 < tau < 60 s"));
        }
        if !(self.gravity_swing_tau_s > 0.0 && self.gravity_swing_tau_s < 60.0) {
            return Err(OutOfRange("gravity_swing_tau_s", "0 < tau < 60 s"));
        }
        for (value, name) in [
            (self.attitude_sigma_deg, "attitude_sigma_deg"),
            (self.mag_noise_ut, "mag_noise_ut"),
            (self.compass_residual_deg, "compass_residual_deg"),
            (self.turn_rate_dps, "turn_rate_dps"),
            (self.turn_on_spot_deg, "turn_on_spot_deg"),
        ] {
            if !(value > 0.0 && value.is_finite()) {
                return Err(OutOfRange(name, "> 0"));
            }
        }
        for (value, name) in [
            (self.recent_update_s, "recent_update_s"),
            (self.max_bridge_s, "max_bridge_s"),
        ] {
            if !(value > 0.0 && value <= 3600.0) {
                return Err(OutOfRange(name, "0..3600 s (above 0)"));
            }
        }
        if !(self.compass_bias_deg >= 0.0 && self.compass_bias_deg < 90.0) {
            return Err(OutOfRange("compass_bias_deg", "0..90"));
        }
        if !(self.turn_on_spot_peak_ratio > 0.0 && self.turn_on_spot_peak_ratio <= 1.0) {
            return Err(OutOfRange("turn_on_spot_peak_ratio", "0 < ratio <= 1"));
        }
        if !self.calibration.is_valid() {
            return Err(OutOfRange(
                "calibration.x_sf/y_sf/x0_ut/y0_ut/xy",
                "finite, positive scale factors",
            ));
        }
        if !self.iron.is_valid() {
            return Err(OutOfRange("iron.offset_ut/matrix", "finite values"));
        }
        if !(self.calibration_max_residual > 0.0 && self.calibration_max_residual < 1.0) {
            return Err(OutOfRange("calibration_max_residual", "0 < r < 1"));
        }
        crate::check_positive_at_most(&[
            (
                self.gnss.min_speed_mps,
                "gnss.min_speed_mps",
                20.0,
                "0..20 m/s (above 0)",
            ),
            (
                self.gnss.speed_sigma_mps,
                "gnss.speed_sigma_mps",
                10.0,
                "0..10 m/s (above 0)",
            ),
            (
                self.gnss.min_course_sigma_deg,
                "gnss.min_course_sigma_deg",
                90.0,
                "0..90 degrees (above 0)",
            ),
            (
                self.gnss.recent_s,
                "gnss.recent_s",
                3600.0,
                "0..3600 s (above 0)",
            ),
        ])?;
        if !(0.0..=1000.0).contains(&self.gnss.chord_min_length_m) {
            return Err(OutOfRange("gnss.chord_min_length_m", "0..1000 m"));
        }
        self.walking_calibration.validate()?;
        self.disturbance.validate()?;
        self.bias.validate()?;
        self.standstill.validate()?;
        self.steps.validate()
    }
}

/// Each `(value, key, max, expected)` within `0 < value <= max` (NaN and
/// infinity are not); else the error naming the first key that is not.
pub(crate) fn check_positive_at_most(
    checks: &[(f64, &'static str, f64, &'static str)],
) -> Result<(), SettingsError> {
    match checks
        .iter()
        .find(|(value, _, max, _)| !(*value > 0.0 && *value <= *max))
    {
        Some(&(_, name, _, expected)) => Err(SettingsError::OutOfRange(name, expected)),
        None => Ok(()),
    }
}

/// One IMU sample, body frame FRD, SI units, with what the acquisition's
/// checks found wrong with it.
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
    /// The accelerometer reading is usable.
    pub acc_valid: bool,
    /// The gyroscope reading is usable (not saturated, finite).
    pub gyro_valid: bool,
    /// The magnetometer reading is usable.
    pub mag_valid: bool,
    /// The sample follows a gap in time (lost samples).
    pub after_gap: bool,
}

impl ImuInput {
    /// A sample with every reading valid.
    pub fn valid(t_ns: u64, acc_mps2: [f64; 3], gyro_radps: [f64; 3], mag_ut: [f64; 3]) -> Self {
        Self {
            t_ns,
            acc_mps2,
            gyro_radps,
            mag_ut,
            acc_valid: true,
            gyro_valid: true,
            mag_valid: true,
            after_gap: false,
        }
    }
}

/// A GNSS course over ground.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CourseInput {
    /// Time of the fix, ns.
    pub t_ns: u64,
    /// Course, rad clockwise from true north.
    pub course_rad: f64,
    /// Ground speed, m/s.
    pub speed_mps: f64,
}

/// A GNSS position fix (for the course over ground when the receiver
/// reports no course of its own).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PositionInput {
    /// Time of the fix, ns.
    pub t_ns: u64,
    /// Latitude, degrees.
    pub lat_deg: f64,
    /// Longitude, degrees.
    pub lon_deg: f64,
    /// Horizontal accuracy (1-sigma), m.
    pub hacc_m: f64,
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
    /// Gyroscope kept on the GNSS course while the compass is disturbed.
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
    /// Steps only: a step in a turn as on the spot would be; it was, if
    /// the turn is found to be on the spot.
    pub pivot: bool,
    /// A calibration fitted on this run is in use.
    pub calibrated: bool,
    /// The input sample was (partly) invalid.
    pub input_invalid: bool,
}

/// How far the compass calibration has come.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum CalibrationPhase {
    /// No calibration is known: the compass sigma covers what an unknown
    /// hard iron of the unit's class can do.
    #[default]
    Uncalibrated,
    /// Learning while walking: the sigma shrinks with the headings seen.
    Calibrating,
    /// Known (see the source).
    Calibrated,
}

/// Where the calibration in use comes from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum CalibrationSource {
    /// None: the raw field (or what the walk has taught so far).
    #[default]
    None,
    /// Fitted from a turn on the spot of this run.
    Turn,
    /// The user profile's.
    Profile,
    /// Learnt while walking.
    Online,
    /// Carried over from the process this one replaced.
    Resumed,
}

/// Why the calibration is not (or no longer) known.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum CalibrationReason {
    /// Nothing to say: calibrated, or learning.
    #[default]
    None,
    /// No clean window seen yet.
    NoData,
    /// A turn on the spot was refused (its fit's residual was too poor: a
    /// disturbed field, or no full turn in it).
    TurnRefused,
    /// The field stopped fitting the learnt calibration: learning started over.
    Diverged,
    /// Learning while walking is disabled, and there is no static calibration.
    Disabled,
}

/// The calibration state a heading carries.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct CalibrationStatus {
    /// Phase.
    pub phase: CalibrationPhase,
    /// Source of the calibration in use.
    pub source: CalibrationSource,
    /// Why it is not known, when it is not.
    pub reason: CalibrationReason,
    /// RMS residual of the fit it rests on, µT.
    pub residual_ut: f64,
    /// Step windows (or, for a turn, samples) it rests on.
    pub samples: u32,
    /// Largest azimuth 1-sigma the calibration leaves at any heading, rad.
    pub sigma_rad: f64,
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
    /// Its 1-sigma, rad (eq. 1.5 with noise and residual).
    pub compass_sigma_rad: f64,
    /// Gyro azimuth φ*, rad, true north.
    pub gyro_azimuth_rad: f64,
    /// Its 1-sigma, rad (the bias method's propagation).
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
    /// Inclination of the measured field, rad (positive down).
    pub inclination_rad: f64,
    /// Seconds since the last bias update.
    pub since_bias_update_s: f64,
    /// Redundancy number (Table 1), %.
    pub redundancy_pct: f64,
    /// Every step up to this sensor time (ns, inclusive) has been output:
    /// the step detector holds peaks before confirming them, so this is
    /// behind the sample's own time. Streams merged with the steps
    /// downstream use it as their watermark.
    pub steps_complete_ns: u64,
    /// Azimuth source.
    pub mode: Mode,
    /// Flags.
    pub flags: Flags,
    /// The compass calibration.
    pub calibration: CalibrationStatus,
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
    /// Pitch over the step, rad.
    pub pitch_rad: f64,
    /// Roll over the step, rad.
    pub roll_rad: f64,
    /// Redundancy number at the step, %.
    pub redundancy_pct: f64,
    /// Seconds since the last gyro bias update, at the step.
    pub since_bias_update_s: f64,
    /// Largest azimuth error the disturbance detection would miss, rad.
    pub undetectable_azimuth_rad: f64,
    /// RMS rotation rate across the vertical over the last strides, rad/s.
    pub tilt_rate_radps: f64,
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

/// Redundancy number of the azimuth, Table 1 of the paper (shared with
/// navigation, which re-evaluates it per step).
pub use pns_paper::redundancy_pct;

#[cfg(test)]
mod tests {
    use super::*;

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
        let bad = HeadingSettings {
            compass_residual_deg: f64::NAN,
            ..HeadingSettings::default()
        };
        assert!(bad.validate().is_err());
    }
}
