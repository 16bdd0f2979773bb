//! Every knob of the walk simulator, in human units, with realistic
//! defaults and `validate()`.

use super::SimError;
use crate::variation::UnitVariation;

/// Everything the simulator can be told. `Default` is a realistic belt-worn
/// MEMS unit on an average adult walker near Lausanne.
#[derive(Debug, Clone, PartialEq)]
#[cfg_attr(
    feature = "serde",
    derive(serde::Serialize, serde::Deserialize),
    serde(deny_unknown_fields, default)
)]
#[derive(documented::DocumentedFields)]
pub struct SimSettings {
    /// IMU (accelerometer, gyroscope, magnetometer) sample rate, Hz. Default 100.
    pub rate_hz: f64,
    /// Rate of the rows the truth writer writes to truth.csv, Hz. Default 10.
    pub truth_rate_hz: f64,
    /// Latitude of the start point, degrees. Default 46.5191 (Lausanne).
    pub reference_lat_deg: f64,
    /// Longitude of the start point, degrees. Default 6.5668.
    pub reference_lon_deg: f64,
    /// Height of the start point (waist of the walker), metres. Default 400.
    pub reference_alt_m: f64,
    /// Route shape: standstills, calibration turn, scenario sizes.
    pub route: RouteSettings,
    /// The walker: speed, cadence, variability, impacts, sway (speed and
    /// cadence drawn per seed while `variation.enabled`).
    pub gait: GaitSettings,
    /// How the unit sits on the belt (pitch and roll drawn per seed while `variation.enabled`).
    pub mounting: MountingSettings,
    /// Gyroscope errors (turn-on bias and scale factors drawn by `variation` while enabled).
    pub gyro: GyroSettings,
    /// Accelerometer errors.
    pub accel: AccelSettings,
    /// Earth field, environment disturbances and magnetometer errors (hard
    /// iron, soft iron and misalignment drawn per seed while `variation.enabled`).
    pub mag: MagSettings,
    /// Barometer.
    pub baro: BaroSettings,
    /// GNSS receiver (sigmas and correlation time drawn per seed while `variation.enabled`).
    pub gnss: GnssSettings,
    /// Sensor temperature.
    pub temperature: TemperatureSettings,
    /// A unit, walker and GNSS receiver of their own for every seed.
    pub variation: UnitVariation,
}

impl Default for SimSettings {
    fn default() -> Self {
        Self {
            rate_hz: 100.0,
            truth_rate_hz: 10.0,
            reference_lat_deg: 46.5191,
            reference_lon_deg: 6.5668,
            reference_alt_m: 400.0,
            route: RouteSettings::default(),
            gait: GaitSettings::default(),
            mounting: MountingSettings::default(),
            gyro: GyroSettings::default(),
            accel: AccelSettings::default(),
            mag: MagSettings::default(),
            baro: BaroSettings::default(),
            gnss: GnssSettings::default(),
            temperature: TemperatureSettings::default(),
            variation: UnitVariation::default(),
        }
    }
}

/// Route shape. The scenario fixes the layout; these fix its sizes.
#[derive(Debug, Clone, PartialEq)]
#[cfg_attr(
    feature = "serde",
    derive(serde::Serialize, serde::Deserialize),
    serde(deny_unknown_fields, default)
)]
#[derive(documented::DocumentedFields)]
pub struct RouteSettings {
    /// Standing still at the start, s. Default 10.
    pub start_standstill_s: f64,
    /// Standing still at the end, s. Default 5.
    pub end_standstill_s: f64,
    /// Two slow clockwise 360° turns on the spot after the first standstill
    /// (a compass calibration). Default true.
    pub calibration_turn: bool,
    /// Plateau rate of a calibration turn, °/s. Default 25.
    pub calibration_turn_rate_dps: f64,
    /// Pause after each calibration turn, s. Default 3.
    pub calibration_pause_s: f64,
    /// Laps of the stadium track. Default 3.
    pub stadium_laps: u32,
    /// Length of each straight of the track, m. Default 84.39.
    pub stadium_straight_m: f64,
    /// Radius of the bends, m. Default 36.80: the lane-1 measuring line, 0.30 m
    /// outside the 36.50 m kerb, which makes a lap exactly 400 m.
    pub stadium_radius_m: f64,
    /// Scale of the urban street legs (1 ≈ 1.33 km out and back). Default 1.
    pub urban_scale: f64,
    /// Scale of the indoor corridor legs. Default 1.
    pub indoor_scale: f64,
    /// Path length of a walking 90° street corner (curvature is a smooth
    /// bump, peak twice the mean), m. Default 2.6 (≈2 s, peak ≈90 °/s).
    pub corner_length_m: f64,
    /// Path length of a walking U-turn, m. Default 3.4.
    pub uturn_length_m: f64,
    /// Stair rise (height per step), m. Default 0.17.
    pub stair_rise_m: f64,
    /// Stair going (horizontal advance per step), m. Default 0.28.
    pub stair_going_m: f64,
    /// Steps of the indoor staircase (one floor). Default 18.
    pub indoor_stair_steps: u32,
    /// Waits at the urban walk's six street crossings (three out, three
    /// back), s; 0 walks through. Default all 0; `[sim.variation]` draws
    /// them per walker.
    pub urban_crossing_waits_s: [f64; URBAN_CROSSINGS],
}

