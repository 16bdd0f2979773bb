//! Standstill detection, for the bias initialisation of eq. (3.5): while
//! the unit does not rotate, the mean measured yaw rate is the bias.
//!
//! "Does not rotate" is judged on the low-passed angular-rate *vector* and
//! vertical specific force, not on their magnitudes: a hand holding a phone
//! trembles at several degrees per second about a still mean, and the
//! tremor averages out of the rate just as it does out of the filters.
/// Standstill detection settings.
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[cfg_attr(feature = "serde", serde(deny_unknown_fields, default))]
#[derive(documented::DocumentedFields)]
pub struct StandstillSettings {
    /// Largest smoothed angular rate (of the low-passed rate vector) of a unit at rest, °/s.
    pub gyro_threshold_dps: f64,
    /// Largest |smoothed vertical specific force − g| of a unit at rest, m/s².
    pub accel_threshold_mps2: f64,
    /// Least standstill that gives a bias, s.
    pub min_duration_s: f64,
    /// During a long standstill, a new bias every this many seconds.
    pub refresh_s: f64,
}

impl Default for StandstillSettings {
    fn default() -> Self {
        Self {
            gyro_threshold_dps: 3.0,
            accel_threshold_mps2: 0.25,
            min_duration_s: 2.0,
            refresh_s: 10.0,
        }
    }
}

impl StandstillSettings {
    /// Checks every range.
    pub fn validate(&self) -> Result<(), crate::SettingsError> {
        crate::check_positive_at_most(&[
            (
                self.gyro_threshold_dps,
                "standstill.gyro_threshold_dps",
                100.0,
                "0..100 deg/s (above 0)",
            ),
            (
                self.accel_threshold_mps2,
                "standstill.accel_threshold_mps2",
                10.0,
                "0..10 m/s² (above 0)",
            ),
            (
                self.min_duration_s,
                "standstill.min_duration_s",
                600.0,
                "0..600 s (above 0)",
            ),
            (
                self.refresh_s,
                "standstill.refresh_s",
                3600.0,
                "0..3600 s (above 0)",
            ),
        ])
    }
}

/// A bias measured at rest: the mean raw yaw rate over `samples`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RestBias {
    /// Mean raw yaw rate, rad/s.
    pub mean_rate_radps: f64,
    /// Samples averaged.
    pub samples: u64,
    /// Sigma of the mean from the spread of its half-second block means
    /// (batch means), rad/s; 0 with fewer than two blocks. White sensor
    /// noise alone gives about what σ_ω/√n does; a unit that is only
    /// nearly still (held in a hand, a body swaying) wanders slowly, its
    /// rate samples are correlated, and σ_ω/√n would claim a bias far
    /// better than the rest can tell.
    pub batch_sigma_radps: f64,
}

/// Length of one block of the batch means, s.
const BLOCK_S: f64 = 0.5;

/// Running sums of block means (batch means of correlated samples).
#[derive(Debug, Clone, Copy, Default)]
struct BatchMeans {
    block_sum: f64,
    block_count: u64,
    blocks: u64,
    mean_sum: f64,
    mean_square_sum: f64,
}

impl BatchMeans {
    fn add(&mut self, x: f64, samples_per_block: u64) {
        self.block_sum += x;
        self.block_count += 1;
        if self.block_count >= samples_per_block.max(1) {
            let m = self.block_sum / self.block_count as f64;
            self.blocks += 1;
            self.mean_sum += m;
            self.mean_square_sum += m * m;
            self.block_sum = 0.0;
            self.block_count = 0;
        }
    }

    /// Standard error of the mean of the complete blocks.
    fn sigma(&self) -> f64 {
        if self.blocks < 2 {
            return 0.0;
        }
        let k = self.blocks as f64;
        let mean = self.mean_sum / k;
        let variance = ((self.mean_square_sum - k * mean * mean) / (k - 1.0)).max(0.0);
        (variance / k).sqrt()
    }
}

/// Samples held back before they count: the smoothed detector notices the
/// start of a motion late, so the last half second of a standstill (and
/// the first, while the motion dies out) is not averaged.
const DELAY: usize = 50;
/// Samples skipped at the start of a standstill, while a turn or a step dies out.
const LEAD: usize = 100;

