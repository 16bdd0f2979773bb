//! A 120-s magnetic disturbance while walking straight: the gyroscope
//! bridges it, adding no more than 2° of heading error, where the compass
//! alone is tens of degrees off.

#![allow(
    clippy::unwrap_used,
    clippy::expect_used,
    clippy::panic,
    clippy::indexing_slicing
)]

use nalgebra::{Matrix3, Rotation3, Vector3};
use pns_acquisition_core::sim::{Activity, Scenario, SimOutput, SimSettings, Simulator};
use pns_heading_core::angles::wrap_pi;
use pns_heading_core::{AzimuthSource, HeadingEstimator, HeadingSettings, ImuInput};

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

/// Mean azimuth-of-walk error over the steps in [from, to) seconds.
fn mean_error(settings: HeadingSettings, outputs: &[SimOutput], from_s: f64, to_s: f64) -> f64 {
    let mut est = HeadingEstimator::new(settings).unwrap();
    let mut errors = Vec::new();
    for o in outputs {
        let s = o.sample;
        let u = est.update(&ImuInput::valid(s.t_ns, s.acc_mps2, s.gyro_radps, s.mag_ut));
        let t = s.t_ns as f64 * 1e-9;
        if let Some(step) = u.step
            && (from_s..to_s).contains(&t)
        {
            errors.push(wrap_pi(step.azimuth_rad - o.truth.heading_deg.to_radians()).to_degrees());
        }
    }
    assert!(errors.len() > 10, "steps in [{from_s}, {to_s})");
    errors.iter().sum::<f64>() / errors.len() as f64
}

#[test]
fn a_two_minute_disturbance_walking_straight_adds_at_most_two_degrees() {
    let sim = Simulator::new(Scenario::Urban, &SimSettings::default(), 2).unwrap();
    let declination = sim.metadata().declination_deg.unwrap();
    let truth = sim.sensor_truth();
    let soft = Matrix3::from_row_slice(&truth.soft_iron.concat());
    let mut outputs: Vec<SimOutput> = sim.collect();
    let (a, b) = longest_straight(&outputs);
    let t0 = outputs[a].sample.t_ns as f64 * 1e-9 + 15.0;
    let t1 = t0 + DISTURBED_S;
    assert!(
        outputs[b].sample.t_ns as f64 * 1e-9 > t1 + 5.0,
        "a straight leg of {:.0} s is too short",
        (outputs[b].sample.t_ns - outputs[a].sample.t_ns) as f64 * 1e-9
    );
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
    let before = mean_error(settings, &outputs, t0 - 12.0, t0 - 2.0);
    let end = mean_error(settings, &outputs, t1 - 10.0, t1);
    assert!(
        (end - before).abs() <= 2.0,
        "fused: {before:.2}° before, {end:.2}° at the end of the disturbance"
    );
    let compass = HeadingSettings {
        azimuth_source: AzimuthSource::Compass,
        ..settings
    };
    let compass_end = mean_error(compass, &outputs, t1 - 10.0, t1);
    assert!(
        compass_end.abs() > 15.0,
        "the disturbance must matter: compass {compass_end:.1}°"
    );
}
