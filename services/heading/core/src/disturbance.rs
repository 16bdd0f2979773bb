//! Magnetic disturbance detection, paper §3.1: the RMS of the field
//! magnitude over the last three steps against a threshold (3 µT), and the
//! rate of change of the compass against the gyroscope's. A third test —
//! the mean magnitude against the field learned in undisturbed stretches —
//! catches a stable but wrong field (a steel structure) that the first two
//! only see at its edges.
//!
//! The rate test's threshold is the paper's (a few degrees, for a belt-worn
//! unit) or three robust sigmas of the last half-minute's mismatches,
//! whichever is larger: a hand-held or swinging unit's compass sways by
//! more than that from one stride to the next in a clean field, and a
//! fixed threshold would call most of its walk disturbed. A disturbance is
//! a change against that spread (a 120-s steady field still shows at its
//! edges, and the magnitude tests do not adapt).

/// Disturbance detection settings.
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[cfg_attr(feature = "serde", serde(deny_unknown_fields, default))]
#[derive(documented::DocumentedFields)]
pub struct DisturbanceSettings {
    /// Threshold on the RMS of the field magnitude over the window, µT (paper: 3).
    pub rms_threshold_ut: f64,
    /// Steps in the RMS window (paper: 3).
    pub window_steps: usize,
    /// Threshold on |compass change − gyro change| over the rate window,
    /// degrees; at least: the test also allows three robust sigmas of the
    /// recent mismatches.
    pub rate_threshold_deg: f64,
    /// Steps in the rate window (2 = one stride, so hip sway cancels).
    pub rate_window_steps: usize,
    /// Threshold on |mean magnitude − learned magnitude|, µT; 0 disables the test.
    pub norm_threshold_ut: f64,
    /// Undisturbed steps averaged to learn the magnitude before the norm test applies.
    pub norm_learning_steps: u32,
    /// The Earth's field magnitude where the walk is, µT (World Magnetic
    /// Model at the reference position); 0: learn it from the first
    /// undisturbed steps instead.
    pub expected_field_ut: f64,
}

impl Default for DisturbanceSettings {
    fn default() -> Self {
        Self {
            rms_threshold_ut: 3.0,
            window_steps: 3,
            rate_threshold_deg: 6.0,
            rate_window_steps: 2,
            norm_threshold_ut: 6.0,
            norm_learning_steps: 20,
            expected_field_ut: 0.0,
        }
    }
}

impl DisturbanceSettings {
    /// Checks every range.
    pub fn validate(&self) -> Result<(), crate::SettingsError> {
        use crate::SettingsError::OutOfRange;
        if !(self.rms_threshold_ut > 0.0 && self.rms_threshold_ut <= 200.0) {
            return Err(OutOfRange(
                "disturbance.rms_threshold_ut",
                "0..200 µT (above 0)",
            ));
        }
        if !(1..=WINDOW_CAPACITY).contains(&self.window_steps)
            || !(1..=WINDOW_CAPACITY).contains(&self.rate_window_steps)
        {
            return Err(OutOfRange(
                "disturbance.window_steps/rate_window_steps",
                "1..=8",
            ));
        }
        if !(self.rate_threshold_deg > 0.0 && self.rate_threshold_deg <= 180.0) {
            return Err(OutOfRange(
                "disturbance.rate_threshold_deg",
                "0..180 degrees (above 0)",
            ));
        }
        if !(0.0..=200.0).contains(&self.norm_threshold_ut) {
            return Err(OutOfRange("disturbance.norm_threshold_ut", "0..200 µT"));
        }
        if !(self.expected_field_ut >= 0.0 && self.expected_field_ut < 200.0) {
            return Err(OutOfRange("disturbance.expected_field_ut", "0..200 µT"));
        }
        Ok(())
    }
}

const WINDOW_CAPACITY: usize = 8;

/// Per-step sums of the field magnitude and the azimuth changes.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
struct StepStats {
    n: f64,
    sum: f64,
    sum_sq: f64,
    compass_change: f64,
    gyro_change: f64,
}

