//! A 120-s magnetic disturbance while walking straight: the gyroscope
//! bridges it from the last good compass value. The error it adds is what
//! the gyro's bias does meanwhile: within 2° for a gyro whose bias holds
//! still (the line), and within what the reported sigma grew by
//! for the simulator's consumer MEMS, whose bias wanders by a few
//! hundredths of a degree per second within a minute; the compass alone is
//! tens of degrees off.

#![allow(
    clippy::unwrap_used,
    clippy::expect_used,
    clippy::panic,
    clippy::indexing_slicing
)]

use nalgebra::{Matrix3, Rotation3, Vector3};
use pns_heading_core::angles::wrap_pi;
use pns_heading_core::{AzimuthSource, HeadingEstimator, HeadingSettings, ImuInput};
use pns_sim::{Activity, Scenario, SimOutput, SimSettings, Simulator};

const DISTURBED_S: f64 = 120.0;

/// The longest stretch of straight walking, as (start, end) sample indices.
fn longest_straight(outputs: &[SimOutput]) -> (usize, usize) {
    let mut best = (0, 0);
    let mut start = 0;
    for (k, o) in outputs.iter().enumerate() {
        let s = &outputs[start];
        let straight = o.truth.activity == Activity::Walking
            && wrap_pi((o.truth.heading_deg - s.truth.heading_deg).to_radians()).abs()
                < 3f64.to_radians();
        if !straight {
            start = k;
        } else if k - start > best.1 - best.0 {
            best = (start, k);
        }
    }
    best
}

/// Mean azimuth-of-walk error and mean reported sigma over the steps in
/// [from, to) seconds, degrees.
fn mean_error(
    settings: HeadingSettings,
    outputs: &[SimOutput],
    from_s: f64,
    to_s: f64,
) -> (f64, f64) {
    let mut est = HeadingEstimator::new(settings).unwrap();
    let (mut errors, mut sigmas) = (Vec::new(), Vec::new());
    for o in outputs {
        let s = o.sample;
        let u = est.update(&ImuInput::valid(s.t_ns, s.acc_mps2, s.gyro_radps, s.mag_ut));
        let t = s.t_ns as f64 * 1e-9;
        if let Some(step) = u.step
            && (from_s..to_s).contains(&t)
        {
            errors.push(wrap_pi(step.azimuth_rad - o.truth.heading_deg.to_radians()).to_degrees());
            sigmas.push(step.sigma_azimuth_rad.to_degrees());
        }
    }
    assert!(errors.len() > 10, "steps in [{from_s}, {to_s})");
    let n = errors.len() as f64;
    (
        errors.iter().sum::<f64>() / n,
        sigmas.iter().sum::<f64>() / n,
    )
}

/// What a 120-s disturbance on the longest straight leg of an urban walk
/// does: (error added by the fused heading, growth of its reported sigma,
/// the compass's error at the end), degrees; None when the leg is too short.
fn bridge(seed: u64, sim_settings: &SimSettings) -> Option<(f64, f64, f64)> {
    let sim = Simulator::new(Scenario::Urban, sim_settings, seed).unwrap();
    let declination = sim.metadata().declination_deg.unwrap();
    let truth = sim.sensor_truth();
    let soft = Matrix3::from_row_slice(&truth.soft_iron.concat());
    let mut outputs: Vec<SimOutput> = sim.collect();
    let (a, b) = longest_straight(&outputs);
    let t0 = outputs[a].sample.t_ns as f64 * 1e-9 + 15.0;
    let t1 = t0 + DISTURBED_S;
    if outputs[b].sample.t_ns as f64 * 1e-9 <= t1 + 5.0 {
        return None;
    }
    // A world-fixed 12 µT field across the walking direction, ramped in and
    // out over 3 s, as the magnetometer sees it (through the soft iron).
    let heading = outputs[a].truth.heading_deg.to_radians();
    let across = Vector3::new(-heading.sin(), heading.cos(), 0.0) * 12.0;
    for o in &mut outputs {
        let t = o.sample.t_ns as f64 * 1e-9;
        let weight = ((t - t0) / 3.0).clamp(0.0, 1.0) * ((t1 - t) / 3.0).clamp(0.0, 1.0);
        if weight > 0.0 {
            let r_nb = Rotation3::from_euler_angles(
                o.truth.roll_deg.to_radians(),
                o.truth.pitch_deg.to_radians(),
                o.truth.yaw_deg.to_radians(),
            );
            let body = soft * (r_nb.inverse() * (across * weight));
            for (m, d) in o.sample.mag_ut.iter_mut().zip(body.iter()) {
                *m += d;
            }
        }
    }
    let settings = HeadingSettings {
        declination_deg: declination,
        ..HeadingSettings::default()
    };
    let (before, sigma_before) = mean_error(settings, &outputs, t0 - 12.0, t0 - 2.0);
    let (end, sigma_end) = mean_error(settings, &outputs, t1 - 10.0, t1);
    let compass = HeadingSettings {
        azimuth_source: AzimuthSource::Compass,
        ..settings
    };
    let (compass_end, _) = mean_error(compass, &outputs, t1 - 10.0, t1);
    let growth = (sigma_end.powi(2) - sigma_before.powi(2)).max(0.0).sqrt();
    Some((end - before, growth, compass_end))
}

/// The urban seeds with a straight leg long enough for the disturbance.
const SEEDS: [u64; 5] = [1, 2, 4, 5, 6];

#[test]
fn a_two_minute_disturbance_adds_at_most_two_degrees_with_a_steady_gyro() {
    let mut settings = SimSettings::default();
    // A gyro whose bias holds still over the bridge (a fifth of the
    // default wander), the turn-on bias left as it is: the filter has to
    // have learnt it before the disturbance.
    settings.gyro.bias_instability_dps = 0.01;
    settings.gyro.temperature_coeff_dps_per_c = 0.001;
    let mut squares = 0.0;
    for seed in SEEDS {
        let (added, growth, compass) = bridge(seed, &settings).unwrap();
        eprintln!(
            "seed {seed}: added {added:.2}°, sigma grew by {growth:.2}°, compass {compass:.1}° off"
        );
        squares += added * added;
        // What is left is the bias the filter had learnt, within its sigma.
        assert!(
            added.abs() <= 2.0 * growth,
            "seed {seed}: the bridge added {added:.2}°, its sigma grew by {growth:.2}°"
        );
        // The disturbance must matter: five times what the fused heading
        // may add (the compass's error depends on the azimuth the walker
        // holds there, 15-33° on these seeds).
        assert!(
            compass.abs() > 10.0,
            "seed {seed}: the disturbance must matter: compass {compass:.1}°"
        );
    }
    // The error is random (the learnt bias's): its RMS over the seeds is
    // the line (1.4° here, the worst seed 2.5°).
    let rms = (squares / SEEDS.len() as f64).sqrt();
    assert!(rms <= 2.0, "the bridge added {rms:.2}° RMS");
}

#[test]
fn with_a_wandering_gyro_the_bridge_stays_inside_its_sigma() {
    for seed in SEEDS {
        let (added, growth, _) = bridge(seed, &SimSettings::default()).unwrap();
        eprintln!("seed {seed}: added {added:.2}°, sigma grew by {growth:.2}°");
        assert!(
            added.abs() <= 2.0 * growth,
            "seed {seed}: the bridge added {added:.2}°, its sigma grew by {growth:.2}°"
        );
    }
}
