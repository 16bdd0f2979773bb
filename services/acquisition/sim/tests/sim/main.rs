//! The walk simulator's integration tests, one module per subject, in one
//! test binary.

// Test code (helpers outside #[test] functions too): unwrap, index, and
// tweak default settings field by field.
#![allow(
    clippy::unwrap_used,
    clippy::expect_used,
    clippy::panic,
    clippy::indexing_slicing,
    clippy::field_reassign_with_default
)]

use nalgebra::{Matrix3, Rotation3, Vector3};
use pns_sim::{Scenario, SensorTruth, SimOutput, SimSettings, Simulator};

mod compass;
mod determinism;
mod gait;
mod rest;
mod route;
mod sensors;
mod settings;
mod variation;

/// A whole run of `scenario`: the simulator as built and every sample.
fn run(scenario: Scenario, settings: &SimSettings, seed: u64) -> (Simulator, Vec<SimOutput>) {
    let sim = Simulator::new(scenario, settings, seed).unwrap();
    let rows = sim.clone().collect();
    (sim, rows)
}

/// The field in the body frame from a magnetometer reading, through the
/// true iron model inverted: m = S·Mᵀ·b + h, so b = M·S⁻¹·(m − h).
fn calibrated(truth: &SensorTruth, mag_ut: Vector3<f64>) -> Vector3<f64> {
    let soft = Matrix3::from(truth.soft_iron).transpose();
    let [roll, pitch, yaw] = truth.mag_misalignment_deg.map(f64::to_radians);
    let m = Rotation3::from_euler_angles(roll, pitch, yaw);
    m * (soft.try_inverse().unwrap() * (mag_ut - Vector3::from(truth.hard_iron_ut)))
}