/// Street crossings of the urban walk where its walker may wait: the ends
/// of the three streets before a corner, out and back.
pub const URBAN_CROSSINGS: usize = 6;

impl Default for RouteSettings {
    fn default() -> Self {
        Self {
            start_standstill_s: 10.0,
            end_standstill_s: 5.0,
            calibration_turn: true,
            calibration_turn_rate_dps: 25.0,
            calibration_pause_s: 3.0,
            stadium_laps: 3,
            stadium_straight_m: 84.39,
            stadium_radius_m: 36.80,
            urban_scale: 1.0,
            indoor_scale: 1.0,
            corner_length_m: 2.6,
            uturn_length_m: 3.4,
            stair_rise_m: 0.17,
            stair_going_m: 0.28,
            indoor_stair_steps: 18,
            urban_crossing_waits_s: [0.0; URBAN_CROSSINGS],
        }
    }
}

/// The walker.
#[derive(Debug, Clone, PartialEq)]
#[cfg_attr(
    feature = "serde",
    derive(serde::Serialize, serde::Deserialize),
    serde(deny_unknown_fields, default)
)]
#[derive(documented::DocumentedFields)]
pub struct GaitSettings {
    /// Slowest leg speed, m/s (drawn uniformly per leg). Default 1.2.
    pub speed_min_mps: f64,
    /// Fastest leg speed, m/s. Default 1.6.
    pub speed_max_mps: f64,
    /// Cadence at the middle speed, steps per second. Default 1.8.
    pub cadence_hz: f64,
    /// Cadence ∝ (speed / middle speed)^exponent; the rest of a speed change
    /// goes into the step length. Default 0.5.
    pub cadence_speed_exponent: f64,
    /// Step-to-step duration variability (1σ), % of the step duration. Default 3.
    pub step_duration_std_pct: f64,
    /// Step-to-step length variability (1σ), % of the step length. Default 3.
    pub step_length_std_pct: f64,
    /// Left/right difference of the step length and duration (one foot's
    /// steps this much longer and slower than the other's, at the same
    /// speed), %. Default 0; `[sim.variation]` draws it per walker.
    pub step_asymmetry_pct: f64,
    /// Step-to-step variability of the acceleration amplitude (1σ), %. Default 10.
    pub amplitude_std_pct: f64,
    /// Left/right difference of the vertical and forward impacts, %. Default 5.
    pub left_right_asymmetry_pct: f64,
    /// Scale of the vertical gait acceleration: 1 makes level walking rise
    /// and fall by the pendulum's excursion (`leg_length_m`, `pendulum_k`),
    /// about a +4 m/s² heel strike at the usual step. Default 1.
    pub vertical_scale: f64,
    /// Leg length of the walker, m: the waist vaults over the stance leg
    /// as an inverted pendulum of this length, and rises and falls by
    /// `l − √(l² − (L/2K)²)` over a level step of length L. Default 0.90.
    pub leg_length_m: f64,
    /// The walker's K in that excursion: the step's length over the chord
    /// the pendulum sweeps (the double support adds to it). Default 1.25.
    pub pendulum_k: f64,
    /// Scale of the forward gait acceleration. Default 1.
    pub forward_scale: f64,
    /// Scale of the lateral gait acceleration. Default 1.
    pub lateral_scale: f64,
    /// Cadence going up stairs, steps per second. Default 1.5.
    pub stairs_up_cadence_hz: f64,
    /// Cadence going down stairs, steps per second. Default 1.7.
    pub stairs_down_cadence_hz: f64,
    /// Rate of the small steps in place while turning on the spot, Hz. Default 1.0.
    pub turn_step_rate_hz: f64,
    /// Speed in a street corner relative to the leg speed. Default 0.9.
    pub corner_speed_factor: f64,
    /// Speed in a U-turn relative to the leg speed. Default 0.7.
    pub uturn_speed_factor: f64,
    /// Hip yaw sway amplitude at stride frequency, degrees. Default 4.
    pub yaw_sway_deg: f64,
    /// Hip roll sway amplitude at stride frequency, degrees. Default 3.
    pub roll_sway_deg: f64,
    /// Hip pitch sway amplitude at step frequency, degrees. Default 2.
    pub pitch_sway_deg: f64,
    /// Postural sway while standing (always present, masked when walking), degrees. Default 0.2.
    pub standing_sway_deg: f64,
    /// Fraction of the balance lean atan(a_c/g) into walking turns (0 = upright). Default 0.5.
    pub turn_lean: f64,
    /// Pitch change of the pelvis while walking compared with standing,
    /// degrees (negative = leaning forward). Default -1.0.
    pub walking_pitch_deg: f64,
}

