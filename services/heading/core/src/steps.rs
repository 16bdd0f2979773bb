//! Step detection on the vertical specific force: heel strikes are the
//! largest upward accelerations of a step.
//!
//! Robust by method rather than by tuning: the threshold follows an
//! envelope of the recent peaks that decays with time (so one violent
//! movement cannot blind the detector), the refractory interval follows
//! the walker's own step period (so the secondary peaks of a heel strike
//! are not steps, at any cadence), and the first step of a bout waits for
//! the second (so a lone bump or a weight shift is not a step).

/// Step detector settings.
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[cfg_attr(feature = "serde", serde(deny_unknown_fields, default))]
pub struct StepSettings {
    /// Time constant of each of the two low-pass stages smoothing the vertical specific force, s.
    pub smoothing_tau_s: f64,
    /// Smallest heel-strike peak accepted, m/s² above gravity.
    pub min_peak_mps2: f64,
    /// A peak must also exceed this fraction of the recent average peak.
    pub adaptive_fraction: f64,
    /// Shortest time between steps, s (also the detection latency).
    pub min_interval_s: f64,
    /// Longest time between steps of one walking bout, s.
    pub max_interval_s: f64,
    /// Within a bout, peaks closer than this fraction of the recent step
    /// period belong to the same step.
    pub refractory_fraction: f64,
    /// The first peak of a bout must reach this fraction of the second to
    /// be a step (a weaker one is the rise before the first heel strike).
    pub initiation_fraction: f64,
    /// Longest refractory interval, s: shorter than any walking step, so
    /// that a missed step cannot lock the detector onto strides.
    pub max_refractory_s: f64,
    /// Time constant with which the peak envelope decays, s.
    pub envelope_tau_s: f64,
}

impl Default for StepSettings {
    fn default() -> Self {
        Self {
            smoothing_tau_s: 0.03,
            min_peak_mps2: 0.3,
            adaptive_fraction: 0.3,
            min_interval_s: 0.3,
            max_interval_s: 2.0,
            refractory_fraction: 0.6,
            initiation_fraction: 0.4,
            max_refractory_s: 0.45,
            envelope_tau_s: 3.0,
        }
    }
}

impl StepSettings {
    /// Checks ranges.
    pub fn validate(&self) -> Result<(), crate::SettingsError> {
        use crate::SettingsError::OutOfRange;
        if !(self.smoothing_tau_s >= 0.0 && self.smoothing_tau_s < 0.5) {
            return Err(OutOfRange("steps.smoothing_tau_s", "0 <= tau < 0.5 s"));
        }
        if !(self.min_peak_mps2 > 0.0) {
            return Err(OutOfRange("steps.min_peak_mps2", "> 0"));
        }
        if !(0.0..1.0).contains(&self.adaptive_fraction) {
            return Err(OutOfRange("steps.adaptive_fraction", "0 <= f < 1"));
        }
        if !(self.min_interval_s > 0.05 && self.max_interval_s > self.min_interval_s) {
            return Err(OutOfRange(
                "steps.min_interval_s/max_interval_s",
                "0.05 s < min < max",
            ));
        }
        if !(0.0..0.95).contains(&self.refractory_fraction) {
            return Err(OutOfRange("steps.refractory_fraction", "0 <= f < 0.95"));
        }
        if !(0.0..1.0).contains(&self.initiation_fraction) {
            return Err(OutOfRange("steps.initiation_fraction", "0 <= f < 1"));
        }
        if !(self.max_refractory_s >= self.min_interval_s && self.max_refractory_s < 2.0) {
            return Err(OutOfRange("steps.max_refractory_s", "min_interval_s..2 s"));
        }
        if !(self.envelope_tau_s > 0.1 && self.envelope_tau_s < 600.0) {
            return Err(OutOfRange("steps.envelope_tau_s", "0.1 < tau < 600 s"));
        }
        Ok(())
    }
}

