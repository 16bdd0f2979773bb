//! A receiver that reports positions only (the commute): its chords are
//! the courses the walk's own calibration learns from, before the walk
//! has turned enough for the field's ellipse to say anything.

#![allow(
    clippy::unwrap_used,
    clippy::expect_used,
    clippy::panic,
    clippy::indexing_slicing
)]

use pns::heading_eval;
use pns_heading_core::HeadingSettings;
use pns_heading_core::angles::wrap_pi;
use pns_sim::{Activity, Scenario, SimSettings, Simulator};

/// The compass's error against the unit's true azimuth and its reported
/// 1-sigma, rad, per walking step from `from_s` to `to_s` of the commute.
fn compass_on_the_first_leg(seed: u64, from_s: f64, to_s: f64) -> Vec<(f64, f64)> {
    let sim = Simulator::new(Scenario::Commute, &SimSettings::default(), seed).unwrap();
    let mut estimator = heading_eval::estimator_for(&sim, HeadingSettings::default()).unwrap();
    let mut steps = Vec::new();
    for out in sim {
        let s = out.sample;
        if let Some(fix) = &s.gnss {
            assert!(
                fix.course_deg.is_nan(),
                "the commute's receiver gives positions only"
            );
        }
        let update = heading_eval::feed(&mut estimator, &s);
        let t_s = s.t_ns as f64 * 1e-9;
        if update.step.is_some() && out.truth.activity == Activity::Walking && t_s > from_s {
            if t_s > to_s {
                break;
            }
            let h = update.heading;
            let error = wrap_pi(h.compass_azimuth_rad - out.truth.yaw_deg.to_radians());
            steps.push((error, h.compass_sigma_rad));
        }
    }
    steps
}

#[test]
fn chords_calibrate_the_compass_on_the_first_straight_and_it_says_how_well() {
    // The last half minute of the first 35° street (2 min walked): only
    // the chords know the compass's offset there.
    let (mut inside, mut total, mut sigmas) = (0, 0, Vec::new());
    for seed in 1..=6 {
        let steps = compass_on_the_first_leg(seed, 130.0, 160.0);
        assert!(steps.len() > 20, "seed {seed}: {} steps", steps.len());
        let honest = steps.iter().filter(|(e, s)| e.abs() <= 2.0 * s).count();
        // Half a minute each: no seed far from the 90 % of them all.
        let own = honest as f64 / steps.len() as f64;
        assert!(own >= 0.8, "seed {seed}: {:.0} % inside 2σ", 100.0 * own);
        inside += honest;
        total += steps.len();
        sigmas.extend(steps.iter().map(|(_, s)| s.to_degrees()));
    }
    sigmas.sort_by(f64::total_cmp);
    let median_sigma = sigmas[sigmas.len() / 2];
    let share = inside as f64 / total as f64;
    assert!(share >= 0.9, "{:.0} % inside 2σ", 100.0 * share);
    // Measured with the short chords alone: 6.0°.
    assert!(
        median_sigma < 5.5,
        "median compass sigma {median_sigma:.1}°"
    );
}
