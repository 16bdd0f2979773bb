//! The paper's reliability indicators (§4): the redundancy number of the
//! azimuth (Table 1), the planimetric and altimetric indicators of the
//! position (Table 2) with their time logic, and the external reliability:
//! the east/north effect of the largest disturbance that stays under the
//! detection threshold, accumulated since the last absolute fix (Figure 8).

/// Redundancy number of the azimuth, Table 1 (heading computes it per
/// sample; navigation re-evaluates it per step with what it knows of the
/// inputs' health and its own GNSS course).
pub use pns_heading_core::redundancy_pct;

/// Table 2, satellites: a recent satellite position gives 50 %, none 0 %.
pub const SATELLITE_PCT: f64 = 50.0;
/// Table 2, altimetry: the barometer calibrated at a known point (or by
/// GNSS) within the validity interval gives 50 %; after it, 0 %.
pub const BAROMETER_PCT: f64 = 50.0;
/// Table 2, planimetry: a calibrated step model gives 50 %.
pub const CALIBRATED_STEP_MODEL_PCT: f64 = 50.0;
/// An uncalibrated (population) step model: half the credit of a calibrated one.
pub const UNCALIBRATED_STEP_MODEL_PCT: f64 = 25.0;

/// What the position's reliability is computed from.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ReliabilityInputs {
    /// A GNSS position was fused within the recent interval.
    pub satellites: bool,
    /// A GNSS height was fused within the recent interval.
    pub satellite_height: bool,
    /// The step model is calibrated for this person (profile or GNSS).
    pub step_model_calibrated: bool,
    /// The redundancy number of the azimuth (Table 1), %.
    pub azimuth_redundancy_pct: f64,
    /// The barometer was calibrated (known point or GNSS) within its validity interval.
    pub barometer_calibrated: bool,
    /// Heading and its inputs are trustworthy (no degraded process, no input gap).
    pub dead_reckoning_trusted: bool,
    /// The barometer input is trustworthy.
    pub barometer_trusted: bool,
}

/// Planimetric indicator, Table 2: the satellite part plus the dead
/// reckoning part, which needs both a distance and an azimuth and so is
/// the lesser of the step model's and the azimuth's (Table 1) percentages.
/// In dead reckoning with a calibrated model and a valid compass without a
/// recent bias update: 0 % + min(50 %, 50 %) = 50 %.
pub fn planimetric_pct(r: &ReliabilityInputs) -> f64 {
    let satellites = if r.satellites { SATELLITE_PCT } else { 0.0 };
    let step_model = if r.step_model_calibrated {
        CALIBRATED_STEP_MODEL_PCT
    } else {
        UNCALIBRATED_STEP_MODEL_PCT
    };
    let dead_reckoning = if r.dead_reckoning_trusted {
        step_model.min(r.azimuth_redundancy_pct.clamp(0.0, 100.0))
    } else {
        0.0
    };
    (satellites + dead_reckoning).min(100.0)
}

/// Altimetric indicator, Table 2: the satellite height part plus the
/// barometer part (50 % while its calibration is recent, then 0 % since
/// atmospheric variation no longer permits a reliable absolute altitude).
pub fn altimetric_pct(r: &ReliabilityInputs) -> f64 {
    let satellites = if r.satellite_height {
        SATELLITE_PCT
    } else {
        0.0
    };
    let barometer = if r.barometer_calibrated && r.barometer_trusted {
        BAROMETER_PCT
    } else {
        0.0
    };
    (satellites + barometer).min(100.0)
}

/// External reliability (Figure 8): each step walked with an azimuth
/// error below the detection threshold displaces the track perpendicular
/// to the walk by `length · δ`. The worst case adds these effects per axis
/// (a disturbance's sign is unknown), since the last absolute fix.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct ExternalReliability {
    east_m: f64,
    north_m: f64,
}

impl ExternalReliability {
    /// Adds a step of `length_m` along `azimuth_rad` whose azimuth could be
    /// wrong by up to `undetectable_rad` without being detected.
    pub fn add_step(&mut self, length_m: f64, azimuth_rad: f64, undetectable_rad: f64) {
        let delta = if undetectable_rad.is_finite() {
            undetectable_rad.abs()
        } else {
            0.0
        };
        if !(length_m.is_finite() && azimuth_rad.is_finite()) {
            return;
        }
        // d/dα of L·(sin α, cos α) is L·(cos α, −sin α).
        let (s, c) = azimuth_rad.sin_cos();
        self.east_m += (length_m * delta * c).abs();
        self.north_m += (length_m * delta * s).abs();
    }

    /// An absolute fix: the accumulated effect is bounded by the fix again.
    pub fn reset(&mut self) {
        *self = Self::default();
    }

    /// East component, m.
    pub fn east_m(&self) -> f64 {
        self.east_m
    }

    /// North component, m.
    pub fn north_m(&self) -> f64 {
        self.north_m
    }

