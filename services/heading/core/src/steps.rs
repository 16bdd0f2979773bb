//! Step detection on the vertical specific force: heel strikes are the
//! largest upward accelerations of a step.
//!
//! Robust by method rather than by tuning:
//!
//! - the threshold follows an envelope of the recent peaks that decays with
//!   time, so one violent movement cannot blind the detector;
//! - the peaks within a refractory interval of a step's first peak are one
//!   step (the largest is its heel strike), and that interval follows the
//!   walker's own period, the median half stride, so that the secondary
//!   peaks of a heel strike are not steps at any cadence, an uneven stride
//!   (a phone in a back pocket) is two steps, and a missed step cannot
//!   lock the detector onto strides;
//! - a walking bout opens with three peaks in rhythm: a lone bump, a weight
//!   shift, or the body settling after a walk is not a step, and the
//!   push-off that starts a walk is told from its first heel strikes by
//!   the third step's impact;
//! - a step more than a few periods after the previous one is past a pause
//!   and opens a new bout.

use crate::excursion::VerticalTrace;

/// Step detector settings.
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[cfg_attr(feature = "serde", serde(deny_unknown_fields, default))]
#[derive(documented::DocumentedFields)]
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
    /// A step more than this many step periods after the previous one
    /// starts a new bout (and waits for its third): the walk paused.
    pub pause_periods: f64,
    /// Within a bout, peaks closer than this fraction of the recent step
    /// period belong to the same step.
    pub refractory_fraction: f64,
    /// The first two peaks of a bout must each reach this fraction of the
    /// third to be steps (a weaker one is the push-off before the first
    /// heel strike).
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
            pause_periods: 2.5,
            refractory_fraction: 0.6,
            initiation_fraction: 0.4,
            max_refractory_s: 0.35,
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
        if !(self.min_peak_mps2 > 0.0 && self.min_peak_mps2 <= 50.0) {
            return Err(OutOfRange("steps.min_peak_mps2", "0..50 m/s² (above 0)"));
        }
        if !(0.0..1.0).contains(&self.adaptive_fraction) {
            return Err(OutOfRange("steps.adaptive_fraction", "0 <= f < 1"));
        }
        if !(self.min_interval_s > 0.05
            && self.max_interval_s > self.min_interval_s
            && self.max_interval_s <= 10.0)
        {
            return Err(OutOfRange(
                "steps.min_interval_s/max_interval_s",
                "0.05 s < min < max <= 10 s",
            ));
        }
        if !(self.pause_periods > 1.0 && self.pause_periods <= 100.0) {
            return Err(OutOfRange("steps.pause_periods", "1..100 (above 1)"));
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
    /// Vertical excursion of the unit between the previous heel strike and
    /// this one (for the first step of a bout, over the interval before it
    /// that the next step takes), m; `None` when it could not be measured.
    pub vertical_excursion_m: Option<f64>,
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

/// The peaks of one step: every peak within a refractory interval of the
/// first belongs to it, and the largest is its heel strike; it is confirmed
/// a refractory interval after that.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Candidate {
    /// The group's first peak, ns: its members are within a refractory
    /// interval of it, so a chain of ever larger peaks cannot swallow the
    /// next step.
    first_ns: u64,
    /// The largest peak so far, ns.
    t_ns: u64,
    /// Its height, m/s².
    peak: f64,
}

/// The first peaks of a walking bout, held until its third step shows
/// which of them were steps.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Opening {
    first: Peak,
    second: Option<Peak>,
}

/// Confirmed steps, returned one a sample in order. A bout's opening
/// confirms three at once and one more can come per sample at most, while
/// one leaves per sample: three places always suffice, a fourth is margin.
#[derive(Debug, Clone, Copy, Default)]
struct Queue {
    steps: [Option<DetectedStep>; 4],
}

impl Queue {
    fn push(&mut self, step: DetectedStep) {
        if let Some(slot) = self.steps.iter_mut().find(|s| s.is_none()) {
            *slot = Some(step);
        }
    }