/// A detected step.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DetectedStep {
    /// Step number, from 0.
    pub index: u64,
    /// Time of the heel strike, ns.
    pub t_ns: u64,
    /// Time since the previous step of the bout, s; 0 for the first step of a bout.
    pub duration_s: f64,
    /// Variance of the vertical specific force since the previous step, (m/s²)².
    pub variance_m2ps4: f64,
    /// Peak-to-peak vertical specific force since the previous step, m/s².
    pub peak_to_peak_mps2: f64,
    /// Height of the heel-strike peak, m/s².
    pub peak_mps2: f64,
}

/// A confirmed heel-strike peak with the features of the step it ends.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Peak {
    t_ns: u64,
    peak: f64,
    variance_m2ps4: f64,
    peak_to_peak_mps2: f64,
}

#[derive(Debug, Clone, Copy, Default)]
struct Accumulator {
    count: u32,
    sum: f64,
    sum_sq: f64,
    min: f64,
    max: f64,
}

impl Accumulator {
    fn add(&mut self, v: f64) {
        if self.count == 0 {
            self.min = v;
            self.max = v;
        }
        self.count += 1;
        self.sum += v;
        self.sum_sq += v * v;
        self.min = self.min.min(v);
        self.max = self.max.max(v);
    }

    fn variance(&self) -> f64 {
        if self.count < 2 {
            return 0.0;
        }
        let n = f64::from(self.count);
        let mean = self.sum / n;
        (self.sum_sq / n - mean * mean).max(0.0)
    }
}

/// Peak detector with an adaptive threshold and a refractory interval.
#[derive(Debug, Clone)]
pub struct StepDetector {
    settings: StepSettings,
    stage1: Option<f64>,
    stage2: Option<f64>,
    previous: [f64; 2],
    previous_t_ns: u64,
    samples: u64,
    candidate: Option<(u64, f64)>,
    last_step_ns: Option<u64>,
    tentative: Option<Peak>,
    queued: Option<DetectedStep>,
    peak_average: f64,
    period_s: Option<f64>,
    next_index: u64,
    accumulator: Accumulator,
}

impl StepDetector {
    /// A detector with `settings`.
    pub fn new(settings: StepSettings) -> Self {
        Self {
            settings,
            stage1: None,
            stage2: None,
            previous: [0.0; 2],
            previous_t_ns: 0,
            samples: 0,
            candidate: None,
            last_step_ns: None,
            tentative: None,
            queued: None,
            peak_average: 0.0,
            period_s: None,
            next_index: 0,
            accumulator: Accumulator::default(),
        }
    }

    /// Every step whose heel strike is before this time has been returned
    /// already: the earliest peak still held (a candidate, a tentative
    /// first step, a queued step), or else the last sample (a peak is seen
    /// one sample after it). Downstream merges other streams by this time.
    pub fn complete_before_ns(&self) -> u64 {
        [
            self.candidate.map(|(t, _)| t),
            self.tentative.map(|p| p.t_ns),
            self.queued.map(|s| s.t_ns),
        ]
        .into_iter()
        .flatten()
        .fold(self.previous_t_ns, u64::min)
    }

    /// Steps detected so far.
    pub fn count(&self) -> u64 {
        self.next_index
    }

    /// The smoothed vertical specific force of the last sample, m/s².
    pub fn smoothed(&self) -> f64 {
        self.stage2.unwrap_or(0.0)
    }

    fn smooth(&mut self, v: f64, dt_s: f64) -> f64 {
        let alpha = if self.settings.smoothing_tau_s > 0.0 {
            dt_s / (self.settings.smoothing_tau_s + dt_s)
        } else {
            1.0
        };
        let s1 = match self.stage1 {
            None => v,
            Some(s) => s + (v - s) * alpha,
        };
        let s2 = match self.stage2 {
            None => s1,
            Some(s) => s + (s1 - s) * alpha,
        };
        self.stage1 = Some(s1);
        self.stage2 = Some(s2);
        s2
    }