/// Which tests fired.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct Verdict {
    /// Any test fired.
    pub disturbed: bool,
    /// RMS of the magnitude over the window, µT.
    pub rms_ut: f64,
    /// |compass change − gyro change| over the rate window, rad.
    pub rate_mismatch_rad: f64,
    /// |mean magnitude − learned magnitude|, µT (0 before learning).
    pub norm_deviation_ut: f64,
    /// The RMS test fired.
    pub by_rms: bool,
    /// The rate test fired.
    pub by_rate: bool,
    /// The magnitude test fired.
    pub by_norm: bool,
}

/// The detector; fed per sample (magnitude) and per step (azimuth changes).
#[derive(Debug, Clone)]
pub struct DisturbanceDetector {
    settings: DisturbanceSettings,
    current: StepStats,
    window: [StepStats; WINDOW_CAPACITY],
    filled: usize,
    head: usize,
    reference_ut: Option<f64>,
    learning_sum: f64,
    learning_steps: u32,
    verdict: Verdict,
    /// The last rate mismatches (signed), for their robust spread.
    mismatches: [f64; MISMATCH_HISTORY],
    mismatches_seen: usize,
}

/// Rate mismatches the robust spread is taken over (about half a minute of walking).
const MISMATCH_HISTORY: usize = 32;

impl DisturbanceDetector {
    /// A detector with `settings`.
    pub fn new(settings: DisturbanceSettings) -> Self {
        Self {
            settings,
            current: StepStats::default(),
            window: [StepStats::default(); WINDOW_CAPACITY],
            filled: 0,
            head: 0,
            reference_ut: (settings.expected_field_ut > 0.0).then_some(settings.expected_field_ut),
            learning_sum: 0.0,
            learning_steps: 0,
            verdict: Verdict::default(),
            mismatches: [0.0; MISMATCH_HISTORY],
            mismatches_seen: 0,
        }
    }

    /// The latest verdict.
    pub fn verdict(&self) -> Verdict {
        self.verdict
    }

    /// The learned undisturbed magnitude, µT.
    pub fn reference_ut(&self) -> Option<f64> {
        self.reference_ut
    }

    /// Sets the expected magnitude (World Magnetic Model), µT.
    pub fn set_expected_field(&mut self, field_ut: f64) {
        if field_ut.is_finite() && field_ut > 0.0 {
            self.settings.expected_field_ut = field_ut;
            self.reference_ut = Some(field_ut);
        }
    }

    /// Forgets the learned magnitude (after a calibration change); an
    /// expected field stays.
    pub fn relearn_reference(&mut self) {
        if self.settings.expected_field_ut > 0.0 {
            return;
        }
        self.reference_ut = None;
        self.learning_sum = 0.0;
        self.learning_steps = 0;
    }

    /// The field magnitude of one sample, µT.
    pub fn on_sample(&mut self, norm_ut: f64) {
        if norm_ut.is_finite() {
            self.current.n += 1.0;
            self.current.sum += norm_ut;
            self.current.sum_sq += norm_ut * norm_ut;
        }
    }

    /// Robust standard deviation of the recent rate mismatches (1.4826 ×
    /// their median absolute deviation), rad; 0 until the history is full.
    pub fn mismatch_spread(&self) -> f64 {
        if self.mismatches_seen < MISMATCH_HISTORY {
            return 0.0;
        }
        let mut v = self.mismatches;
        v.sort_by(f64::total_cmp);
        let median = (v[MISMATCH_HISTORY / 2 - 1] + v[MISMATCH_HISTORY / 2]) / 2.0;
        let mut dev = v.map(|x| (x - median).abs());
        dev.sort_by(f64::total_cmp);
        1.4826 * (dev[MISMATCH_HISTORY / 2 - 1] + dev[MISMATCH_HISTORY / 2]) / 2.0
    }

