//! Heading evaluation on the simulator: the same walk through compass
//! only, gyro only and each fused bias method, side by side, scored against
//! the simulator's truth. The end point uses the true step lengths so that
//! only the azimuth differs between the methods.
//!
//! A walk is scored on its walking steps (the azimuth of walk each step
//! carries against the true walking direction at the step): over the whole
//! walk, and from where an estimator has had its chance to settle, after
//! [`SETTLED_WALKING_S`] of walking and after [`SETTLED_TURNING_DEG`] of
//! turning (both counted on the truth).

use pns_acquisition::convert as acquisition_convert;
use pns_acquisition_core::geomag::{CalendarDate, earth_field};
use pns_acquisition_core::sample::RawSample;
use pns_heading::convert as heading_convert;
use pns_heading_core::angles::wrap_pi;
use pns_heading_core::{
    AzimuthSource, BiasMethod, HeadingEstimator, HeadingSettings, HeadingUpdate, StepOutput,
};
use pns_sim::{Activity, Scenario, SimOutput, SimSettings, Simulator, TruthStep};

/// Walking time (truth) after which a walk counts as settled, s: 3 minutes.
pub const SETTLED_WALKING_S: f64 = 180.0;

/// Accumulated true turning (walking or on the spot) after which a walk
/// counts as settled, degrees: every heading seen once.
pub const SETTLED_TURNING_DEG: f64 = 360.0;

/// One way of making the azimuth.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Method {
    /// Compass only.
    Compass,
    /// Gyroscope only (aligned once, bias at rest).
    Gyro,
    /// Compass + gyro, unweighted bias updates.
    Unweighted,
    /// Compass + gyro, exponential bias updates.
    Exponential,
    /// Compass + gyro, Kalman bias updates.
    Kalman,
}

impl Method {
    /// Every method, in table order.
    pub const ALL: [Method; 5] = [
        Method::Compass,
        Method::Gyro,
        Method::Unweighted,
        Method::Exponential,
        Method::Kalman,
    ];

    /// Name in tables.
    pub fn name(self) -> &'static str {
        match self {
            Method::Compass => "compass only",
            Method::Gyro => "gyro only",
            Method::Unweighted => "fused, unweighted",
            Method::Exponential => "fused, exponential",
            Method::Kalman => "fused, Kalman",
        }
    }

    /// `settings` made to use this method.
    pub fn apply(self, settings: &HeadingSettings) -> HeadingSettings {
        let mut s = *settings;
        let (source, method) = match self {
            Method::Compass => (AzimuthSource::Compass, s.bias.method),
            Method::Gyro => (AzimuthSource::Gyro, s.bias.method),
            Method::Unweighted => (AzimuthSource::Fused, BiasMethod::Unweighted),
            Method::Exponential => (AzimuthSource::Fused, BiasMethod::Exponential),
            Method::Kalman => (AzimuthSource::Fused, BiasMethod::Kalman),
        };
        s.azimuth_source = source;
        s.bias.method = method;
        s
    }
}

/// How one method did on one walk.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Score {
    /// RMS of the azimuth-of-walk error over walking steps, degrees.
    pub heading_rms_deg: f64,
    /// Largest azimuth-of-walk error, degrees.
    pub heading_max_deg: f64,
    /// RMS over the steps after the first [`SETTLED_WALKING_S`] of
    /// walking, degrees (NaN when the walk is shorter).
    pub rms_after_walking_deg: f64,
    /// RMS over the steps after the first [`SETTLED_TURNING_DEG`] of
    /// turning, degrees (NaN when the walk turns less).
    pub rms_after_turning_deg: f64,
    /// Share of walking steps whose error is inside 2·sigma.
    pub inside_two_sigma: f64,
    /// End-point error with the true step lengths, m.
    pub end_error_m: f64,
    /// Distance walked, m.
    pub distance_m: f64,
    /// Steps scored.
    pub steps: usize,
}