impl Default for GaitSettings {
    fn default() -> Self {
        Self {
            speed_min_mps: 1.2,
            speed_max_mps: 1.6,
            cadence_hz: 1.8,
            cadence_speed_exponent: 0.5,
            step_duration_std_pct: 3.0,
            step_length_std_pct: 3.0,
            step_asymmetry_pct: 0.0,
            amplitude_std_pct: 10.0,
            left_right_asymmetry_pct: 5.0,
            vertical_scale: 1.0,
            leg_length_m: 0.90,
            pendulum_k: 1.25,
            forward_scale: 1.0,
            lateral_scale: 1.0,
            stairs_up_cadence_hz: 1.5,
            stairs_down_cadence_hz: 1.7,
            turn_step_rate_hz: 1.0,
            corner_speed_factor: 0.9,
            uturn_speed_factor: 0.7,
            yaw_sway_deg: 4.0,
            roll_sway_deg: 3.0,
            pitch_sway_deg: 2.0,
            standing_sway_deg: 0.2,
            turn_lean: 0.5,
            walking_pitch_deg: -1.0,
        }
    }
}

/// Constant attitude of the unit relative to the walker (added to the
/// yaw/pitch/roll of the walking frame).
#[derive(Debug, Clone, PartialEq)]
#[cfg_attr(
    feature = "serde",
    derive(serde::Serialize, serde::Deserialize),
    serde(deny_unknown_fields, default)
)]
#[derive(documented::DocumentedFields)]
pub struct MountingSettings {
    /// Pitch offset (nose up positive), degrees. Default 2.0.
    pub pitch_deg: f64,
    /// Roll offset (right side down positive), degrees. Default -3.0.
    pub roll_deg: f64,
    /// Yaw of the unit's x axis relative to the walking direction, degrees
    /// (clockwise positive). Default 0.
    pub yaw_misalignment_deg: f64,
}

impl Default for MountingSettings {
    fn default() -> Self {
        Self {
            pitch_deg: 2.0,
            roll_deg: -3.0,
            yaw_misalignment_deg: 0.0,
        }
    }
}

/// Gyroscope error model: ω_meas = (I + M)·ω + b(t) + n, with M diagonal
/// scale-factor errors plus cross-axis terms, b = turn-on offset +
/// first-order Gauss–Markov + temperature coefficient, n white.
#[derive(Debug, Clone, PartialEq)]
#[cfg_attr(
    feature = "serde",
    derive(serde::Serialize, serde::Deserialize),
    serde(deny_unknown_fields, default)
)]
#[derive(documented::DocumentedFields)]
pub struct GyroSettings {
    /// White-noise density, °/s/√Hz (per-sample σ = density·√rate). Default 0.01.
    pub noise_density_dps_per_rthz: f64,
    /// Turn-on bias (1σ per axis, drawn from the seed), °/s. Default 0.3.
    pub turn_on_bias_std_dps: f64,
    /// Stationary σ of the Gauss–Markov bias, °/s. Default 0.05.
    pub bias_instability_dps: f64,
    /// Correlation time of the Gauss–Markov bias, s. Default 600.
    pub bias_tau_s: f64,
    /// Scale-factor error (1σ per axis, drawn from the seed), %. Default 1.
    pub scale_factor_std_pct: f64,
    /// Cross-axis sensitivity (1σ per term, drawn from the seed), %. Default 0.2.
    pub cross_axis_std_pct: f64,
    /// Bias change per °C away from the start temperature, °/s/°C. Default 0.005.
    pub temperature_coeff_dps_per_c: f64,
    /// Add the Earth's rotation (15 °/h) to the true rate. Default true.
    pub earth_rate: bool,
}

