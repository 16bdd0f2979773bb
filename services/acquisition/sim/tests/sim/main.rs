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

use pns_sim::{Scenario, SimOutput, SimSettings, Simulator};

mod compass;
mod determinism;
mod gait;
mod rest;
mod route;
mod sensors;
mod settings;

/// A whole run of `scenario`: the simulator as built and every sample.
fn run(scenario: Scenario, settings: &SimSettings, seed: u64) -> (Simulator, Vec<SimOutput>) {
    let sim = Simulator::new(scenario, settings, seed).unwrap();
    let rows = sim.clone().collect();
    (sim, rows)
}