/// Per-step errors of one run, for statistics across seeds.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct StepErrors {
    /// Azimuth-of-walk error, rad.
    pub errors_rad: Vec<f64>,
    /// Reported 1-sigma, rad.
    pub sigmas_rad: Vec<f64>,
    /// Walking time (truth) before the step, s.
    pub walked_s: Vec<f64>,
    /// Accumulated true turning before the step, degrees.
    pub turned_deg: Vec<f64>,
}

/// The World Magnetic Model date of the evaluation (as `[acquisition] wmm_date`).
const WMM_DATE: &str = "2026-01-01";

/// Runs `method` on `scenario` with `seed` and scores it.
pub fn evaluate(
    scenario: Scenario,
    seed: u64,
    sim_settings: &SimSettings,
    heading: &HeadingSettings,
    method: Method,
) -> Result<(Score, StepErrors), String> {
    evaluate_methods(scenario, seed, sim_settings, heading, &[method])?
        .pop()
        .ok_or_else(|| "no method evaluated".to_owned())
}

/// Runs every one of `methods` on the same simulated walk (simulated once)
/// and scores each, in the order given.
pub fn evaluate_methods(
    scenario: Scenario,
    seed: u64,
    sim_settings: &SimSettings,
    heading: &HeadingSettings,
    methods: &[Method],
) -> Result<Vec<(Score, StepErrors)>, String> {
    let sim = Simulator::new(scenario, sim_settings, seed).map_err(|e| e.to_string())?;
    let mut runs = methods
        .iter()
        .map(|m| Run::new(&sim, m.apply(heading)))
        .collect::<Result<Vec<_>, _>>()?;
    let true_steps = sim.true_steps().to_vec();
    let period_s = sim.sample_period_ns() as f64 * 1e-9;
    let mut track = TruthTrack::with_capacity(sim.len());
    for output in sim {
        track.push(&output, period_s);
        for run in &mut runs {
            run.feed(&output);
        }
    }
    Ok(runs
        .iter()
        .map(|run| score(&run.detected, &true_steps, &track))
        .collect())
}

/// One estimator on the walk and the steps it detected.
struct Run {
    estimator: HeadingEstimator,
    detected: Vec<StepOutput>,
}

impl Run {
    fn new(sim: &Simulator, settings: HeadingSettings) -> Result<Self, String> {
        Ok(Self {
            estimator: estimator_for(sim, settings)?,
            detected: Vec::new(),
        })
    }

    fn feed(&mut self, output: &SimOutput) {
        if let Some(step) = feed(&mut self.estimator, &output.sample).step {
            self.detected.push(step);
        }
    }
}

/// An estimator on `sim`'s walk set up as acquisition's session would: the
/// run's declination and the expected field (World Magnetic Model) at its
/// reference point.
pub fn estimator_for(
    sim: &Simulator,
    settings: HeadingSettings,
) -> Result<HeadingEstimator, String> {
    let mut settings = settings;
    let metadata = sim.metadata();
    if let Some(d) = metadata.declination_deg {
        settings.declination_deg = d;
    }
    let expected = match (metadata.reference_lat_deg, metadata.reference_lon_deg) {
        (Some(lat), Some(lon)) => CalendarDate::parse(WMM_DATE)
            .and_then(|d| earth_field(lat, lon, metadata.reference_alt_m.unwrap_or(0.0), d)),
        _ => None,
    };
    let mut estimator = HeadingEstimator::new(settings).map_err(|e| e.to_string())?;
    if let Some(e) = expected {
        estimator.set_expected_field(e.intensity_ut, e.inclination_deg);
    }
    Ok(estimator)
}

/// A simulator sample (and its GNSS fix) to `estimator`, through the
/// pipeline's own conversions: the acquisition stage's (its plausibility
/// checks set the status bits) and the heading stage's.
pub fn feed(estimator: &mut HeadingEstimator, s: &RawSample) -> HeadingUpdate {
    if let Some(fix) = &s.gnss {
        heading_convert::feed_gnss(estimator, &acquisition_convert::gnss(s.t_ns, fix));
    }
    estimator.update(&heading_convert::imu_input(&acquisition_convert::imu(
        s, false,
    )))
}