impl Default for GyroSettings {
    fn default() -> Self {
        Self {
            noise_density_dps_per_rthz: 0.01,
            turn_on_bias_std_dps: 0.3,
            bias_instability_dps: 0.05,
            bias_tau_s: 600.0,
            scale_factor_std_pct: 1.0,
            cross_axis_std_pct: 0.2,
            temperature_coeff_dps_per_c: 0.005,
            earth_rate: true,
        }
    }
}

/// Accelerometer error model: f_meas = f + b + n.
#[derive(Debug, Clone, PartialEq)]
#[cfg_attr(
    feature = "serde",
    derive(serde::Serialize, serde::Deserialize),
    serde(deny_unknown_fields, default)
)]
#[derive(documented::DocumentedFields)]
pub struct AccelSettings {
    /// White noise per sample (1σ), m/s². Default 0.02.
    pub noise_mps2: f64,
    /// Constant bias (1σ per axis, drawn from the seed), m/s². Default 0.02.
    pub bias_std_mps2: f64,
}

impl Default for AccelSettings {
    fn default() -> Self {
        Self {
            noise_mps2: 0.02,
            bias_std_mps2: 0.02,
        }
    }
}

/// Magnetic field and magnetometer. Measurement model (body frame FRD):
/// `m_meas = soft_iron · Mᵀ · m_body + hard_iron + noise`, where `m_body`
/// is the Earth field plus the environment dipoles rotated into the body
/// and M the rotation of the magnetometer axes against the accelerometer
/// and gyro axes (`misalignment_deg`, identity by default). A calibration
/// recovers exactly `soft_iron` (symmetric by default) and `hard_iron`; a
/// misalignment is only observable with attitude information (it is what
/// the paper's "dynamic calibration" pitch/roll corrections absorb).
#[derive(Debug, Clone, PartialEq)]
#[cfg_attr(
    feature = "serde",
    derive(serde::Serialize, serde::Deserialize),
    serde(deny_unknown_fields, default)
)]
#[derive(documented::DocumentedFields)]
pub struct MagSettings {
    /// Total intensity of the Earth field, µT. Default 47.5.
    pub intensity_ut: f64,
    /// Inclination (dip, down positive), degrees. Default 63.
    pub inclination_deg: f64,
    /// Declination (east of true north positive), degrees. Default 2.5.
    pub declination_deg: f64,
    /// Hard iron: body-frame offset added after the soft iron, µT. Default (8, -5, 3).
    pub hard_iron_ut: [f64; 3],
    /// Soft iron: 3×3 matrix, rows, applied to the body-frame field.
    /// Default a few % scale and ~2 % cross terms, symmetric.
    pub soft_iron: [[f64; 3]; 3],
    /// Rotation of the magnetometer axes relative to the body axes, as
    /// (roll, pitch, yaw) degrees. Default (0, 0, 0).
    pub misalignment_deg: [f64; 3],
    /// White noise per sample and axis (1σ), µT. Default 0.3.
    pub noise_ut: f64,
    /// Place the scenario's magnetic dipoles (cars, pillars...). Default true.
    pub disturbances: bool,
    /// Scale of every dipole moment. Default 1.
    pub disturbance_scale: f64,
    /// Seed of the dipole layout (the place, not the run). Default 1.
    pub environment_seed: u64,
}

impl Default for MagSettings {
    fn default() -> Self {
        Self {
            intensity_ut: 47.5,
            inclination_deg: 63.0,
            declination_deg: 2.5,
            hard_iron_ut: [8.0, -5.0, 3.0],
            soft_iron: [
                [1.03, 0.02, -0.01],
                [0.02, 0.97, 0.015],
                [-0.01, 0.015, 1.01],
            ],
            misalignment_deg: [0.0; 3],
            noise_ut: 0.3,
            disturbances: true,
            disturbance_scale: 1.0,
            environment_seed: 1,
        }
    }
}