    fn pop(&mut self) -> Option<DetectedStep> {
        let first = self.steps.first_mut()?.take();
        self.steps.rotate_left(1);
        first
    }

    fn first_ns(&self) -> Option<u64> {
        self.steps.first().copied().flatten().map(|s| s.t_ns)
    }
}

/// How many recent step intervals the step period is taken from.
const PERIOD_INTERVALS: usize = 6;

/// The recent step intervals of a bout, s. Gait repeats with the stride
/// (a left and a right step), and the two steps of a stride need not be
/// alike: a phone in a back pocket, on one leg, feels one heel strike
/// early and one late (intervals of 0.4 and 0.8 s). The step period is the
/// median half stride (two consecutive intervals), which such an
/// alternation, one missed or merged step, or one stray peak cannot move.
#[derive(Debug, Clone, Copy, Default)]
struct Intervals {
    /// Ring buffer, oldest at `next` once full.
    recent: [f64; PERIOD_INTERVALS],
    len: usize,
    next: usize,
    /// The period of what is in the buffer, s (computed at each push: it is
    /// read every sample).
    period_s: Option<f64>,
}

impl Intervals {
    fn push(&mut self, interval_s: f64) {
        if let Some(slot) = self.recent.get_mut(self.next) {
            *slot = interval_s;
        }
        self.next = (self.next + 1) % PERIOD_INTERVALS;
        self.len = (self.len + 1).min(PERIOD_INTERVALS);
        self.period_s = self.median_half_stride();
    }

    /// The step period, s: the lower median half stride (the one interval
    /// while there is only one). A period too short lets a secondary peak
    /// through down to `min_interval_s` at worst, one too long merges steps.
    fn period_s(&self) -> Option<f64> {
        self.period_s
    }

