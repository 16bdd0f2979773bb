//! What the heading and navigation cores share of the paper (Ladetto &
//! Merminod, §4): the redundancy number of the azimuth (Table 1), which
//! heading computes per sample and navigation re-evaluates per step, and
//! the planimetric and altimetric reliability of the position (Table 2),
//! which builds on it. Pure functions of flags: no state, no time, no I/O.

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

/// Table 2, satellites: a recent satellite position gives 50 %, none 0 %.
pub const SATELLITE_PCT: f64 = 50.0;
/// Table 2, altimetry: the barometer calibrated at a known point (or by
/// GNSS) within the validity interval gives 50 %; after it, 0 %.
pub const BAROMETER_PCT: f64 = 50.0;
/// Table 2, planimetry: a calibrated step model gives 50 %.
pub const CALIBRATED_STEP_MODEL_PCT: f64 = 50.0;
/// An uncalibrated (population) step model: half the credit of a calibrated one.
pub const UNCALIBRATED_STEP_MODEL_PCT: f64 = 25.0;

/// What the position's reliability (Table 2) is computed from.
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
    fn table_2_rows() {
        let dr = dr();
        // (inputs, planimetric %, altimetric %)
        let rows = [
            // No satellite 0 %, calibrated step model 50 %, compass valid
            // but no recent bias update 50 %: planimetry 50 %; barometer
            // calibrated at a known point 50 %: altimetry 50 %.
            (dr, 50.0, 50.0),
            // Satellites add 50 % to each.
            (
                ReliabilityInputs {
                    satellites: true,
                    satellite_height: true,
                    ..dr
                },
                100.0,
                100.0,
            ),
            // An old barometer calibration gives 0 %.
            (
                ReliabilityInputs {
                    barometer_calibrated: false,
                    ..dr
                },
                50.0,
                0.0,
            ),
            // The step model and the azimuth bound the dead reckoning part.
            (
                ReliabilityInputs {
                    step_model_calibrated: false,
                    ..dr
                },
                25.0,
                50.0,
            ),
            (
                ReliabilityInputs {
                    azimuth_redundancy_pct: redundancy_pct(true, true, false),
                    ..dr
                },
                25.0,
                50.0,
            ),
            (
                ReliabilityInputs {
                    azimuth_redundancy_pct: redundancy_pct(true, false, false),
                    ..dr
                },
                0.0,
                50.0,
            ),
            // Untrusted inputs count for nothing.
            (
                ReliabilityInputs {
                    dead_reckoning_trusted: false,
                    barometer_trusted: false,
                    ..dr
                },
                0.0,
                0.0,
            ),
        ];
        for (inputs, plan, alt) in rows {
            assert_eq!(planimetric_pct(&inputs), plan, "{inputs:?}");
            assert_eq!(altimetric_pct(&inputs), alt, "{inputs:?}");
        }
    }
}
