//! The paper's reliability indicators (§4): the redundancy number of the
//! azimuth (Table 1), the planimetric and altimetric indicators of the
//! position (Table 2) with their time logic, and the external reliability:
//! the east/north effect of the largest disturbance that stays under the
//! detection threshold, accumulated since the last absolute fix (Figure 8).

use crate::gnss::GnssRecency;
use crate::{AzimuthMode, NavSettings, StepInput, Trust};

/// The paper's tables, shared with heading: Table 1 (the redundancy number
/// of the azimuth, which heading computes per sample and navigation
/// re-evaluates per step with what it knows of the inputs' health and its
/// own GNSS course) and Table 2 (the position's indicators).
pub use pns_paper::{
    BAROMETER_PCT, CALIBRATED_STEP_MODEL_PCT, ReliabilityInputs, SATELLITE_PCT,
    UNCALIBRATED_STEP_MODEL_PCT, altimetric_pct, planimetric_pct, redundancy_pct,
};

/// The paper's indicators of one step.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct StepIndicators {
    /// Redundancy number of the azimuth (Table 1), %.
    pub redundancy_pct: f64,
    /// Planimetric reliability (Table 2), %.
    pub planimetric_pct: f64,
    /// Altimetric reliability (Table 2), %.
    pub altimetric_pct: f64,
}

/// What the position's state says about a step, for Table 2.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct PositionStatus {
    /// What of GNSS is recent.
    pub gnss: GnssRecency,
    /// The step scale's 1-sigma (fraction).
    pub scale_sigma: f64,
    /// The barometer's calibration is still valid.
    pub barometer_calibrated: bool,
}

/// Tables 1 and 2 at `step`: Table 1 from what the heading says about it,
/// re-evaluated with the inputs' health (`trust`) and GNSS's course.
pub(crate) fn at_step(
    settings: &NavSettings,
    step: &StepInput,
    trust: Trust,
    status: &PositionStatus,
) -> StepIndicators {
    let disturbed = step.disturbed
        || matches!(
            step.mode,
            AzimuthMode::GyroBridge | AzimuthMode::Initialising
        );
    let recent_bias = step.since_bias_update_s.is_finite()
        && step.since_bias_update_s >= 0.0
        && step.since_bias_update_s <= settings.recent_bias_update_s
        && step.mode != AzimuthMode::Initialising;
    let gnss_azimuth = step.mode == AzimuthMode::Gnss || status.gnss.course;
    let redundancy = if trust.heading {
        redundancy_pct(disturbed, recent_bias, gnss_azimuth)
    } else {
        redundancy_pct(true, false, gnss_azimuth)
    };
    let inputs = ReliabilityInputs {
        satellites: status.gnss.fix,
        satellite_height: status.gnss.height,
        step_model_calibrated: settings.step_model.calibrated
            || status.scale_sigma <= settings.step_model.calibrated_scale_sigma_pct / 100.0,
        azimuth_redundancy_pct: redundancy,
        barometer_calibrated: status.barometer_calibrated,
        dead_reckoning_trusted: trust.heading,
        barometer_trusted: trust.baro,
    };
    StepIndicators {
        redundancy_pct: redundancy,
        planimetric_pct: planimetric_pct(&inputs),
        altimetric_pct: altimetric_pct(&inputs),
    }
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