/// Barometer: p = 101325·(1 − 2.25577e-5·h)^5.25588 Pa at h = reference
/// height + up, plus drift and white noise.
#[derive(Debug, Clone, PartialEq)]
#[cfg_attr(
    feature = "serde",
    derive(serde::Serialize, serde::Deserialize),
    serde(deny_unknown_fields, default)
)]
#[derive(documented::DocumentedFields)]
pub struct BaroSettings {
    /// Produce pressure samples. Default true.
    pub enabled: bool,
    /// Sample rate, Hz. Default 25.
    pub rate_hz: f64,
    /// White noise (1σ), Pa. Default 3.
    pub noise_pa: f64,
    /// Linear drift (weather, sensor), Pa per hour. Default 0.
    pub drift_pa_per_h: f64,
}

impl Default for BaroSettings {
    fn default() -> Self {
        Self {
            enabled: true,
            rate_hz: 25.0,
            noise_pa: 3.0,
            drift_pa_per_h: 0.0,
        }
    }
}

/// GNSS receiver. Horizontal error = σ_h·(Gauss–Markov, unit variance) +
/// white + multipath bursts in streets; the reported `hacc_m` is the honest
/// horizontal RMS error √(σ_h² + σ_white²) (with a little jitter) and
/// admits only a share of a burst's error, as receivers do; `vacc_m` =
/// `vertical_factor`·hacc.
#[derive(Debug, Clone, PartialEq)]
#[cfg_attr(
    feature = "serde",
    derive(serde::Serialize, serde::Deserialize),
    serde(deny_unknown_fields, default)
)]
#[derive(documented::DocumentedFields)]
pub struct GnssSettings {
    /// Produce fixes where the scenario has sky. Default true.
    pub enabled: bool,
    /// Fix rate, Hz. Default 1.
    pub rate_hz: f64,
    /// Horizontal RMS of the correlated error under open sky, m. Default 2.
    pub open_sky_sigma_m: f64,
    /// Horizontal RMS of the correlated error in streets, m. Default 5.
    pub urban_sigma_m: f64,
    /// Horizontal RMS of the white error, m. Default 0.5.
    pub white_sigma_m: f64,
    /// Correlation time of the position error, s. Default 30.
    pub correlation_time_s: f64,
    /// Vertical error and vacc relative to the horizontal. Default 1.5.
    pub vertical_factor: f64,
    /// Report speed and course over ground with each fix; false gives
    /// positions only (speed and course NaN, as many receivers' logs). Default true.
    pub velocity: bool,
    /// Velocity noise per horizontal axis (1σ), m/s. Default 0.1.
    pub speed_noise_mps: f64,
    /// Jitter of the reported accuracy (1σ), %. Default 10.
    pub hacc_jitter_pct: f64,
    /// Time without fixes after leaving an outage, s. Default 5.
    pub reacquisition_s: f64,
    /// Multipath bursts per minute in streets (a reflection off a facade
    /// pulls the fixes aside for a while); 0: none. Default 0.5.
    pub multipath_per_min: f64,
    /// Largest error a burst adds at its peak, m; each burst's peak is
    /// uniform in half of this to all of it, in a random direction. Default 12.
    pub multipath_error_m: f64,
    /// Mean duration of a burst, s (each uniform in half to 1.5 times
    /// it); the error rises and falls as a half sine. Default 20.
    pub multipath_duration_s: f64,
    /// Share of a burst's error the reported hacc admits (receivers see
    /// a reflection only in part). Default 0.5.
    pub multipath_hacc_share: f64,
}

impl Default for GnssSettings {
    fn default() -> Self {
        Self {
            enabled: true,
            rate_hz: 1.0,
            open_sky_sigma_m: 2.0,
            urban_sigma_m: 5.0,
            white_sigma_m: 0.5,
            correlation_time_s: 30.0,
            vertical_factor: 1.5,
            velocity: true,
            speed_noise_mps: 0.1,
            hacc_jitter_pct: 10.0,
            reacquisition_s: 5.0,
            multipath_per_min: 0.5,
            multipath_error_m: 12.0,
            multipath_duration_s: 20.0,
            multipath_hacc_share: 0.5,
        }
    }
}