    fn last(&self, steps: usize) -> impl Iterator<Item = &StepStats> {
        let count = steps.min(self.filled);
        (0..count).filter_map(move |k| {
            let index = (self.head + WINDOW_CAPACITY - 1 - k) % WINDOW_CAPACITY;
            self.window.get(index)
        })
    }

    /// Closes a step: `compass_change_rad` and `gyro_change_rad` are the
    /// changes of the step-mean compass and gyro azimuths since the
    /// previous step. Returns the verdict over the windows ending here.
    pub fn on_step(&mut self, compass_change_rad: f64, gyro_change_rad: f64) -> Verdict {
        self.current.compass_change = compass_change_rad;
        self.current.gyro_change = gyro_change_rad;
        if let Some(slot) = self.window.get_mut(self.head) {
            *slot = self.current;
        }
        self.head = (self.head + 1) % WINDOW_CAPACITY;
        self.filled = (self.filled + 1).min(WINDOW_CAPACITY);
        self.current = StepStats::default();

        let s = &self.settings;
        let (n, sum, sum_sq) = self
            .last(s.window_steps)
            .fold((0.0, 0.0, 0.0), |(n, a, b), w| {
                (n + w.n, a + w.sum, b + w.sum_sq)
            });
        let mean = if n > 0.0 { sum / n } else { 0.0 };
        let rms_ut = if n > 1.0 {
            (sum_sq / n - mean * mean).max(0.0).sqrt()
        } else {
            0.0
        };
        let (dc, dg) = self
            .last(s.rate_window_steps)
            .fold((0.0, 0.0), |(c, g), w| {
                (c + w.compass_change, g + w.gyro_change)
            });
        let signed = crate::angles::wrap_pi(dc - dg);
        let rate_mismatch_rad = signed.abs();
        let norm_deviation_ut = self.reference_ut.map_or(0.0, |r| (mean - r).abs());
        let by_rms = rms_ut > s.rms_threshold_ut;
        let spread = self.mismatch_spread();
        if let Some(slot) = self
            .mismatches
            .get_mut(self.mismatches_seen % MISMATCH_HISTORY)
        {
            *slot = signed;
        }
        self.mismatches_seen += 1;
        let by_rate = rate_mismatch_rad > s.rate_threshold_deg.to_radians().max(3.0 * spread);
        let by_norm = s.norm_threshold_ut > 0.0 && norm_deviation_ut > s.norm_threshold_ut;
        self.verdict = Verdict {
            disturbed: by_rms || by_rate || by_norm,
            rms_ut,
            rate_mismatch_rad,
            norm_deviation_ut,
            by_rms,
            by_rate,
            by_norm,
        };
        if !self.verdict.disturbed && n > 0.0 {
            self.learn(mean);
        }
        self.verdict
    }

