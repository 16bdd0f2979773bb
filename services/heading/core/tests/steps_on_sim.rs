//! The step detector against the simulator's true heel strikes.

#![allow(
    clippy::unwrap_used,
    clippy::expect_used,
    clippy::panic,
    clippy::indexing_slicing
)]

use pns_acquisition_core::sim::{Scenario, SimSettings, Simulator};
use pns_heading_core::{HeadingEstimator, HeadingSettings, ImuInput};

/// Detected step times and the true ones, over the whole scenario.
fn detect(scenario: Scenario, seed: u64) -> (Vec<u64>, Vec<u64>) {
    let sim = Simulator::new(scenario, &SimSettings::default(), seed).unwrap();
    let truth: Vec<u64> = sim.true_steps().iter().map(|s| s.t_ns).collect();
    let mut est = HeadingEstimator::new(HeadingSettings::default()).unwrap();
    let mut detected = Vec::new();
    for o in sim {
        let s = o.sample;
        let input = ImuInput::valid(s.t_ns, s.acc_mps2, s.gyro_radps, s.mag_ut);
        if let Some(step) = est.update(&input).step {
            detected.push(step.step.t_ns);
        }
    }
    (detected, truth)
}

/// Every true step has exactly one detection within 40 % of its step
/// period (on stairs the vertical peak is the push up, after the foot
/// lands), and at most `allowed` detections are unmatched or missed.
fn assert_one_detection_per_true_step(scenario: Scenario, seed: u64, allowed: usize) {
    let (detected, truth) = detect(scenario, seed);
    let mut unmatched_truth = Vec::new();
    let mut used = vec![false; detected.len()];
    for (i, t) in truth.iter().enumerate() {
        let period = truth
            .get(i + 1)
            .map_or(550_000_000, |next| (next - t).min(1_000_000_000));
        let window = period * 2 / 5;
        match detected
            .iter()
            .enumerate()
            .find(|(k, d)| !used[*k] && d.abs_diff(*t) <= window)
        {
            Some((k, _)) => used[k] = true,
            None => unmatched_truth.push(*t as f64 * 1e-9),
        }
    }
    let phantom: Vec<f64> = detected
        .iter()
        .zip(&used)
        .filter(|(_, u)| !**u)
        .map(|(d, _)| *d as f64 * 1e-9)
        .collect();
    assert!(
        unmatched_truth.len() + phantom.len() <= allowed,
        "{scenario} seed {seed}: {} true, {} detected; missed at {unmatched_truth:?}; phantom at {phantom:?}",
        truth.len(),
        detected.len()
    );
}

#[test]
fn stadium_step_count_equals_the_true_steps() {
    assert_one_detection_per_true_step(Scenario::Stadium, 1, 0);
}

#[test]
fn urban_step_count_equals_the_true_steps() {
    assert_one_detection_per_true_step(Scenario::Urban, 2, 0);
}

/// Indoors the walker turns on the spot and stops; the detector (tuned by
/// method for weak hand-held signals, see steps.rs) may take up to two
/// settling bumps of 600 steps for steps: 0.3 %.
#[test]
fn indoor_step_count_with_stairs_is_within_two_of_the_true_steps() {
    assert_one_detection_per_true_step(Scenario::Indoor, 3, 2);
}
