//! Step length models, calibrated per person: the paper's *calibrated step
//! model* on step frequency and acceleration variance,
//! `L = a·f + b·var + c`, and Weinberg's `L = K·(a_max − a_min)^¼` as an
//! alternative. Features are averaged over the last two steps (one stride)
//! so the left/right asymmetry of a gait does not alternate the length.

use crate::{SettingsError, check_each, check_within, named};

/// Which step length model.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[cfg_attr(feature = "serde", serde(rename_all = "lowercase"))]
pub enum StepModelKind {
    /// `L = a·f + b·var + c` (the paper's calibrated step model).
    #[default]
    Linear,
    /// Weinberg: `L = K·(peak-to-peak vertical specific force)^¼`.
    Weinberg,
    /// Every step `constant_length_m` long (the naive baseline: no model).
    Constant,
}

/// Step length model and its uncertainty (the `[navigation.step_model]`
/// section; `pns calibrate steps` writes it into the user profile).
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[cfg_attr(feature = "serde", serde(deny_unknown_fields, default))]
#[derive(documented::DocumentedFields)]
pub struct StepModelSettings {
    /// Which model (`linear`, `weinberg` or `constant`).
    pub model: StepModelKind,
    /// Linear model: metres per hertz of step frequency (default 0.35).
    pub frequency_m_per_hz: f64,
    /// Linear model: metres per (m/s²)² of vertical acceleration variance (default 0).
    pub variance_m_per_m2ps4: f64,
    /// Linear model: constant, m (default 0.12; with the defaults 0.75 m at 1.8 Hz).
    pub offset_m: f64,
    /// Weinberg constant K, m per (m/s²)^¼ (default 0.48).
    pub weinberg_k: f64,
    /// Constant model: the length of every step, m (default 0.7).
    pub constant_length_m: f64,
    /// Step frequency assumed for the first step of a walk, Hz (default 1.8).
    pub default_frequency_hz: f64,
    /// The model was calibrated for this person (by `pns calibrate steps`).
    pub calibrated: bool,
    /// 1-sigma of the random part of one step length, % of the length (default 5).
    pub random_sigma_pct: f64,
    /// 1-sigma of the model's scale for an uncalibrated person, % (default 8).
    pub uncalibrated_scale_sigma_pct: f64,
    /// 1-sigma of the model's scale once calibrated, % (default 2).
    pub calibrated_scale_sigma_pct: f64,
    /// Horizontal length of a step on stairs (one tread), m (default 0.30).
    pub stair_length_m: f64,
}

impl Default for StepModelSettings {
    fn default() -> Self {
        Self {
            model: StepModelKind::Linear,
            frequency_m_per_hz: 0.35,
            variance_m_per_m2ps4: 0.0,
            offset_m: 0.12,
            weinberg_k: 0.48,
            constant_length_m: 0.7,
            default_frequency_hz: 1.8,
            calibrated: false,
            random_sigma_pct: 5.0,
            uncalibrated_scale_sigma_pct: 8.0,
            calibrated_scale_sigma_pct: 2.0,
            stair_length_m: 0.30,
        }
    }
}

impl StepModelSettings {
    /// Checks every range.
    pub fn validate(&self) -> Result<(), SettingsError> {
        use SettingsError::OutOfRange;
        let finite = [
            self.frequency_m_per_hz,
            self.variance_m_per_m2ps4,
            self.offset_m,
        ]
        .iter()
        .all(|v| v.is_finite() && v.abs() < 10.0);
        if !finite {
            return Err(OutOfRange(
                "step_model.frequency_m_per_hz/variance_m_per_m2ps4/offset_m",
                "finite, |v| < 10",
            ));
        }
        let nominal = self.frequency_m_per_hz * self.default_frequency_hz + self.offset_m;
        if self.model == StepModelKind::Linear && !(nominal > 0.1 && nominal < 2.5) {
            return Err(OutOfRange(
                "step_model (linear length at default_frequency_hz)",
                "0.1..2.5 m",
            ));
        }
        let (name, expected) = ("step_model.weinberg_k", "0.05..2");
        check_within(self.weinberg_k, (0.05, 2.0), name, expected)?;
        let (name, expected) = ("step_model.constant_length_m", "0.1..2.5 m");
        check_within(self.constant_length_m, (0.1, 2.5), name, expected)?;
        let (name, expected) = ("step_model.default_frequency_hz", "0.3..4 Hz");
        check_within(self.default_frequency_hz, (0.3, 4.0), name, expected)?;
        check_each(
            &named!(self, "step_model.": random_sigma_pct, uncalibrated_scale_sigma_pct,
                calibrated_scale_sigma_pct),
            |v| v > 0.0 && v < 50.0,
            "0 < % < 50",
        )?;
        let (name, expected) = ("step_model.stair_length_m", "0.1..1 m");
        check_within(self.stair_length_m, (0.1, 1.0), name, expected)?;
        Ok(())
    }

