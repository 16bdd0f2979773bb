//! The step detector against the simulator's true heel strikes.

#![allow(
    clippy::unwrap_used,
    clippy::expect_used,
    clippy::panic,
    clippy::indexing_slicing
)]

use pns_heading_core::{HeadingEstimator, HeadingSettings, ImuInput};
use pns_sim::{Scenario, SimSettings, Simulator};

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

/// The urban walker waits at some street crossings (seed 2: three). The
/// first step from rest is short (0.3 m) and lands softly; the opening's
/// test may take one such for the push-off before it (seed 2: one of its
/// four starts).
#[test]
fn urban_step_count_is_within_one_of_the_true_steps() {
    assert_one_detection_per_true_step(Scenario::Urban, 2, 1);
}

/// Indoors the walker turns on the spot and stops; the detector (tuned by
/// method for weak hand-held signals, see steps.rs) may take up to two
/// settling bumps of 600 steps for steps: 0.3 %.
#[test]
fn indoor_step_count_with_stairs_is_within_two_of_the_true_steps() {
    assert_one_detection_per_true_step(Scenario::Indoor, 3, 2);
}

/// The steps of the calibration turns a walk begins with are flagged on
/// the spot, or pivots (which the navigation undoes at the turn's first
/// step on the spot; its tests check that part); walking steps are
/// neither. (A quick turn on the spot later in a walk, its steps as hard
/// as walking ones, is not seen: indoor seed 1 has one, of four steps.)
#[test]
fn steps_turning_on_the_spot_are_flagged_and_walking_ones_are_not() {
    for (scenario, seed) in [(Scenario::Stadium, 2), (Scenario::Indoor, 1)] {
        let sim = Simulator::new(scenario, &SimSettings::default(), seed).unwrap();
        let walk_from = sim
            .true_steps()
            .iter()
            .find(|s| !s.in_place)
            .map_or(u64::MAX, |s| s.t_ns);
        let truth: Vec<(u64, bool)> = sim
            .true_steps()
            .iter()
            .map(|s| (s.t_ns, s.in_place))
            .collect();
        // The calibration turns: runs of steps in place, seconds apart.
        let turns = truth
            .windows(2)
            .filter(|w| w[1].0 < walk_from && w[1].0 - w[0].0 > 2_000_000_000)
            .count()
            + 1;
        let mut est = HeadingEstimator::new(HeadingSettings::default()).unwrap();
        let (mut in_place, mut in_place_flagged, mut walking, mut walking_flagged) = (0, 0, 0, 0);
        for o in sim {
            let s = o.sample;
            let input = ImuInput::valid(s.t_ns, s.acc_mps2, s.gyro_radps, s.mag_ut);
            let Some(step) = est.update(&input).step else {
                continue;
            };
            let Some(&(_, place)) = truth.iter().min_by_key(|(t, _)| t.abs_diff(step.step.t_ns))
            else {
                continue;
            };
            let flagged = step.flags.turning_on_spot || step.flags.pivot;
            if place && step.step.t_ns < walk_from {
                in_place += 1;
                in_place_flagged += usize::from(flagged);
            } else if !place {
                walking += 1;
                walking_flagged += usize::from(flagged);
            }
        }
        assert!(
            in_place >= 30,
            "{scenario} seed {seed}: {in_place} steps in place"
        );
        // The first step of a turn comes before the turn is seen.
        assert!(
            in_place - in_place_flagged <= turns,
            "{scenario} seed {seed}: {in_place_flagged} of {in_place} steps in place flagged, {turns} turns"
        );
        assert!(
            walking_flagged * 100 <= walking,
            "{scenario} seed {seed}: {walking_flagged} of {walking} walking steps flagged"
        );
    }
}

/// The vertical excursion the detector measures over each level step is
/// the one the walker makes: the simulator's waist rises and falls by the
/// inverted pendulum's `l − √(l² − (L/2K)²)` for the step's true length L,
/// with the walker's own leg and K (drawn per seed), the amplitude varying
/// step to step by `gait.amplitude_std_pct`.
#[test]
fn each_level_steps_vertical_excursion_is_the_walkers() {
    for (scenario, seed) in [
        (Scenario::Urban, 2),
        (Scenario::Stadium, 5),
        (Scenario::Indoor, 8),
        (Scenario::Stadium, 8),
    ] {
        let sim = Simulator::new(scenario, &SimSettings::default(), seed).unwrap();
        let gait = sim.settings_in_force().gait.clone();
        let truth = sim.true_steps().to_vec();
        let usual = sim.usual_step_m();
        let mut est = HeadingEstimator::new(HeadingSettings::default()).unwrap();
        let mut detected = Vec::new();
        for o in sim.take(300 * 100) {
            let s = o.sample;
            let input = ImuInput::valid(s.t_ns, s.acc_mps2, s.gyro_radps, s.mag_ut);
            if let Some(step) = est.update(&input).step {
                detected.push(step.step);
            }
        }
        let excursion = |length: f64| {
            let (l, half) = (gait.leg_length_m, 0.5 * length / gait.pendulum_k);
            l - (l * l - half * half).sqrt()
        };
        let mut ratios = Vec::new();
        for d in &detected {
            let Some(k) = truth
                .iter()
                .position(|t| t.t_ns.abs_diff(d.t_ns) < 150_000_000)
            else {
                continue;
            };
            // Level walking at the usual step, the step before too (the
            // window is the interval between the two heel strikes).
            let level = |i: usize| {
                truth
                    .get(i)
                    .is_some_and(|t| !t.in_place && t.length_m > 0.85 * usual)
            };
            if k == 0 || !level(k) || !level(k - 1) || d.duration_s == 0.0 {
                continue;
            }
            let h = d.vertical_excursion_m.unwrap();
            ratios.push(h / excursion(truth[k].length_m));
        }
        ratios.sort_by(f64::total_cmp);
        let n = ratios.len();
        assert!(n > 200, "{scenario} seed {seed}: {n} steps");
        let median = ratios[n / 2];
        let (p10, p90) = (ratios[n / 10], ratios[9 * n / 10]);
        assert!(
            (median - 1.0).abs() < 0.05,
            "{scenario} seed {seed}: median {median:.3}"
        );
        assert!(
            p10 > 0.8 && p90 < 1.2,
            "{scenario} seed {seed}: p10 {p10:.3} p90 {p90:.3}"
        );
    }
}