/// The truth at every IMU sample, and how far into the walk it is.
struct TruthTrack {
    t_ns: Vec<u64>,
    heading_rad: Vec<f64>,
    walking: Vec<bool>,
    walked_s: Vec<f64>,
    turned_deg: Vec<f64>,
}

impl TruthTrack {
    fn with_capacity(n: usize) -> Self {
        Self {
            t_ns: Vec::with_capacity(n),
            heading_rad: Vec::with_capacity(n),
            walking: Vec::with_capacity(n),
            walked_s: Vec::with_capacity(n),
            turned_deg: Vec::with_capacity(n),
        }
    }

    /// Adds a sample: walking time grows while walking (stairs included),
    /// turning by |Δ heading| while walking or turning on the spot.
    fn push(&mut self, output: &SimOutput, period_s: f64) {
        let truth = &output.truth;
        let heading = truth.heading_deg.to_radians();
        let walking = matches!(truth.activity, Activity::Walking | Activity::Stairs);
        let moving = walking || truth.activity == Activity::TurningOnSpot;
        let last = |v: &Vec<f64>| v.last().copied().unwrap_or(0.0);
        let turn = match self.heading_rad.last() {
            Some(h) if moving => wrap_pi(heading - h).abs().to_degrees(),
            _ => 0.0,
        };
        let walked = last(&self.walked_s) + if walking { period_s } else { 0.0 };
        let turned = last(&self.turned_deg) + turn;
        self.t_ns.push(truth.t_ns);
        self.heading_rad.push(heading);
        self.walking.push(walking);
        self.walked_s.push(walked);
        self.turned_deg.push(turned);
    }

    /// The index of the first sample at or after `t_ns`.
    fn index(&self, t_ns: u64) -> usize {
        self.t_ns.partition_point(|t| *t < t_ns)
    }
}

/// The true heel strike nearest to a detected one, moving `cursor` along
/// (the detector confirms each step once, in time order).
fn nearest<'a>(
    true_steps: &'a [TruthStep],
    cursor: &mut usize,
    t_ns: u64,
) -> Option<&'a TruthStep> {
    let gap = |i: usize| {
        true_steps
            .get(i)
            .map_or(u64::MAX, |s| s.t_ns.abs_diff(t_ns))
    };
    while *cursor + 1 < true_steps.len() && gap(*cursor + 1) < gap(*cursor) {
        *cursor += 1;
    }
    true_steps
        .get(*cursor)
        .filter(|s| s.t_ns.abs_diff(t_ns) <= MAX_STEP_GAP_NS)
}

/// A detected step further than this from every true one is not scored, ns.
const MAX_STEP_GAP_NS: u64 = 400_000_000;

/// Scores the detected steps of one run against the truth.
fn score(
    detected: &[StepOutput],
    true_steps: &[TruthStep],
    track: &TruthTrack,
) -> (Score, StepErrors) {
    let mut errors = StepErrors::default();
    let (mut east, mut north, mut distance) = (0.0, 0.0, 0.0);
    let mut last_truth = None;
    let mut cursor = 0usize;
    for step in detected {
        let t = step.step.t_ns;
        let Some(truth) = nearest(true_steps, &mut cursor, t) else {
            continue;
        };
        let length = if truth.in_place { 0.0 } else { truth.length_m };
        east += length * step.azimuth_rad.sin();
        north += length * step.azimuth_rad.cos();
        distance += length;
        last_truth = Some((truth.east_m, truth.north_m));
        let i = track.index(t);
        if let (Some(heading), Some(true)) = (track.heading_rad.get(i), track.walking.get(i))
            && !truth.in_place
        {
            errors.errors_rad.push(wrap_pi(step.azimuth_rad - heading));
            errors.sigmas_rad.push(step.sigma_azimuth_rad);
            errors
                .walked_s
                .push(track.walked_s.get(i).copied().unwrap_or(0.0));
            errors
                .turned_deg
                .push(track.turned_deg.get(i).copied().unwrap_or(0.0));
        }
    }
    let (te, tn) = last_truth.unwrap_or((0.0, 0.0));
    let score = Score {
        heading_rms_deg: rms_deg(&errors, |_| true),
        heading_max_deg: errors
            .errors_rad
            .iter()
            .fold(0.0f64, |m, e| m.max(e.abs()))
            .to_degrees(),
        rms_after_walking_deg: rms_deg(&errors, |i| {
            errors
                .walked_s
                .get(i)
                .is_some_and(|w| *w >= SETTLED_WALKING_S)
        }),
        rms_after_turning_deg: rms_deg(&errors, |i| {
            errors
                .turned_deg
                .get(i)
                .is_some_and(|d| *d >= SETTLED_TURNING_DEG)
        }),
        inside_two_sigma: inside_two_sigma(&errors),
        end_error_m: (east - te).hypot(north - tn),
        distance_m: distance,
        steps: errors.errors_rad.len(),
    };
    (score, errors)
}