    fn learn(&mut self, mean_ut: f64) {
        if self.settings.expected_field_ut > 0.0 {
            return;
        }
        match self.reference_ut {
            Some(r) => self.reference_ut = Some(0.98 * r + 0.02 * mean_ut),
            None => {
                self.learning_sum += mean_ut;
                self.learning_steps += 1;
                if self.learning_steps >= self.settings.norm_learning_steps {
                    self.reference_ut = Some(self.learning_sum / f64::from(self.learning_steps));
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn step(d: &mut DisturbanceDetector, norms: &[f64], dc: f64, dg: f64) -> Verdict {
        for n in norms {
            d.on_sample(*n);
        }
        d.on_step(dc, dg)
    }

    #[test]
    fn a_stable_field_is_not_disturbed() {
        let mut d = DisturbanceDetector::new(DisturbanceSettings::default());
        for _ in 0..30 {
            let v = step(&mut d, &[47.0, 47.3, 46.8, 47.1], 0.01, 0.012);
            assert!(!v.disturbed, "{v:?}");
        }
        assert!((d.reference_ut().unwrap() - 47.05).abs() < 0.1);
    }

    #[test]
    fn a_varying_magnitude_over_three_steps_trips_the_rms_test() {
        let mut d = DisturbanceDetector::new(DisturbanceSettings::default());
        step(&mut d, &[47.0; 50], 0.0, 0.0);
        step(&mut d, &[50.0; 50], 0.0, 0.0);
        let v = step(&mut d, &[56.0; 50], 0.0, 0.0);
        // Three steps of 47, 50, 56 µT: RMS 3.7 µT > 3 µT.
        assert!(v.by_rms && v.disturbed, "{v:?}");
        assert!((v.rms_ut - 3.74).abs() < 0.05, "{v:?}");
    }

    #[test]
    fn a_compass_turning_without_the_gyro_trips_the_rate_test() {
        let mut d = DisturbanceDetector::new(DisturbanceSettings::default());
        step(&mut d, &[47.0; 50], 0.0, 0.0);
        let v = step(&mut d, &[47.0; 50], 8f64.to_radians(), 0.0);
        assert!(v.by_rate && !v.by_rms, "{v:?}");
        // A real turn moves both.
        let v = step(&mut d, &[47.0; 50], 0.5, 0.5);
        let v2 = step(&mut d, &[47.0; 50], 0.5, 0.5);
        assert!(v.by_rate, "the window still holds the mismatch: {v:?}");
        assert!(!v2.disturbed, "{v2:?}");
    }

    #[test]
    fn a_stable_but_wrong_field_trips_the_norm_test_once_learned() {
        let mut d = DisturbanceDetector::new(DisturbanceSettings::default());
        for _ in 0..25 {
            step(&mut d, &[47.0; 50], 0.0, 0.0);
        }
        for _ in 0..2 {
            step(&mut d, &[38.0; 50], 0.0, 0.0);
        }
        let v = step(&mut d, &[38.0; 50], 0.0, 0.0);
        assert!(v.by_norm && !v.by_rms, "{v:?}");
    }

    /// Rate windows of a compass whose window means are off by white
    /// errors of `sigma_deg`, the gyro exact: the share of windows the rate
    /// test flags once its history is full.
    fn false_alarms(d: &mut DisturbanceDetector, sigma_deg: f64, seed: u64) -> f64 {
        use rand::SeedableRng;
        use rand_distr::Distribution;
        let mut rng = rand_pcg::Pcg64::seed_from_u64(seed);
        let noise = rand_distr::Normal::new(0.0, sigma_deg.to_radians()).unwrap();
        let mut previous: f64 = noise.sample(&mut rng);
        let mut flagged = 0;
        for k in 0..240 {
            let error: f64 = noise.sample(&mut rng);
            let v = step(d, &[47.0; 50], error - previous, 0.0);
            previous = error;
            if k >= 40 && v.by_rate {
                flagged += 1;
            }
        }
        f64::from(flagged) / 200.0
    }

    #[test]
    fn the_rate_test_learns_how_noisy_the_compass_is_and_still_sees_a_disturbance() {
        // A hand-held unit's compass, 5° per window: a fixed 6° would flag
        // 40 % of the windows of a clean walk.
        let mut d = DisturbanceDetector::new(DisturbanceSettings::default());
        let share = false_alarms(&mut d, 5.0, 1);
        assert!(share < 0.06, "{:.0} % flagged", share * 100.0);
        let spread = d.mismatch_spread().to_degrees();
        assert!(
            (5.0..9.5).contains(&spread),
            "spread {spread:.1}° (√2·5° expected)"
        );
        // A field that turns the compass by 40° while the gyro does not.
        let v = step(&mut d, &[47.0; 50], 40f64.to_radians(), 0.0);
        assert!(v.by_rate, "{v:?}");

        // A belt unit's compass, 0.5° per window: the paper's 6° stays.
        let mut d = DisturbanceDetector::new(DisturbanceSettings::default());
        assert_eq!(false_alarms(&mut d, 0.5, 2), 0.0);
        let v = step(&mut d, &[47.0; 50], 8f64.to_radians(), 0.0);
        assert!(v.by_rate, "{v:?}");
    }
}