/// Sensor temperature: start + warm-up·(1 − e^(−t/τ)) + white noise.
#[derive(Debug, Clone, PartialEq)]
#[cfg_attr(
    feature = "serde",
    derive(serde::Serialize, serde::Deserialize),
    serde(deny_unknown_fields, default)
)]
#[derive(documented::DocumentedFields)]
pub struct TemperatureSettings {
    /// Temperature at the start, °C. Default 25.
    pub start_c: f64,
    /// Warm-up on the body, °C (approached exponentially). Default 2.
    pub warmup_c: f64,
    /// Warm-up time constant, s. Default 600.
    pub warmup_tau_s: f64,
    /// White noise of the reading (1σ), °C. Default 0.05.
    pub noise_c: f64,
}

impl Default for TemperatureSettings {
    fn default() -> Self {
        Self {
            start_c: 25.0,
            warmup_c: 2.0,
            warmup_tau_s: 600.0,
            noise_c: 0.05,
        }
    }
}

/// Checks one value: finite and inside `[min, max]`.
pub(crate) fn in_range(name: &'static str, value: f64, min: f64, max: f64) -> Result<(), SimError> {
    if value.is_finite() && value >= min && value <= max {
        Ok(())
    } else {
        Err(SimError::InvalidSetting {
            name,
            reason: format!("{value} is outside [{min}, {max}]"),
        })
    }
}

/// Checks one value: finite and strictly above `min`, at most `max`.
fn above(name: &'static str, value: f64, min: f64, max: f64) -> Result<(), SimError> {
    if value.is_finite() && value > min && value <= max {
        Ok(())
    } else {
        Err(SimError::InvalidSetting {
            name,
            reason: format!("{value} is outside ({min}, {max}]"),
        })
    }
}

impl SimSettings {
    /// Rejects values no walk or sensor could have (negative rates, zero
    /// cadence, NaN, a singular soft-iron matrix...), naming the field.
    pub fn validate(&self) -> Result<(), SimError> {
        let (lo, hi) = pns_acquisition_core::checks::SUPPORTED_RATE_HZ;
        in_range("rate_hz", self.rate_hz, lo, hi)?;
        above("truth_rate_hz", self.truth_rate_hz, 0.0, self.rate_hz)?;
        in_range("reference_lat_deg", self.reference_lat_deg, -85.0, 85.0)?;
        in_range("reference_lon_deg", self.reference_lon_deg, -180.0, 180.0)?;
        in_range("reference_alt_m", self.reference_alt_m, -500.0, 9000.0)?;
        self.route.validate()?;
        self.gait.validate()?;
        self.mounting.validate()?;
        self.gyro.validate()?;
        self.accel.validate()?;
        self.mag.validate()?;
        self.baro.validate(self.rate_hz)?;
        self.gnss.validate(self.rate_hz)?;
        self.temperature.validate()?;
        self.variation.validate()
    }
}

impl RouteSettings {
    fn validate(&self) -> Result<(), SimError> {
        for wait in self.urban_crossing_waits_s {
            in_range("route.urban_crossing_waits_s", wait, 0.0, 600.0)?;
        }
        in_range(
            "route.start_standstill_s",
            self.start_standstill_s,
            0.0,
            3600.0,
        )?;
        in_range("route.end_standstill_s", self.end_standstill_s, 0.0, 3600.0)?;
        above(
            "route.calibration_turn_rate_dps",
            self.calibration_turn_rate_dps,
            0.0,
            180.0,
        )?;
        in_range(
            "route.calibration_pause_s",
            self.calibration_pause_s,
            0.0,
            600.0,
        )?;
        if self.stadium_laps == 0 || self.stadium_laps > 100 {
            return Err(SimError::InvalidSetting {
                name: "route.stadium_laps",
                reason: format!("{} is outside [1, 100]", self.stadium_laps),
            });
        }
        above(
            "route.stadium_straight_m",
            self.stadium_straight_m,
            0.0,
            1000.0,
        )?;
        in_range("route.stadium_radius_m", self.stadium_radius_m, 5.0, 1000.0)?;
        in_range("route.urban_scale", self.urban_scale, 0.1, 10.0)?;
        in_range("route.indoor_scale", self.indoor_scale, 0.3, 10.0)?;
        in_range("route.corner_length_m", self.corner_length_m, 0.5, 50.0)?;
        in_range("route.uturn_length_m", self.uturn_length_m, 1.0, 50.0)?;
        in_range("route.stair_rise_m", self.stair_rise_m, 0.05, 0.3)?;
        in_range("route.stair_going_m", self.stair_going_m, 0.15, 0.6)?;
        if self.indoor_stair_steps < 2 || self.indoor_stair_steps > 200 {
            return Err(SimError::InvalidSetting {
                name: "route.indoor_stair_steps",
                reason: format!("{} is outside [2, 200]", self.indoor_stair_steps),
            });
        }
        Ok(())
    }
}

