//! Heading evaluation on the simulator: the same walk through compass
//! only, gyro only and each fused bias method, side by side, scored against
//! the simulator's truth. The end point uses the true step lengths so that
//! only the azimuth differs between the methods.

use pns_acquisition_core::geomag::{CalendarDate, earth_field};
use pns_heading_core::angles::wrap_pi;
use pns_heading_core::{
    AzimuthSource, BiasMethod, CourseInput, HeadingEstimator, HeadingSettings, ImuInput,
};
use pns_sim::{Activity, Scenario, SimSettings, Simulator};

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
    let wmm_date = WMM_DATE;
    let sim = Simulator::new(scenario, sim_settings, seed).map_err(|e| e.to_string())?;
    let mut settings = method.apply(heading);
    let metadata = sim.metadata();
    if let Some(d) = metadata.declination_deg {
        settings.declination_deg = d;
    }
    // As acquisition's session would: the expected field at the reference point.
    let expected = match (metadata.reference_lat_deg, metadata.reference_lon_deg) {
        (Some(lat), Some(lon)) => CalendarDate::parse(wmm_date)
            .and_then(|d| earth_field(lat, lon, metadata.reference_alt_m.unwrap_or(0.0), d)),
        _ => None,
    };
    let true_steps = sim.true_steps().to_vec();
    let mut estimator = HeadingEstimator::new(settings).map_err(|e| e.to_string())?;
    if let Some(e) = expected {
        estimator.set_expected_field(e.intensity_ut, e.inclination_deg);
    }
    let mut truth_heading = Vec::with_capacity(sim.len());
    let mut detected = Vec::new();
    for output in sim {
        let s = output.sample;
        if let Some(fix) = s.gnss
            && fix.course_deg.is_finite()
            && fix.speed_mps.is_finite()
        {
            estimator.on_course(CourseInput {
                t_ns: s.t_ns,
                course_rad: fix.course_deg.to_radians(),
                speed_mps: fix.speed_mps,
            });
        }
        let walking = matches!(output.truth.activity, Activity::Walking | Activity::Stairs);
        truth_heading.push((s.t_ns, output.truth.heading_deg.to_radians(), walking));
        let update = estimator.update(&ImuInput::valid(s.t_ns, s.acc_mps2, s.gyro_radps, s.mag_ut));
        if let Some(step) = update.step {
            detected.push(step);
        }
    }

    let mut errors = StepErrors::default();
    let (mut east, mut north, mut distance) = (0.0, 0.0, 0.0);
    let mut last_truth = None;
    let mut next_true = 0usize;
    for step in &detected {
        let t = step.step.t_ns;
        // Nearest true heel strike (the detector confirms each once).
        while next_true + 1 < true_steps.len()
            && true_steps.get(next_true + 1).is_some_and(|n| {
                n.t_ns.abs_diff(t)
                    < true_steps
                        .get(next_true)
                        .map_or(u64::MAX, |c| c.t_ns.abs_diff(t))
            })
        {
            next_true += 1;
        }
        let Some(truth) = true_steps.get(next_true) else {
            continue;
        };
        if truth.t_ns.abs_diff(t) > 400_000_000 {
            continue;
        }
        let length = if truth.in_place { 0.0 } else { truth.length_m };
        east += length * step.azimuth_rad.sin();
        north += length * step.azimuth_rad.cos();
        distance += length;
        last_truth = Some((truth.east_m, truth.north_m));
        let index = truth_heading.partition_point(|(ts, _, _)| *ts < t);
        if let Some((_, heading, walking)) = truth_heading.get(index)
            && *walking
            && !truth.in_place
        {
            errors.errors_rad.push(wrap_pi(step.azimuth_rad - heading));
            errors.sigmas_rad.push(step.sigma_azimuth_rad);
        }
    }
    let n = errors.errors_rad.len().max(1) as f64;
    let rms = (errors.errors_rad.iter().map(|e| e * e).sum::<f64>() / n).sqrt();
    let max = errors.errors_rad.iter().fold(0.0f64, |m, e| m.max(e.abs()));
    let inside = errors
        .errors_rad
        .iter()
        .zip(&errors.sigmas_rad)
        .filter(|(e, s)| e.abs() <= 2.0 * **s)
        .count() as f64
        / n;
    let (te, tn) = last_truth.unwrap_or((0.0, 0.0));
    Ok((
        Score {
            heading_rms_deg: rms.to_degrees(),
            heading_max_deg: max.to_degrees(),
            inside_two_sigma: inside,
            end_error_m: (east - te).hypot(north - tn),
            distance_m: distance,
            steps: errors.errors_rad.len(),
        },
        errors,
    ))
}

/// The side-by-side table of every method on `scenario`.
pub fn table(
    scenario: Scenario,
    seed: u64,
    sim_settings: &SimSettings,
    heading: &HeadingSettings,
) -> Result<String, String> {
    use std::fmt::Write as _;
    let mut out = String::new();
    let _ = writeln!(
        out,
        "{scenario} (seed {seed})\n{:<20} {:>10} {:>10} {:>8} {:>12} {:>8}",
        "method", "rms °", "max °", "in 2σ", "end err m", "end %"
    );
    for method in Method::ALL {
        let (s, _) = evaluate(scenario, seed, sim_settings, heading, method)?;
        let _ = writeln!(
            out,
            "{:<20} {:>10.2} {:>10.1} {:>7.0}% {:>12.2} {:>7.2}%",
            method.name(),
            s.heading_rms_deg,
            s.heading_max_deg,
            100.0 * s.inside_two_sigma,
            s.end_error_m,
            100.0 * s.end_error_m / s.distance_m.max(1.0)
        );
    }
    Ok(out)
}
