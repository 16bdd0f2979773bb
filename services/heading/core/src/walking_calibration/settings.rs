//! Settings of the calibration while walking, and their ranges.

/// Settings of the calibration while walking.
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[cfg_attr(feature = "serde", serde(deny_unknown_fields, default))]
#[derive(documented::DocumentedFields)]
pub struct WalkingCalibrationSettings {
    /// Learn the hard iron and the horizontal scale from ordinary walking
    /// while no static calibration (a turn on the spot, the profile's) is
    /// in use.
    pub enabled: bool,
    /// 1-sigma per horizontal axis of the hard iron of an uncalibrated unit
    /// of this class, µT (a belt unit: up to ±20 µT, sigma 12).
    pub hard_iron_prior_ut: f64,
    /// 1-sigma of each horizontal soft-iron term (two scales, one cross
    /// term) of an uncalibrated unit, %.
    pub soft_iron_prior_pct: f64,
    /// Noise of one step window's mean horizontal field about the model
    /// (tilt errors of walking, sensor noise), µT.
    pub window_noise_ut: f64,
    /// How long a gyro bias error stays the same, s: the relative azimuth's
    /// drift between windows grows with it.
    pub bias_correlation_s: f64,
    /// 1-sigma of the horizontal intensity about the World Magnetic
    /// Model's, %: local anomalies outdoors, and inside a building (steel,
    /// reinforced concrete) the field is commonly 15-25 % weaker or
    /// stronger than the model's (the IPIN museum: 28-43 µT for 49).
    pub field_sigma_pct: f64,
    /// The fit counts as calibrated once the azimuth sigma it gives is
    /// below this at every heading, degrees.
    pub calibrated_sigma_deg: f64,
    /// Innovation test of a window (χ², two degrees of freedom; 13.8 is
    /// 99.9 %).
    pub gate_chi2: f64,
    /// Largest departure of a window's vertical field from its running
    /// reference, µT: beyond it the window is disturbed.
    pub vertical_threshold_ut: f64,
    /// Largest change of the raw horizontal field from one window to the
    /// next while the gyro turned less than 3°, µT: beyond it the field,
    /// not the unit, moved (a steel structure, a car).
    pub steady_threshold_ut: f64,
    /// Windows refused in a row after which the fit starts over.
    pub max_refusals: u32,
}

impl Default for WalkingCalibrationSettings {
    fn default() -> Self {
        Self {
            enabled: true,
            hard_iron_prior_ut: 12.0,
            soft_iron_prior_pct: 5.0,
            window_noise_ut: 0.7,
            bias_correlation_s: 60.0,
            field_sigma_pct: 15.0,
            calibrated_sigma_deg: 1.5,
            gate_chi2: 13.8,
            vertical_threshold_ut: 3.0,
            steady_threshold_ut: 1.5,
            max_refusals: 30,
        }
    }
}

impl WalkingCalibrationSettings {
    /// Checks every range.
    pub fn validate(&self) -> Result<(), crate::SettingsError> {
        self.validate_model()?;
        self.validate_tests()
    }

    /// The prior and the noise model.
    fn validate_model(&self) -> Result<(), crate::SettingsError> {
        check(
            "walking_calibration.hard_iron_prior_ut",
            self.hard_iron_prior_ut,
            0.1,
            500.0,
            "0.1..500",
        )?;
        check(
            "walking_calibration.soft_iron_prior_pct",
            self.soft_iron_prior_pct,
            0.1,
            50.0,
            "0.1..50",
        )?;
        check(
            "walking_calibration.window_noise_ut",
            self.window_noise_ut,
            0.01,
            20.0,
            "0.01..20",
        )?;
        check(
            "walking_calibration.bias_correlation_s",
            self.bias_correlation_s,
            1.0,
            3600.0,
            "1..3600",
        )?;
        check(
            "walking_calibration.field_sigma_pct",
            self.field_sigma_pct,
            0.1,
            100.0,
            "0.1..100",
        )?;
        Ok(())
    }

    /// What the fit's tests judge by.
    fn validate_tests(&self) -> Result<(), crate::SettingsError> {
        check(
            "walking_calibration.calibrated_sigma_deg",
            self.calibrated_sigma_deg,
            0.1,
            30.0,
            "0.1..30",
        )?;
        check(
            "walking_calibration.gate_chi2",
            self.gate_chi2,
            2.0,
            1000.0,
            "2..1000",
        )?;
        check(
            "walking_calibration.vertical_threshold_ut",
            self.vertical_threshold_ut,
            0.1,
            100.0,
            "0.1..100",
        )?;
        check(
            "walking_calibration.steady_threshold_ut",
            self.steady_threshold_ut,
            0.1,
            100.0,
            "0.1..100",
        )?;
        if self.max_refusals == 0 {
            return Err(crate::SettingsError::OutOfRange(
                "walking_calibration.max_refusals",
                ">= 1",
            ));
        }
        Ok(())
    }
}

/// `value` within [low, high], or the setting `name` is out of `range`.
fn check(
    name: &'static str,
    value: f64,
    low: f64,
    high: f64,
    range: &'static str,
) -> Result<(), crate::SettingsError> {
    if value >= low && value <= high {
        Ok(())
    } else {
        Err(crate::SettingsError::OutOfRange(name, range))
    }
}