/// Detects standstill and averages the yaw rate meanwhile.
#[derive(Debug, Clone)]
pub struct StandstillDetector {
    settings: StandstillSettings,
    gyro_lp: [f64; 3],
    accel_lp: f64,
    still_since_ns: Option<u64>,
    delay: [f64; DELAY],
    delayed: usize,
    sum: f64,
    count: u64,
    batches: BatchMeans,
    last_emit_ns: u64,
    dt_s: f64,
}

impl Default for StandstillDetector {
    fn default() -> Self {
        Self::new(StandstillSettings::default())
    }
}

impl StandstillDetector {
    /// A detector with `settings`.
    pub fn new(settings: StandstillSettings) -> Self {
        Self {
            settings,
            gyro_lp: [0.0; 3],
            accel_lp: 0.0,
            still_since_ns: None,
            delay: [0.0; DELAY],
            delayed: 0,
            sum: 0.0,
            count: 0,
            batches: BatchMeans::default(),
            last_emit_ns: 0,
            dt_s: 0.01,
        }
    }

    /// True while the unit is at rest.
    pub fn still(&self) -> bool {
        self.still_since_ns.is_some()
    }

    fn estimate(&mut self, t_ns: u64) -> Option<RestBias> {
        self.still_since_ns?;
        // At the rate of this detector's samples: long enough once the
        // counted samples span min_duration_s.
        let span_s = self.count as f64 * self.dt_s;
        if span_s < self.settings.min_duration_s || self.count == 0 {
            return None;
        }
        self.last_emit_ns = t_ns;
        Some(RestBias {
            mean_rate_radps: self.sum / self.count as f64,
            samples: self.count,
            batch_sigma_radps: self.batches.sigma(),
        })
    }