    /// Feeds the vertical specific force above gravity (m/s², positive up)
    /// at `t_ns`, `dt_s` after the previous sample. Returns a step once its
    /// heel strike is confirmed, a refractory interval after it (`min_interval_s`,
    /// or `refractory_fraction` of the step period if longer); the first step
    /// of a walking bout comes with the second (at most one step late).
    pub fn update(&mut self, t_ns: u64, up_accel_mps2: f64, dt_s: f64) -> Option<DetectedStep> {
        let queued = self.queued.take();
        let confirmed = self.detect(t_ns, up_accel_mps2, dt_s);
        match (queued, confirmed) {
            (Some(q), Some(c)) => {
                self.queued = Some(c);
                Some(q)
            }
            (q, c) => q.or(c),
        }
    }

    /// Peaks closer than this to the previous step are part of it, ns.
    fn refractory_ns(&self) -> u64 {
        let s = &self.settings;
        let adaptive = self
            .period_s
            .map_or(0.0, |p| (s.refractory_fraction * p).min(s.max_refractory_s));
        (s.min_interval_s.max(adaptive) * 1e9) as u64
    }

    fn detect(&mut self, t_ns: u64, up_accel_mps2: f64, dt_s: f64) -> Option<DetectedStep> {
        let v = self.smooth(up_accel_mps2, dt_s);
        self.accumulator.add(v);
        self.peak_average *= (-dt_s / self.settings.envelope_tau_s).exp();
        let [before, last] = self.previous;
        let last_t_ns = self.previous_t_ns;
        self.previous = [last, v];
        self.previous_t_ns = t_ns;
        self.samples += 1;

        let refractory_ns = self.refractory_ns();
        if self.samples >= 3 && last > before && last >= v {
            self.consider_peak(last_t_ns, last, refractory_ns);
        }
        match self.candidate {
            Some((peak_t, _)) if t_ns.saturating_sub(peak_t) >= refractory_ns => self.confirm(),
            _ => None,
        }
    }

    fn consider_peak(&mut self, t_ns: u64, value: f64, refractory_ns: u64) {
        let threshold = self
            .settings
            .min_peak_mps2
            .max(self.settings.adaptive_fraction * self.peak_average);
        if value < threshold {
            return;
        }
        if let Some(last) = self.last_step_ns
            && t_ns.saturating_sub(last) < refractory_ns
        {
            return;
        }
        match self.candidate {
            Some((_, best)) if best >= value => {}
            _ => self.candidate = Some((t_ns, value)),
        }
    }

    /// The candidate peak, confirmed: a step of the current bout, or the
    /// first of a new bout, held until the next step shows it was one.
    fn confirm(&mut self) -> Option<DetectedStep> {
        let (t_ns, peak) = self.candidate.take()?;
        let max_interval_ns = (self.settings.max_interval_s * 1e9) as u64;
        let peak = Peak {
            t_ns,
            peak,
            variance_m2ps4: self.accumulator.variance(),
            peak_to_peak_mps2: (self.accumulator.max - self.accumulator.min).max(0.0),
        };
        self.accumulator = Accumulator::default();
        let in_bout = self
            .last_step_ns
            .is_some_and(|last| t_ns - last <= max_interval_ns);
        let previous = self.last_step_ns;
        self.last_step_ns = Some(t_ns);
        // The envelope follows every confirmed peak, steps or not; it
        // decays between them.
        self.peak_average = if self.peak_average > 0.0 {
            0.8 * self.peak_average + 0.2 * peak.peak
        } else {
            peak.peak
        };
        self.period_s = match (in_bout, previous) {
            (true, Some(p)) => {
                let d = (t_ns - p) as f64 * 1e-9;
                match self.period_s {
                    None => Some(d),
                    // An interval much longer than the period is a missed
                    // step or a pause, not a slower cadence.
                    Some(old) if d > 1.6 * old => Some(old),
                    Some(old) => Some(0.7 * old + 0.3 * d),
                }
            }
            _ => None,
        };
        if !in_bout {
            // A lone peak (a weight shift, a bump) is not a step: the first
            // step of a bout waits for the second. An older tentative one
            // that never got its second is dropped here.
            self.tentative = Some(peak);
            return None;
        }
        match self.tentative.take() {
            Some(first) if first.peak >= self.settings.initiation_fraction * peak.peak => {
                let duration = (t_ns - first.t_ns) as f64 * 1e-9;
                let first = self.emit(first, 0.0);
                self.queued = Some(self.emit(peak, duration));
                Some(first)
            }
            // Gait initiation: a weak rise before the first heel strike.
            Some(_) => Some(self.emit(peak, 0.0)),
            None => {
                let duration = previous.map_or(0.0, |p| (t_ns - p) as f64 * 1e-9);
                Some(self.emit(peak, duration))
            }
        }
    }