impl GaitSettings {
    fn validate(&self) -> Result<(), SimError> {
        in_range("gait.speed_min_mps", self.speed_min_mps, 0.3, 3.0)?;
        in_range(
            "gait.speed_max_mps",
            self.speed_max_mps,
            self.speed_min_mps,
            3.0,
        )?;
        in_range("gait.cadence_hz", self.cadence_hz, 0.5, 3.5)?;
        in_range(
            "gait.cadence_speed_exponent",
            self.cadence_speed_exponent,
            0.0,
            1.0,
        )?;
        in_range(
            "gait.step_duration_std_pct",
            self.step_duration_std_pct,
            0.0,
            15.0,
        )?;
        in_range(
            "gait.step_length_std_pct",
            self.step_length_std_pct,
            0.0,
            15.0,
        )?;
        in_range(
            "gait.step_asymmetry_pct",
            self.step_asymmetry_pct,
            0.0,
            20.0,
        )?;
        in_range("gait.amplitude_std_pct", self.amplitude_std_pct, 0.0, 30.0)?;
        in_range(
            "gait.left_right_asymmetry_pct",
            self.left_right_asymmetry_pct,
            0.0,
            50.0,
        )?;
        in_range("gait.vertical_scale", self.vertical_scale, 0.0, 5.0)?;
        in_range("gait.leg_length_m", self.leg_length_m, 0.4, 1.6)?;
        in_range("gait.pendulum_k", self.pendulum_k, 0.8, 2.0)?;
        in_range("gait.forward_scale", self.forward_scale, 0.0, 5.0)?;
        in_range("gait.lateral_scale", self.lateral_scale, 0.0, 5.0)?;
        in_range(
            "gait.stairs_up_cadence_hz",
            self.stairs_up_cadence_hz,
            0.5,
            3.0,
        )?;
        in_range(
            "gait.stairs_down_cadence_hz",
            self.stairs_down_cadence_hz,
            0.5,
            3.0,
        )?;
        in_range("gait.turn_step_rate_hz", self.turn_step_rate_hz, 0.3, 3.0)?;
        in_range(
            "gait.corner_speed_factor",
            self.corner_speed_factor,
            0.3,
            1.5,
        )?;
        in_range("gait.uturn_speed_factor", self.uturn_speed_factor, 0.3, 1.5)?;
        in_range("gait.yaw_sway_deg", self.yaw_sway_deg, 0.0, 20.0)?;
        in_range("gait.roll_sway_deg", self.roll_sway_deg, 0.0, 20.0)?;
        in_range("gait.pitch_sway_deg", self.pitch_sway_deg, 0.0, 20.0)?;
        in_range("gait.standing_sway_deg", self.standing_sway_deg, 0.0, 5.0)?;
        in_range("gait.turn_lean", self.turn_lean, 0.0, 1.5)?;
        in_range(
            "gait.walking_pitch_deg",
            self.walking_pitch_deg,
            -20.0,
            20.0,
        )
    }
}

impl MountingSettings {
    fn validate(&self) -> Result<(), SimError> {
        in_range("mounting.pitch_deg", self.pitch_deg, -45.0, 45.0)?;
        in_range("mounting.roll_deg", self.roll_deg, -45.0, 45.0)?;
        in_range(
            "mounting.yaw_misalignment_deg",
            self.yaw_misalignment_deg,
            -180.0,
            180.0,
        )
    }
}

impl GyroSettings {
    fn validate(&self) -> Result<(), SimError> {
        in_range(
            "gyro.noise_density_dps_per_rthz",
            self.noise_density_dps_per_rthz,
            0.0,
            1.0,
        )?;
        in_range(
            "gyro.turn_on_bias_std_dps",
            self.turn_on_bias_std_dps,
            0.0,
            10.0,
        )?;
        in_range(
            "gyro.bias_instability_dps",
            self.bias_instability_dps,
            0.0,
            5.0,
        )?;
        above("gyro.bias_tau_s", self.bias_tau_s, 0.0, 1e7)?;
        in_range(
            "gyro.scale_factor_std_pct",
            self.scale_factor_std_pct,
            0.0,
            10.0,
        )?;
        in_range(
            "gyro.cross_axis_std_pct",
            self.cross_axis_std_pct,
            0.0,
            10.0,
        )?;
        in_range(
            "gyro.temperature_coeff_dps_per_c",
            self.temperature_coeff_dps_per_c,
            -1.0,
            1.0,
        )
    }
}