    /// Feeds one sample: the angular rate (body frame), the vertical
    /// specific force above gravity and the raw yaw rate. Returns a rest
    /// bias when a standstill long enough ends, or every `refresh_s` during one.
    pub fn update(
        &mut self,
        t_ns: u64,
        gyro_radps: [f64; 3],
        up_accel_mps2: f64,
        yaw_rate_radps: f64,
        dt_s: f64,
    ) -> Option<RestBias> {
        let alpha = dt_s / (0.3 + dt_s);
        self.dt_s = 0.99 * self.dt_s + 0.01 * dt_s;
        for (lp, w) in self.gyro_lp.iter_mut().zip(gyro_radps) {
            *lp += (w - *lp) * alpha;
        }
        self.accel_lp += (up_accel_mps2 - self.accel_lp) * alpha;
        let threshold = self.settings.gyro_threshold_dps.to_radians();
        let rate = self.gyro_lp.iter().map(|w| w * w).sum::<f64>().sqrt();
        let at_rest = rate < threshold && self.accel_lp.abs() < self.settings.accel_threshold_mps2;
        match (at_rest, self.still_since_ns) {
            (true, None) => {
                self.still_since_ns = Some(t_ns);
                self.last_emit_ns = t_ns;
                self.sum = 0.0;
                self.count = 0;
                self.batches = BatchMeans::default();
                self.delayed = 0;
                None
            }
            (true, Some(_)) => {
                // Through the delay line: the sample that leaves it counts.
                let slot = self.delayed % DELAY;
                if self.delayed >= DELAY + LEAD
                    && let Some(old) = self.delay.get(slot)
                {
                    self.sum += old;
                    self.count += 1;
                    let per_block = (BLOCK_S / self.dt_s.max(1e-4)).round() as u64;
                    self.batches.add(*old, per_block);
                }
                if let Some(cell) = self.delay.get_mut(slot) {
                    *cell = yaw_rate_radps;
                }
                self.delayed += 1;
                if t_ns.saturating_sub(self.last_emit_ns) as f64 * 1e-9 >= self.settings.refresh_s {
                    self.estimate(t_ns)
                } else {
                    None
                }
            }
            (false, Some(_)) => {
                let estimate = self.estimate(t_ns);
                self.still_since_ns = None;
                estimate
            }
            (false, None) => None,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use core::f64::consts::PI;

    #[test]
    fn a_rest_period_gives_the_mean_rate_then_motion_ends_it() {
        let mut d = StandstillDetector::new(StandstillSettings::default());
        let mut estimates = Vec::new();
        for k in 0..700u64 {
            let t = k * 10_000_000;
            let moving = k >= 600;
            let (g, a) = if moving { (0.5, 2.0) } else { (0.003, 0.01) };
            if let Some(e) = d.update(
                t,
                [0.0, 0.0, g],
                a,
                0.003 + if k % 2 == 0 { 1e-3 } else { -1e-3 },
                0.01,
            ) {
                estimates.push(e);
            }
        }
        assert!(!d.still());
        let last = estimates.last().unwrap();
        assert!((last.mean_rate_radps - 0.003).abs() < 1e-4, "{estimates:?}");
        assert!(last.samples > 400);
    }

    #[test]
    fn a_short_pause_gives_nothing() {
        let mut d = StandstillDetector::new(StandstillSettings::default());
        let mut got = 0;
        for k in 0..300u64 {
            let moving = !(100..150).contains(&k);
            let (g, a) = if moving { (0.5, 2.0) } else { (0.0, 0.0) };
            got += usize::from(
                d.update(k * 10_000_000, [g, 0.0, 0.0], a, 0.0, 0.01)
                    .is_some(),
            );
        }
        assert_eq!(got, 0);
    }

    #[test]
    fn a_trembling_hand_is_at_rest_a_walk_is_not() {
        // Standing with a phone: 6 °/s and 0.3 m/s² of tremor at 6 Hz
        // about a 0.2 °/s bias; then walking: 30 °/s of sway at 0.9 Hz
        // and 3 m/s² of bounce at 1.8 Hz.
        let mut d = StandstillDetector::new(StandstillSettings::default());
        let bias = 0.2f64.to_radians();
        let mut estimates = Vec::new();
        for k in 0..1500u64 {
            let t = k as f64 * 0.01;
            let (w, a) = if k < 1000 {
                (
                    6f64.to_radians() * (2.0 * PI * 6.0 * t).sin(),
                    0.3 * (2.0 * PI * 6.0 * t).cos(),
                )
            } else {
                (
                    30f64.to_radians() * (2.0 * PI * 0.9 * t).sin(),
                    3.0 * (2.0 * PI * 1.8 * t).sin(),
                )
            };
            if let Some(e) = d.update(k * 10_000_000, [w, 0.5 * w, bias + w], a, bias + w, 0.01) {
                estimates.push(e);
            }
            if k == 900 {
                assert!(d.still());
            }
        }
        assert!(!d.still());
        let last = estimates.last().unwrap();
        assert!(
            (last.mean_rate_radps - bias).abs() < 0.05f64.to_radians(),
            "{estimates:?}"
        );
    }

    /// Feeds a 6-s rest at 100 Hz whose yaw rate is `rate(k)`; the last estimate.
    fn rest_with(rate: impl Fn(u64) -> f64) -> RestBias {
        let mut d = StandstillDetector::new(StandstillSettings::default());
        let mut last = None;
        for k in 0..700u64 {
            let moving = k >= 600;
            let (g, a) = if moving { (0.5, 2.0) } else { (0.003, 0.01) };
            if let Some(e) = d.update(k * 10_000_000, [0.0, 0.0, g], a, rate(k), 0.01) {
                last = Some(e);
            }
        }
        last.expect("a rest estimate")
    }

    #[test]
    fn white_noise_gives_a_batch_sigma_near_the_noise_over_root_n() {
        let noise = 0.01;
        // A deterministic, uncorrelated ±noise sequence (Weyl), mean 0.
        let rest = rest_with(|k| {
            if (k as f64 * 0.618_034).fract() < 0.5 {
                noise
            } else {
                -noise
            }
        });
        let white = noise / (rest.samples as f64).sqrt();
        assert!(
            rest.batch_sigma_radps < 2.5 * white,
            "{} against {white}",
            rest.batch_sigma_radps
        );
    }

    #[test]
    fn a_slowly_wandering_rest_says_its_mean_is_uncertain() {
        // A unit held in a hand: ±1 °/s of slow wander (3-s period) on top
        // of the bias. Its mean is off by up to tenths of a degree per second.
        let wander = 1f64.to_radians();
        let rest = rest_with(|k| 0.003 + wander * (k as f64 * 0.01 * 2.0 * PI / 3.0).sin());
        let white = 0.001 / (rest.samples as f64).sqrt();
        let error = (rest.mean_rate_radps - 0.003).abs();
        assert!(rest.batch_sigma_radps > 50.0 * white, "{rest:?}");
        assert!(
            rest.batch_sigma_radps > 0.5 * error,
            "the batch sigma {} should cover the error {error}",
            rest.batch_sigma_radps
        );
    }
}
