//! The horizontal calibration fitted from the simulator's calibration turn
//! recovers the unit's hard and soft iron: the calibrated field is the true
//! horizontal Earth field within 2 %.

#![allow(
    clippy::unwrap_used,
    clippy::expect_used,
    clippy::panic,
    clippy::indexing_slicing
)]

use nalgebra::{Rotation3, Vector3};
use pns_heading_core::attitude::Attitude;
use pns_heading_core::calibration::{HorizontalModel, fit_horizontal_with};
use pns_heading_core::compass::{Horizontal, tilt_compensate};
use pns_sim::{Activity, Scenario, SimSettings, Simulator};

/// The turn-on-the-spot samples of a noise-free stadium walk, tilt
/// compensated with the true attitude, and the true horizontal field for each.
/// The unit is drawn per seed, but with its magnetometer aligned with the
/// IMU: a misalignment is no iron, and the truth here models iron only.
fn turn_samples(seed: u64) -> (Vec<Horizontal>, Vec<Horizontal>) {
    let mut settings = SimSettings::default();
    settings.mag.noise_ut = 0.0;
    settings.variation.mag_misalignment_deg = 0.0;
    let sim = Simulator::new(Scenario::Stadium, &settings, seed).unwrap();
    let truth = sim.sensor_truth();
    let earth = Vector3::from(truth.earth_field_ned_ut);
    let mut measured = Vec::new();
    let mut expected = Vec::new();
    for o in sim {
        if o.truth.activity != Activity::TurningOnSpot {
            continue;
        }
        let (yaw, pitch, roll) = (
            o.truth.yaw_deg.to_radians(),
            o.truth.pitch_deg.to_radians(),
            o.truth.roll_deg.to_radians(),
        );
        let attitude = Attitude {
            pitch_rad: pitch,
            roll_rad: roll,
        };
        measured.push(tilt_compensate(&Vector3::from(o.sample.mag_ut), &attitude));
        // The Earth's field (NED, true north) in the level frame of the unit's heading.
        let level = Rotation3::from_axis_angle(&Vector3::z_axis(), yaw).inverse() * earth;
        expected.push(Horizontal {
            hx_ut: level.x,
            hy_ut: level.y,
        });
    }
    (measured, expected)
}

fn relative_error(fit_model: HorizontalModel, seed: u64) -> f64 {
    let (measured, expected) = turn_samples(seed);
    assert!(measured.len() > 1000, "a calibration turn is simulated");
    let fit = fit_horizontal_with(&measured, 0.05, fit_model).unwrap();
    let h = expected[0].norm();
    // The fit keeps the measured radius; compare directions and the radius ratio separately.
    let scale = expected.iter().map(Horizontal::norm).sum::<f64>()
        / measured
            .iter()
            .map(|m| fit.calibration.apply(*m).norm())
            .sum::<f64>();
    let mean_sq = measured
        .iter()
        .zip(&expected)
        .map(|(m, e)| {
            let c = fit.calibration.apply(*m);
            ((c.hx_ut * scale - e.hx_ut).powi(2) + (c.hy_ut * scale - e.hy_ut).powi(2)) / (h * h)
        })
        .sum::<f64>()
        / measured.len() as f64;
    mean_sq.sqrt()
}

#[test]
fn ellipse_calibration_from_the_turn_recovers_the_iron_within_two_percent() {
    for seed in [1, 2, 3] {
        let e = relative_error(HorizontalModel::Ellipse, seed);
        assert!(
            e < 0.02,
            "seed {seed}: calibrated field off by {:.2} % RMS",
            100.0 * e
        );
    }
}

#[test]
fn the_papers_four_parameters_leave_the_cross_term_of_the_soft_iron() {
    // The simulated soft iron has 2 % cross terms: the axis-aligned model
    // cannot take them out, the ellipse model can.
    let paper = relative_error(HorizontalModel::Paper, 1);
    let ellipse = relative_error(HorizontalModel::Ellipse, 1);
    assert!(ellipse < paper, "ellipse {ellipse} vs paper {paper}");
    assert!(
        paper < 0.05,
        "the paper's model is still a calibration: {paper}"
    );
}