    fn emit(&mut self, peak: Peak, duration_s: f64) -> DetectedStep {
        let step = DetectedStep {
            index: self.next_index,
            t_ns: peak.t_ns,
            duration_s,
            variance_m2ps4: peak.variance_m2ps4,
            peak_to_peak_mps2: peak.peak_to_peak_mps2,
            peak_mps2: peak.peak,
        };
        self.next_index += 1;
        step
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A gait-like vertical signal: a sharp heel-strike pulse per step, a
    /// mid-stance dip, noise-free.
    fn gait(t: f64, period: f64) -> f64 {
        let phase = (t / period).fract();
        let pulse = |c: f64, w: f64| (-((phase - c) / w).powi(2) / 2.0).exp();
        3.5 * pulse(0.05, 0.04) + 1.0 * pulse(0.2, 0.06) - 1.8 * pulse(0.55, 0.15)
    }

    fn run(signal: impl Fn(f64) -> f64, seconds: f64) -> Vec<DetectedStep> {
        let mut d = StepDetector::new(StepSettings::default());
        let dt = 0.01;
        (0..(seconds / dt) as u64)
            .filter_map(|k| d.update(k * 10_000_000, signal(k as f64 * dt), dt))
            .collect()
    }

    #[test]
    fn one_step_per_heel_strike() {
        let steps = run(|t| gait(t, 0.55), 11.0);
        assert_eq!(steps.len(), 20, "{steps:?}");
        for pair in steps.windows(2) {
            assert!((pair[1].duration_s - 0.55).abs() < 0.02, "{pair:?}");
        }
        assert_eq!(steps[0].duration_s, 0.0);
    }

    #[test]
    fn a_lone_bump_is_not_a_step() {
        // One strong peak at 5 s, then standing: no bout, no step.
        let steps = run(|t| 3.0 * (-((t - 5.0) / 0.04).powi(2) / 2.0).exp(), 10.0);
        assert!(steps.is_empty(), "{steps:?}");
    }

    #[test]
    fn a_weak_rise_before_the_first_heel_strike_is_not_a_step() {
        // Smoothed, the bump peaks at ~0.7 m/s², a third of the heel strikes.
        let bump = |t: f64| 0.7 * (-((t - 1.6) / 0.08).powi(2) / 2.0).exp();
        let steps = run(
            |t| bump(t) + if t > 2.0 { gait(t - 2.0, 0.55) } else { 0.0 },
            7.5,
        );
        assert_eq!(steps.len(), 10, "{steps:?}");
        assert!(steps[0].t_ns > 2_000_000_000);
        assert_eq!(steps[0].index, 0);
        assert_eq!(steps[9].index, 9);
    }

    #[test]
    fn standing_still_gives_no_steps() {
        let steps = run(|t| 0.05 * (t * 37.0).sin() + 0.03 * (t * 91.0).cos(), 30.0);
        assert!(steps.is_empty());
    }
}