    /// 1-sigma of the scale in use, as a fraction.
    pub fn scale_sigma(&self) -> f64 {
        if self.calibrated {
            self.calibrated_scale_sigma_pct / 100.0
        } else {
            self.uncalibrated_scale_sigma_pct / 100.0
        }
    }
}

/// The features of one step the models use (stride-averaged).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StepFeatures {
    /// Step frequency, Hz.
    pub frequency_hz: f64,
    /// Variance of the vertical specific force, (m/s²)².
    pub variance_m2ps4: f64,
    /// Peak-to-peak vertical specific force, m/s².
    pub peak_to_peak_mps2: f64,
}

/// Length of a step with `features` under `settings`, m (before any scale).
pub fn model_length(settings: &StepModelSettings, features: &StepFeatures) -> f64 {
    let length = match settings.model {
        StepModelKind::Linear => {
            settings.frequency_m_per_hz * features.frequency_hz
                + settings.variance_m_per_m2ps4 * features.variance_m2ps4
                + settings.offset_m
        }
        StepModelKind::Weinberg => {
            settings.weinberg_k * features.peak_to_peak_mps2.max(0.0).powf(0.25)
        }
        StepModelKind::Constant => settings.constant_length_m,
    };
    if length.is_finite() {
        length.clamp(0.05, 2.5)
    } else {
        0.05
    }
}

/// Turns raw per-step features into stride-averaged ones, with fallbacks
/// for the first step of a walk and for non-finite inputs.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct FeatureSmoother {
    previous: Option<StepFeatures>,
    last_frequency_hz: Option<f64>,
}

impl FeatureSmoother {
    /// The smoothed features of a step. `duration_s` is 0 for the first
    /// step of a walking bout. The bool is false when an input was not usable.
    pub fn features(
        &mut self,
        settings: &StepModelSettings,
        duration_s: f64,
        variance_m2ps4: f64,
        peak_to_peak_mps2: f64,
    ) -> (StepFeatures, bool) {
        let mut valid = true;
        let raw_frequency = if duration_s.is_finite() && duration_s > 0.0 {
            Some((1.0 / duration_s).clamp(0.3, 4.0))
        } else {
            if !duration_s.is_finite() {
                valid = false;
            }
            None
        };
        let frequency = raw_frequency
            .or(self.last_frequency_hz)
            .unwrap_or(settings.default_frequency_hz);
        let ok = |v: f64| (0.0..1e4).contains(&v);
        let prev = self.previous;
        let variance = if ok(variance_m2ps4) {
            variance_m2ps4
        } else {
            valid = false;
            prev.map_or(0.0, |p| p.variance_m2ps4)
        };
        let ptp = if ok(peak_to_peak_mps2) {
            peak_to_peak_mps2
        } else {
            valid = false;
            prev.map_or(0.0, |p| p.peak_to_peak_mps2)
        };
        let current = StepFeatures {
            frequency_hz: frequency,
            variance_m2ps4: variance,
            peak_to_peak_mps2: ptp,
        };
        // A stride (two steps) averages the left and the right step; the
        // first step of a bout has no partner.
        let smoothed = match (prev, raw_frequency) {
            (Some(p), Some(_)) => StepFeatures {
                frequency_hz: 2.0 / (1.0 / p.frequency_hz + 1.0 / frequency),
                variance_m2ps4: 0.5 * (p.variance_m2ps4 + variance),
                peak_to_peak_mps2: 0.5 * (p.peak_to_peak_mps2 + ptp),
            },
            _ => current,
        };
        self.previous = raw_frequency.map(|_| current);
        if raw_frequency.is_some() {
            self.last_frequency_hz = Some(frequency);
        } else {
            // The first step of a bout: the next one pairs with it.
            self.previous = Some(current);
        }
        (smoothed, valid)
    }
}

/// Why a calibration cannot be computed.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum CalibrationError {
    /// Too few steps to calibrate on.
    #[error("too few steps to calibrate ({0}; at least 20 needed)")]
    TooFewSteps(usize),
    /// The distance is not positive and finite.
    #[error("the known distance must be positive, got {0} m")]
    BadDistance(f64),
    /// The resulting model is outside the plausible range.
    #[error("the calibrated model is implausible (scale {0:.3} of the current one)")]
    Implausible(f64),
}