impl AccelSettings {
    fn validate(&self) -> Result<(), SimError> {
        in_range("accel.noise_mps2", self.noise_mps2, 0.0, 2.0)?;
        in_range("accel.bias_std_mps2", self.bias_std_mps2, 0.0, 2.0)
    }
}

impl MagSettings {
    fn validate(&self) -> Result<(), SimError> {
        in_range("mag.intensity_ut", self.intensity_ut, 10.0, 100.0)?;
        in_range("mag.inclination_deg", self.inclination_deg, -89.0, 89.0)?;
        in_range("mag.declination_deg", self.declination_deg, -180.0, 180.0)?;
        for value in self.hard_iron_ut {
            in_range("mag.hard_iron_ut", value, -1000.0, 1000.0)?;
        }
        for row in self.soft_iron {
            for value in row {
                in_range("mag.soft_iron", value, -2.0, 2.0)?;
            }
        }
        let det = nalgebra::Matrix3::from(self.soft_iron)
            .transpose()
            .determinant();
        if !(0.2..=5.0).contains(&det) {
            return Err(SimError::InvalidSetting {
                name: "mag.soft_iron",
                reason: format!("determinant {det} is outside [0.2, 5] (singular or mirrored)"),
            });
        }
        for value in self.misalignment_deg {
            in_range("mag.misalignment_deg", value, -10.0, 10.0)?;
        }
        in_range("mag.noise_ut", self.noise_ut, 0.0, 20.0)?;
        in_range("mag.disturbance_scale", self.disturbance_scale, 0.0, 100.0)
    }
}

impl BaroSettings {
    fn validate(&self, imu_rate_hz: f64) -> Result<(), SimError> {
        above("baro.rate_hz", self.rate_hz, 0.0, imu_rate_hz)?;
        in_range("baro.noise_pa", self.noise_pa, 0.0, 100.0)?;
        in_range("baro.drift_pa_per_h", self.drift_pa_per_h, -1000.0, 1000.0)
    }
}

impl GnssSettings {
    fn validate(&self, imu_rate_hz: f64) -> Result<(), SimError> {
        above("gnss.rate_hz", self.rate_hz, 0.0, imu_rate_hz.min(20.0))?;
        in_range("gnss.open_sky_sigma_m", self.open_sky_sigma_m, 0.0, 100.0)?;
        in_range("gnss.urban_sigma_m", self.urban_sigma_m, 0.0, 200.0)?;
        in_range("gnss.white_sigma_m", self.white_sigma_m, 0.0, 100.0)?;
        if self.open_sky_sigma_m + self.white_sigma_m <= 0.0 {
            return Err(SimError::InvalidSetting {
                name: "gnss.white_sigma_m",
                reason: "open-sky and white errors cannot both be zero (hacc would be 0)".into(),
            });
        }
        above("gnss.correlation_time_s", self.correlation_time_s, 0.0, 1e6)?;
        in_range("gnss.vertical_factor", self.vertical_factor, 0.5, 10.0)?;
        in_range("gnss.speed_noise_mps", self.speed_noise_mps, 0.0, 5.0)?;
        in_range("gnss.hacc_jitter_pct", self.hacc_jitter_pct, 0.0, 30.0)?;
        in_range("gnss.multipath_per_min", self.multipath_per_min, 0.0, 10.0)?;
        in_range("gnss.multipath_error_m", self.multipath_error_m, 0.0, 200.0)?;
        above(
            "gnss.multipath_duration_s",
            self.multipath_duration_s,
            0.0,
            600.0,
        )?;
        in_range(
            "gnss.multipath_hacc_share",
            self.multipath_hacc_share,
            0.0,
            1.0,
        )?;
        in_range("gnss.reacquisition_s", self.reacquisition_s, 0.0, 600.0)
    }
}

impl TemperatureSettings {
    fn validate(&self) -> Result<(), SimError> {
        in_range("temperature.start_c", self.start_c, -40.0, 85.0)?;
        in_range("temperature.warmup_c", self.warmup_c, -40.0, 40.0)?;
        above("temperature.warmup_tau_s", self.warmup_tau_s, 0.0, 1e7)?;
        in_range("temperature.noise_c", self.noise_c, 0.0, 5.0)
    }
}