/// RMS of the errors of the steps `keep` selects, degrees; NaN when it
/// selects none (0 for a walk without a single scored step).
fn rms_deg(errors: &StepErrors, keep: impl Fn(usize) -> bool) -> f64 {
    let kept: Vec<f64> = (0..errors.errors_rad.len())
        .filter(|&i| keep(i))
        .filter_map(|i| errors.errors_rad.get(i).copied())
        .collect();
    if kept.is_empty() {
        return if errors.errors_rad.is_empty() {
            0.0
        } else {
            f64::NAN
        };
    }
    (kept.iter().map(|e| e * e).sum::<f64>() / kept.len() as f64)
        .sqrt()
        .to_degrees()
}

/// Share of the steps whose error is inside twice their sigma.
fn inside_two_sigma(errors: &StepErrors) -> f64 {
    let inside = errors
        .errors_rad
        .iter()
        .zip(&errors.sigmas_rad)
        .filter(|(e, s)| e.abs() <= 2.0 * **s)
        .count();
    inside as f64 / errors.errors_rad.len().max(1) as f64
}

#[cfg(test)]
mod tests {
    use super::*;

    fn errors(errors_deg: &[f64], walked_s: &[f64], turned_deg: &[f64]) -> StepErrors {
        StepErrors {
            errors_rad: errors_deg.iter().map(|e| e.to_radians()).collect(),
            sigmas_rad: vec![1.0_f64.to_radians(); errors_deg.len()],
            walked_s: walked_s.to_vec(),
            turned_deg: turned_deg.to_vec(),
        }
    }

    #[test]
    fn rms_after_settling_leaves_out_the_first_steps() {
        let e = errors(
            &[10.0, 10.0, 1.0, -1.0],
            &[10.0, 179.0, 180.0, 400.0],
            &[0.0, 400.0, 400.0, 720.0],
        );
        assert!((rms_deg(&e, |_| true) - (101.0_f64 / 2.0).sqrt()).abs() < 1e-9);
        let after_walking = rms_deg(&e, |i| e.walked_s[i] >= SETTLED_WALKING_S);
        assert!((after_walking - 1.0).abs() < 1e-9, "{after_walking}");
        let after_turning = rms_deg(&e, |i| e.turned_deg[i] >= SETTLED_TURNING_DEG);
        assert!((after_turning - (102.0_f64 / 3.0).sqrt()).abs() < 1e-9);
        assert!(rms_deg(&e, |_| false).is_nan());
        assert_eq!(rms_deg(&StepErrors::default(), |_| false), 0.0);
    }

    #[test]
    fn inside_two_sigma_counts_the_errors_within_twice_their_sigma() {
        let e = errors(&[0.5, -1.9, 2.1, -3.0], &[0.0; 4], &[0.0; 4]);
        assert!((inside_two_sigma(&e) - 0.5).abs() < 1e-12);
        assert_eq!(inside_two_sigma(&StepErrors::default()), 0.0);
    }
}