/// Calibrates `settings` so that the steps of a walk of known length sum
/// to `distance_m`: one known distance fixes the person's scale, so every
/// coefficient of the model is multiplied by `distance / modelled distance`.
/// `features` are the stride-averaged features of the walking steps.
pub fn calibrate_to_distance(
    settings: &StepModelSettings,
    features: &[StepFeatures],
    distance_m: f64,
) -> Result<StepModelSettings, CalibrationError> {
    if !(distance_m.is_finite() && distance_m > 0.0) {
        return Err(CalibrationError::BadDistance(distance_m));
    }
    if features.len() < 20 {
        return Err(CalibrationError::TooFewSteps(features.len()));
    }
    let modelled: f64 = features.iter().map(|f| model_length(settings, f)).sum();
    let scale = distance_m / modelled;
    if !(scale > 0.4 && scale < 2.5) {
        return Err(CalibrationError::Implausible(scale));
    }
    let mut out = *settings;
    out.frequency_m_per_hz *= scale;
    out.variance_m_per_m2ps4 *= scale;
    out.offset_m *= scale;
    out.weinberg_k *= scale;
    out.constant_length_m *= scale;
    out.calibrated = true;
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_abs_diff_eq;

    fn f(frequency_hz: f64) -> StepFeatures {
        StepFeatures {
            frequency_hz,
            variance_m2ps4: 2.0,
            peak_to_peak_mps2: 6.0,
        }
    }

    #[test]
    fn default_linear_model_gives_a_typical_step() {
        let s = StepModelSettings::default();
        assert!(s.validate().is_ok());
        assert_abs_diff_eq!(model_length(&s, &f(1.8)), 0.75, epsilon = 1e-9);
        assert!(model_length(&s, &f(2.2)) > model_length(&s, &f(1.6)));
    }

    #[test]
    fn weinberg_grows_with_the_fourth_root_of_the_bounce() {
        let s = StepModelSettings {
            model: StepModelKind::Weinberg,
            ..StepModelSettings::default()
        };
        let l = model_length(&s, &f(1.8));
        assert_abs_diff_eq!(l, 0.48 * 6f64.powf(0.25), epsilon = 1e-12);
    }

    #[test]
    fn the_constant_model_ignores_the_gait() {
        let s = StepModelSettings {
            model: StepModelKind::Constant,
            constant_length_m: 0.65,
            ..StepModelSettings::default()
        };
        assert!(s.validate().is_ok());
        assert_eq!(model_length(&s, &f(1.2)), 0.65);
        assert_eq!(model_length(&s, &f(2.4)), 0.65);
        let steps: Vec<_> = (0..40).map(|_| f(1.8)).collect();
        let c = calibrate_to_distance(&s, &steps, 28.0).unwrap();
        assert_abs_diff_eq!(c.constant_length_m, 0.7, epsilon = 1e-12);
        let bad = StepModelSettings {
            constant_length_m: 0.0,
            ..s
        };
        assert!(bad.validate().is_err());
    }

    #[test]
    fn a_known_distance_scales_the_model() {
        let s = StepModelSettings::default();
        let steps: Vec<_> = (0..100).map(|_| f(1.8)).collect();
        let c = calibrate_to_distance(&s, &steps, 80.0).unwrap();
        assert!(c.calibrated);
        let total: f64 = steps.iter().map(|x| model_length(&c, x)).sum();
        assert_abs_diff_eq!(total, 80.0, epsilon = 1e-9);
        assert!(calibrate_to_distance(&s, &steps[..5], 4.0).is_err());
        assert!(calibrate_to_distance(&s, &steps, f64::NAN).is_err());
        assert!(calibrate_to_distance(&s, &steps, 5.0).is_err());
    }

    #[test]
    fn a_stride_averages_left_and_right() {
        let s = StepModelSettings::default();
        let mut sm = FeatureSmoother::default();
        let (first, ok) = sm.features(&s, 0.0, 2.0, 5.0);
        assert!(ok);
        assert_eq!(first.frequency_hz, 1.8);
        let (a, _) = sm.features(&s, 0.5, 2.0, 5.0);
        let (b, _) = sm.features(&s, 0.6, 4.0, 5.0);
        assert_abs_diff_eq!(a.frequency_hz, 2.0 / (1.0 / 1.8 + 0.5), epsilon = 1e-9);
        assert_abs_diff_eq!(b.frequency_hz, 2.0 / 1.1, epsilon = 1e-9);
        assert_abs_diff_eq!(b.variance_m2ps4, 3.0, epsilon = 1e-9);
        let (_, ok) = sm.features(&s, f64::NAN, f64::NAN, 1.0);
        assert!(!ok);
    }
}