    /// Horizontal effect, m.
    pub fn horizontal_m(&self) -> f64 {
        self.east_m.hypot(self.north_m)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn dr() -> ReliabilityInputs {
        ReliabilityInputs {
            satellites: false,
            satellite_height: false,
            step_model_calibrated: true,
            azimuth_redundancy_pct: redundancy_pct(false, false, false),
            barometer_calibrated: true,
            dead_reckoning_trusted: true,
            barometer_trusted: true,
        }
    }

    #[test]
    fn table_1_every_row() {
        assert_eq!(redundancy_pct(true, false, false), 0.0);
        assert_eq!(redundancy_pct(true, true, false), 25.0);
        assert_eq!(redundancy_pct(false, false, false), 50.0);
        assert_eq!(redundancy_pct(false, true, false), 75.0);
        // +25 % added to each case with a GPS azimuth.
        assert_eq!(redundancy_pct(true, false, true), 25.0);
        assert_eq!(redundancy_pct(true, true, true), 50.0);
        assert_eq!(redundancy_pct(false, false, true), 75.0);
        assert_eq!(redundancy_pct(false, true, true), 100.0);
    }

    #[test]
    fn table_2_dead_reckoning_solution_is_50_and_50() {
        // No satellite 0 %, calibrated step model 50 %, compass valid but
        // no recent bias update 50 %: planimetry 50 %; barometer calibrated
        // at a known point 50 %: altimetry 50 %.
        assert_eq!(planimetric_pct(&dr()), 50.0);
        assert_eq!(altimetric_pct(&dr()), 50.0);
    }

    #[test]
    fn table_2_no_satellite_row_contributes_nothing_and_satellites_add_50() {
        let with = ReliabilityInputs {
            satellites: true,
            satellite_height: true,
            ..dr()
        };
        assert_eq!(planimetric_pct(&with), 100.0);
        assert_eq!(altimetric_pct(&with), 100.0);
        let none = ReliabilityInputs {
            barometer_calibrated: false,
            ..dr()
        };
        assert_eq!(altimetric_pct(&none), 0.0);
    }

    #[test]
    fn table_2_altimetry_falls_to_zero_when_the_calibration_is_old() {
        let old = ReliabilityInputs {
            barometer_calibrated: false,
            ..dr()
        };
        assert_eq!(altimetric_pct(&old), 0.0);
    }

    #[test]
    fn table_2_step_model_and_azimuth_bound_the_dead_reckoning_part() {
        let uncalibrated = ReliabilityInputs {
            step_model_calibrated: false,
            ..dr()
        };
        assert_eq!(planimetric_pct(&uncalibrated), 25.0);
        let disturbed = ReliabilityInputs {
            azimuth_redundancy_pct: redundancy_pct(true, true, false),
            ..dr()
        };
        assert_eq!(planimetric_pct(&disturbed), 25.0);
        let lost = ReliabilityInputs {
            azimuth_redundancy_pct: redundancy_pct(true, false, false),
            ..dr()
        };
        assert_eq!(planimetric_pct(&lost), 0.0);
        let untrusted = ReliabilityInputs {
            dead_reckoning_trusted: false,
            barometer_trusted: false,
            ..dr()
        };
        assert_eq!(planimetric_pct(&untrusted), 0.0);
        assert_eq!(altimetric_pct(&untrusted), 0.0);
    }

    #[test]
    fn external_reliability_hand_computed() {
        // 10 steps of 0.8 m north with a 2° undetectable error, then 5 steps
        // of 0.6 m east with 4°, then 5 steps of 0.7 m at 225° with 3°.
        let mut er = ExternalReliability::default();
        for _ in 0..10 {
            er.add_step(0.8, 0.0, 2f64.to_radians());
        }
        for _ in 0..5 {
            er.add_step(0.6, 90f64.to_radians(), 4f64.to_radians());
        }
        for _ in 0..5 {
            er.add_step(0.7, 225f64.to_radians(), 3f64.to_radians());
        }
        // North walk moves the track east: 10·0.8·2° = 0.27925 m east.
        // East walk moves it north: 5·0.6·4° = 0.20944 m.
        // 225° walk: 5·0.7·3°·cos45° = 0.12958 m on each axis.
        let east = 8.0 * 2f64.to_radians() + 3.5 * 3f64.to_radians() * 0.5f64.sqrt();
        let north = 3.0 * 4f64.to_radians() + 3.5 * 3f64.to_radians() * 0.5f64.sqrt();
        assert!((er.east_m() - east).abs() < 1e-9, "{}", er.east_m());
        assert!((er.north_m() - north).abs() < 1e-9, "{}", er.north_m());
        assert!((er.east_m() - 0.408_83).abs() < 1e-4);
        assert!((er.north_m() - 0.339_02).abs() < 1e-4);
        assert!((er.horizontal_m() - east.hypot(north)).abs() < 1e-12);
        er.reset();
        assert_eq!(er.horizontal_m(), 0.0);
    }
}