    fn median_half_stride(&self) -> Option<f64> {
        let oldest = (self.next + PERIOD_INTERVALS - self.len) % PERIOD_INTERVALS;
        let at = |k: usize| self.recent.get((oldest + k) % PERIOD_INTERVALS).copied();
        if self.len == 1 {
            return at(0);
        }
        let mut half_strides = [0.0; PERIOD_INTERVALS];
        let n = self.len.checked_sub(1)?;
        for (k, slot) in half_strides.iter_mut().take(n).enumerate() {
            *slot = 0.5 * (at(k)? + at(k + 1)?);
        }
        let sorted = half_strides.get_mut(..n)?;
        sorted.sort_by(f64::total_cmp);
        sorted.get((n - 1) / 2).copied()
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
    candidate: Option<Candidate>,
    last_step_ns: Option<u64>,
    opening: Option<Opening>,
    queued: Queue,
    peak_average: f64,
    intervals: Intervals,
    next_index: u64,
    /// The peak the last update confirmed, steps or not, ns.
    confirmed_ns: Option<u64>,
    accumulator: Accumulator,
    /// The recent vertical specific force, for each step's excursion.
    trace: VerticalTrace,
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
            opening: None,
            queued: Queue::default(),
            peak_average: 0.0,
            intervals: Intervals::default(),
            next_index: 0,
            confirmed_ns: None,
            accumulator: Accumulator::default(),
            trace: VerticalTrace::default(),
        }
    }

    /// Every step whose heel strike is before this time has been returned
    /// already: the earliest peak still held (a candidate, the opening of a
    /// bout, a queued step), or else the last sample (a peak is seen
    /// one sample after it). Downstream merges other streams by this time.
    pub fn complete_before_ns(&self) -> u64 {
        [
            self.candidate.map(|c| c.t_ns),
            self.opening.map(|o| o.first.t_ns),
            self.queued.first_ns(),
        ]
        .into_iter()
        .flatten()
        .fold(self.previous_t_ns, u64::min)
    }

    /// Steps detected so far.
    pub fn count(&self) -> u64 {
        self.next_index
    }

    /// The peak the last update confirmed, ns, step or not: a peak is
    /// confirmed a refractory interval after it, and a bout's opening
    /// decides later which of its peaks were steps.
    pub fn confirmed_peak_ns(&self) -> Option<u64> {
        self.confirmed_ns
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

    /// Records the vertical specific force of the sample at `t_ns` (up,
    /// m/s², gravity in or out: each step's excursion takes out its own
    /// mean) for the steps' vertical excursions; before [`Self::update`]
    /// with the same sample. Unsmoothed: the double integral is a
    /// low-pass of its own, and the tracker of gravity behind the
    /// detector's signal follows some of the step's acceleration.
    pub fn record_vertical(&mut self, t_ns: u64, vertical_mps2: f64, dt_s: f64) {
        self.trace.push(t_ns, vertical_mps2, dt_s);
    }

    /// Feeds the vertical specific force above gravity (m/s², positive up)
    /// at `t_ns`, `dt_s` after the previous sample. Returns a step once its
    /// heel strike is confirmed, a refractory interval after it (`min_interval_s`,
    /// or `refractory_fraction` of the step period if longer); the first two
    /// steps of a walking bout come with the third (at most two steps late),
    /// one a sample.
    pub fn update(&mut self, t_ns: u64, up_accel_mps2: f64, dt_s: f64) -> Option<DetectedStep> {
        self.confirmed_ns = None;
        self.detect(t_ns, up_accel_mps2, dt_s);
        self.queued.pop()
    }

    /// Peaks closer than this to the previous step are part of it, ns.
    fn refractory_ns(&self) -> u64 {
        let s = &self.settings;
        let adaptive = self
            .intervals
            .period_s()
            .map_or(0.0, |p| (s.refractory_fraction * p).min(s.max_refractory_s));
        (s.min_interval_s.max(adaptive) * 1e9) as u64
    }

    fn detect(&mut self, t_ns: u64, up_accel_mps2: f64, dt_s: f64) {
        let v = self.smooth(up_accel_mps2, dt_s);
        self.accumulator.add(v);
        self.peak_average *= (-dt_s / self.settings.envelope_tau_s).exp();
        let [before, last] = self.previous;
        let last_t_ns = self.previous_t_ns;
        self.previous = [last, v];
        self.previous_t_ns = t_ns;
        self.samples += 1;

        // An opening that no peak follows within `max_interval_s` is not a
        // walk (a weight shift, a bump while standing): let it go, once a
        // peak within that time would have been confirmed (a refractory
        // interval after it, at most the longest one).
        let s = &self.settings;
        let longest_refractory_s = s.min_interval_s.max(s.max_refractory_s);
        let expiry_ns = ((s.max_interval_s + longest_refractory_s) * 1e9) as u64;
        if let Some(o) = self.opening
            && t_ns.saturating_sub(o.second.unwrap_or(o.first).t_ns) > expiry_ns
        {
            self.opening = None;
        }
        let refractory_ns = self.refractory_ns();
        if self.samples >= 3 && last > before && last >= v {
            self.consider_peak(last_t_ns, last, refractory_ns);
        }
        // Confirmed a refractory interval after the heel strike, at the same
        // phase of every step (the windows downstream end here).
        if let Some(c) = self.candidate
            && t_ns.saturating_sub(c.t_ns) >= refractory_ns
        {
            self.candidate = None;
            self.confirm(c);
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
        match &mut self.candidate {
            // Past the refractory interval of the group's first peak, and
            // within that of its heel strike: neither this step nor the next.
            Some(c) if c.peak >= value || t_ns.saturating_sub(c.first_ns) >= refractory_ns => {}
            Some(c) => {
                c.t_ns = t_ns;
                c.peak = value;
            }
            None => {
                self.candidate = Some(Candidate {
                    first_ns: t_ns,
                    t_ns,
                    peak: value,
                });
            }
        }
    }

    /// A candidate peak, confirmed: a step of the current bout (queued), or
    /// one of a new bout's opening, held until its third step (then all of
    /// the opening's steps are queued). A lone peak (a weight shift, a
    /// bump) is not a step: a bout opens with two peaks held for the third,
    /// and an older opening that never got its third is dropped.
    fn confirm(&mut self, candidate: Candidate) {
        let (peak, interval_s, in_bout) = self.register(candidate);
        if !in_bout {
            self.opening = Some(Opening {
                first: peak,
                second: None,
            });
            return;
        }
        let Some(opening) = self.opening.take() else {
            let d = interval_s.unwrap_or(0.0);
            self.emit(peak, d, d);
            return;
        };
        let Some(second) = opening.second else {
            self.opening = Some(Opening {
                first: opening.first,
                second: Some(peak),
            });
            return;
        };
        self.complete_opening(opening.first, second, peak);
    }

    /// The confirmed peak, the interval since the last one, s, and whether
    /// it continues the bout. A peak long after the walker's own period is
    /// past a pause (the walk has ended, a turn on the spot, a missed step):
    /// it starts a new bout, so that lone bumps while standing, each under
    /// `max_interval_s` after the last, cannot chain into steps. The
    /// envelope follows every confirmed peak, steps or not, and decays
    /// between them; the period spans short pauses (its median is robust to
    /// them) and starts afresh after a long one.
    fn register(&mut self, candidate: Candidate) -> (Peak, Option<f64>, bool) {
        let Candidate { t_ns, peak, .. } = candidate;
        self.confirmed_ns = Some(t_ns);
        let max_interval_ns = (self.settings.max_interval_s * 1e9) as u64;
        let peak = Peak {
            t_ns,
            peak,
            variance_m2ps4: self.accumulator.variance(),
            peak_to_peak_mps2: (self.accumulator.max - self.accumulator.min).max(0.0),
        };
        self.accumulator = Accumulator::default();
        let previous = self.last_step_ns;
        let interval_s = previous.map(|last| t_ns.saturating_sub(last) as f64 * 1e-9);
        let within_max = previous.is_some_and(|last| t_ns.saturating_sub(last) <= max_interval_ns);
        let in_bout = within_max
            && match (interval_s, self.intervals.period_s()) {
                (Some(d), Some(period)) => d <= self.settings.pause_periods * period,
                _ => true,
            };
        self.last_step_ns = Some(t_ns);
        self.peak_average = if self.peak_average > 0.0 {
            0.8 * self.peak_average + 0.2 * peak.peak
        } else {
            peak.peak
        };
        match interval_s {
            Some(d) if within_max => self.intervals.push(d),
            _ => self.intervals = Intervals::default(),
        }
        (peak, interval_s, in_bout)
    }

    /// An opening's third peak. When the first came long before the other
    /// two, it was a lone bump before a pause (the opening's own rhythm is
    /// the only period yet): the bout opens with the other two. Otherwise
    /// gait initiation: the push-off that starts the first swing lifts the
    /// body like a heel strike, but weaker, and so does the foot set down
    /// before it; the walker's first heel strikes are still weak too (the
    /// gait is accelerating), so the opening's peaks are judged against the
    /// third, not against each other.
    fn complete_opening(&mut self, first: Peak, second: Peak, peak: Peak) {
        let since = |a: &Peak, b: &Peak| b.t_ns.saturating_sub(a.t_ns) as f64 * 1e-9;
        let (early, late) = (since(&first, &second), since(&second, &peak));
        if early > self.settings.pause_periods * late {
            self.intervals = Intervals::default();
            self.intervals.push(late);
            self.opening = Some(Opening {
                first: second,
                second: Some(peak),
            });
            return;
        }
        let initiation = self.settings.initiation_fraction * peak.peak;
        let mut steps = [first, second]
            .into_iter()
            .filter(|p| p.peak >= initiation)
            .chain(std::iter::once(peak))
            .peekable();
        let mut before: Option<Peak> = None;
        while let Some(p) = steps.next() {
            let duration_s = before.map_or(0.0, |b| since(&b, &p));
            // The first step's excursion is measured over the interval
            // before it that the next step takes: the body rises into the
            // walk over about one step.
            let window_s = match before {
                Some(b) => since(&b, &p),
                None => steps.peek().map_or(0.0, |next| since(&p, next)),
            };
            self.emit(p, duration_s, window_s);
            before = Some(p);
        }
    }

    /// Queues `peak` as the next step, its excursion measured over the
    /// `window_s` before its heel strike.
    fn emit(&mut self, peak: Peak, duration_s: f64, window_s: f64) {
        let from_ns = peak.t_ns.saturating_sub((window_s * 1e9) as u64);
        let vertical_excursion_m = (window_s > 0.0)
            .then(|| self.trace.excursion_m(from_ns, peak.t_ns))
            .flatten();
        let step = DetectedStep {
            index: self.next_index,
            t_ns: peak.t_ns,
            duration_s,
            variance_m2ps4: peak.variance_m2ps4,
            peak_to_peak_mps2: peak.peak_to_peak_mps2,
            peak_mps2: peak.peak,
            vertical_excursion_m,
        };
        self.next_index += 1;
        self.queued.push(step);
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

    /// A heel-strike pulse of `height` at `t_strike`, on the gait's shape.
    fn strike(t: f64, t_strike: f64, height: f64) -> f64 {
        let pulse = |c: f64, w: f64| (-((t - t_strike - c) / w).powi(2) / 2.0).exp();
        height * (pulse(0.0, 0.025) - 0.5 * pulse(0.25, 0.08))
    }

    fn strikes(t: f64, at: &[(f64, f64)]) -> f64 {
        at.iter().map(|&(ts, h)| strike(t, ts, h)).sum()
    }

    fn times(steps: &[DetectedStep]) -> Vec<f64> {
        steps.iter().map(|s| s.t_ns as f64 * 1e-9).collect()
    }

    #[test]
    fn an_uneven_stride_is_two_steps() {
        // A phone in a back pocket: the pocket's heel strike strong, the
        // other weak and early (0.42 s, then 0.73 s), from the first stride
        // on. Judged by single intervals the weak one would sit inside the
        // refractory interval of a 0.73-s step; the half stride says the
        // walker's step is 0.58 s.
        let at: Vec<(f64, f64)> = (0..20)
            .flat_map(|k| {
                let t = 1.0 + 1.15 * f64::from(k);
                [(t, 4.0), (t + 0.73, 1.8)]
            })
            .collect();
        let steps = run(|t| strikes(t, &at), 25.0);
        assert_eq!(steps.len(), at.len(), "{:?}", times(&steps));
    }

    #[test]
    fn a_weak_step_then_a_strong_one_are_two_steps() {
        // Turning, an elderly walker's step can be a third of the next: a
        // larger peak after the refractory interval of the first is the
        // next step, not a better heel strike of the same one.
        let mut at: Vec<(f64, f64)> = (0..8).map(|k| (1.0 + 0.62 * f64::from(k), 2.5)).collect();
        at.extend([(6.05, 0.8), (6.43, 2.2)]);
        at.extend((0..6).map(|k| (7.05 + 0.62 * f64::from(k), 2.5)));
        let steps = run(|t| strikes(t, &at), 12.0);
        assert_eq!(steps.len(), at.len(), "{:?}", times(&steps));
    }

    #[test]
    fn two_peaks_of_one_heel_strike_are_one_step() {
        // Some walkers' impacts peak twice, the second higher, 0.12 s apart.
        let at: Vec<(f64, f64)> = (0..16)
            .flat_map(|k| {
                let t = 1.0 + 0.55 * f64::from(k);
                [(t, 2.8), (t + 0.12, 3.0)]
            })
            .collect();
        let steps = run(|t| strikes(t, &at), 10.5);
        assert_eq!(steps.len(), 16, "{:?}", times(&steps));
        for pair in steps.windows(2) {
            assert!((pair[1].duration_s - 0.55).abs() < 0.02, "{pair:?}");
        }
    }

    #[test]
    fn the_push_off_that_starts_a_walk_is_not_a_step() {
        // Gait initiation: the push-off (0.8), the first heel strikes still
        // weak (1.5, 2.2), then the walk's (3.0). Against the second peak
        // the push-off would pass; against the third it does not.
        let mut at = vec![(2.0, 0.8), (2.45, 1.5), (3.0, 2.2)];
        at.extend((1..10).map(|k| (3.0 + 0.55 * f64::from(k), 3.0)));
        let steps = run(|t| strikes(t, &at), 10.0);
        assert_eq!(steps.len(), at.len() - 1, "{:?}", times(&steps));
        assert!((steps[0].t_ns as f64 * 1e-9 - 2.45).abs() < 0.05);
        assert_eq!(steps[0].duration_s, 0.0);
        assert!((steps[1].duration_s - 0.55).abs() < 0.02, "{:?}", steps[1]);
        assert_eq!(steps.last().map(|s| s.index), Some(at.len() as u64 - 2));
    }

    #[test]
    fn the_body_settling_after_a_walk_makes_no_steps() {
        // Ten steps, then standing: sway bumps 1.5 and 1.9 s apart, each
        // well past the walker's step period and within `max_interval_s`,
        // must not chain into a walk.
        let mut at: Vec<(f64, f64)> = (0..10).map(|k| (1.0 + 0.55 * f64::from(k), 3.0)).collect();
        at.extend([(7.45, 0.9), (9.35, 0.9), (10.85, 0.9)]);
        let steps = run(|t| strikes(t, &at), 14.0);
        assert_eq!(steps.len(), 10, "{:?}", times(&steps));
    }

    #[test]
    fn a_bump_just_under_max_interval_after_an_opening_is_not_a_step() {
        // From rest, a bump 1.95 s after another, or after an opening of
        // two: it is confirmed a refractory interval after it, past the
        // opening's `max_interval_s` if that were counted from the sample
        // rather than from the peak, and must not then pass as a step.
        for at in [
            vec![(1.0, 1.5), (2.95, 1.5)],
            vec![(1.0, 1.5), (1.6, 1.5), (3.55, 1.5)],
        ] {
            let steps = run(|t| strikes(t, &at), 6.0);
            assert!(steps.is_empty(), "{at:?}: {:?}", times(&steps));
        }
    }

    #[test]
    fn a_bump_before_a_pause_does_not_open_the_walk() {
        // A weight shift, 1.9 s of standing, then a walk at 0.55 s.
        let mut at = vec![(1.0, 2.0)];
        at.extend((0..10).map(|k| (2.9 + 0.55 * f64::from(k), 2.5)));
        let steps = run(|t| strikes(t, &at), 10.0);
        assert_eq!(steps.len(), 10, "{:?}", times(&steps));
        assert!(steps[0].t_ns > 2_800_000_000);
    }

    #[test]
    fn the_period_is_the_median_half_stride() {
        let mut intervals = Intervals::default();
        assert_eq!(intervals.period_s(), None);
        intervals.push(0.4);
        assert_eq!(intervals.period_s(), Some(0.4));
        // An uneven stride, one missed step (1.2 s) among them.
        for d in [0.75, 0.4, 1.2, 0.4, 0.75, 0.4, 0.75] {
            intervals.push(d);
        }
        let period = intervals.period_s().unwrap_or_default();
        assert!((period - 0.575).abs() < 1e-9, "{period}");
    }

    #[test]
    fn standing_still_gives_no_steps() {
        let steps = run(|t| 0.05 * (t * 37.0).sin() + 0.03 * (t * 91.0).cos(), 30.0);
        assert!(steps.is_empty());
    }
}
