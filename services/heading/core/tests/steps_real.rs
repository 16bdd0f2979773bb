//! The step detector on real recordings (`../shared/data`, see its README):
//! a waist-worn Xsens with hand-checked foot contacts (ipol), phones held
//! in front of the chest (ipin), texting, in a pocket and swinging (tyrex).
//! The detector sees what the estimator gives it: the specific force
//! projected on the direction of gravity (low-pass filtered, turned with
//! the gyroscope: `GravityTracker` with the estimator's `attitude_tau_s`),
//! minus its norm.

#![allow(
    clippy::unwrap_used,
    clippy::expect_used,
    clippy::panic,
    clippy::indexing_slicing
)]

use nalgebra::Vector3;
use pns_heading_core::HeadingSettings;
use pns_heading_core::attitude::GravityTracker;
use pns_heading_core::steps::{StepDetector, StepSettings};
use std::path::{Path, PathBuf};

fn data_dir() -> Option<PathBuf> {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../../../shared/data");
    dir.is_dir().then_some(dir)
}

/// (t_s, specific force, angular rate) rows of a CSV v1 file.
fn read(path: &Path) -> Vec<(f64, Vector3<f64>, Vector3<f64>)> {
    let text = std::fs::read_to_string(path).unwrap();
    let mut lines = text.lines().filter(|l| !l.starts_with('#'));
    let header: Vec<&str> = lines.next().unwrap().split(',').collect();
    let col = |name: &str| header.iter().position(|h| *h == name).unwrap();
    let t = col("t_s");
    let acc = [col("ax"), col("ay"), col("az")];
    let gyro = [col("gx"), col("gy"), col("gz")];
    lines
        .filter_map(|l| {
            let f: Vec<&str> = l.split(',').collect();
            let v = |i: usize| f.get(i).and_then(|s| s.parse::<f64>().ok());
            let v3 = |c: [usize; 3]| Some(Vector3::new(v(c[0])?, v(c[1])?, v(c[2])?));
            Some((v(t)?, v3(acc)?, v3(gyro)?))
        })
        .collect()
}

/// Detected step times of a recording, s.
fn detect(path: &Path) -> Vec<f64> {
    let settings = HeadingSettings::default();
    let mut gravity = GravityTracker::new(settings.attitude_tau_s);
    let mut detector = StepDetector::new(StepSettings::default());
    let mut last_t: Option<f64> = None;
    let mut steps = Vec::new();
    for (t, f, w) in read(path) {
        let dt = last_t.map_or(0.01, |l| (t - l).clamp(1e-4, 0.2));
        last_t = Some(t);
        let down = gravity.update(Some(&f), Some(&w), dt).unwrap();
        let g = gravity.filtered().unwrap().norm();
        let up = -f.dot(&down) - g;
        if let Some(s) = detector.update((t * 1e9) as u64, up, dt) {
            steps.push(s.t_ns as f64 * 1e-9);
        }
    }
    steps
}

fn json_number(text: &str, key: &str) -> f64 {
    let at = text.find(&format!("\"{key}\"")).unwrap();
    let rest = &text[at + key.len() + 3..];
    let end = rest.find([',', '\n', '}']).unwrap();
    rest[..end].trim().parse().unwrap()
}

/// The heel strikes of an ipol truth, s: the end of each hand-checked
/// footstep `[lift, strike]` of either foot (the walk starts with the first
/// lift and ends with the last strike), sorted.
fn heel_strikes(text: &str) -> Vec<f64> {
    let mut strikes = Vec::new();
    for key in ["left_foot_events_s", "right_foot_events_s"] {
        let at = text.find(&format!("\"{key}\"")).unwrap();
        let rest = &text[at..];
        let list = &rest[rest.find('[').unwrap()..rest.find("]\n").unwrap()];
        let numbers: Vec<f64> = list
            .split(|c: char| !(c.is_ascii_digit() || c == '.' || c == '-'))
            .filter(|s| !s.is_empty())
            .map(|s| s.parse().unwrap())
            .collect();
        strikes.extend(numbers.chunks(2).map(|pair| pair[1]));
    }
    strikes.sort_by(f64::total_cmp);
    strikes
}

/// The walk of an ipol recording ends this long after its last heel
/// strike, s (where `pns eval` closes the loop).
const WALK_END_MARGIN_S: f64 = 1.0;

#[test]
fn waist_worn_walks_count_the_hand_checked_footsteps() {
    let Some(dir) = data_dir() else {
        eprintln!("no ../shared/data: skipped");
        return;
    };
    let (mut detected, mut footsteps) = (0.0, 0.0);
    let mut failures = Vec::new();
    for entry in std::fs::read_dir(dir.join("ipol")).unwrap() {
        let walk = entry.unwrap().path();
        let truth = std::fs::read_to_string(walk.join("truth-ipol.json")).unwrap();
        let strikes = heel_strikes(&truth);
        assert_eq!(strikes.len() as f64, json_number(&truth, "n_footsteps"));
        let start = json_number(&truth, "t_walk_start_s");
        let end = json_number(&truth, "t_walk_end_s") + WALK_END_MARGIN_S;
        let steps = detect(&walk.join("input.csv"));
        // The protocol's walk (10 m, U-turn, 10 m back): the first and the
        // last steps (slower, weaker) and the turn are the hard ones.
        let n = steps.iter().filter(|t| **t <= end).count() as i64;
        let expected = strikes.iter().filter(|t| **t <= end).count() as i64;
        eprintln!(
            "{}: {n} steps, {expected} footsteps in the walk; {} and {} in the recording",
            walk.display(),
            steps.len(),
            strikes.len()
        );
        if (n - expected).abs() > 2 {
            failures.push(format!(
                "{}: {n} steps, {expected} footsteps",
                walk.display()
            ));
        }
        // Standing before the walk: no phantom steps long before it starts.
        if let Some(early) = steps.iter().find(|t| **t < start - 1.0) {
            failures.push(format!("{}: a step at {early} s", walk.display()));
        }
        detected += steps.len() as f64;
        footsteps += strikes.len() as f64;
    }
    assert!(failures.is_empty(), "{failures:#?}");
    // Over whole recordings, with what the walkers did after the walk
    // (turns on the spot, shuffles: the same foot twice in a row).
    assert!(footsteps > 0.0);
    assert!(
        (detected - footsteps).abs() <= 0.03 * footsteps,
        "{detected} steps for {footsteps} footsteps"
    );
}

#[test]
fn hand_held_phones_give_a_plausible_cadence() {
    let Some(dir) = data_dir() else {
        eprintln!("no ../shared/data: skipped");
        return;
    };
    for collection in ["ipin", "tyrex"] {
        for entry in std::fs::read_dir(dir.join(collection)).unwrap() {
            let walk = entry.unwrap().path();
            // A hand swinging at the side peaks once per stride in the
            // vertical: that needs the full specific force (see steps.rs).
            if walk.to_string_lossy().contains("Swinging") {
                continue;
            }
            let steps = detect(&walk.join("input.csv"));
            assert!(steps.len() > 50, "{}: {}", walk.display(), steps.len());
            // Within a bout, steps are 0.3-2 s apart and mostly at a walking
            // cadence (1-2.5 steps/s; a slow walk between obstacles, as in
            // the Tyrex walks with magnetic perturbations, is near 1). The
            // two steps of a stride need not be alike (a phone in a back
            // pocket, on one leg, feels one heel strike early and one
            // late), so the cadence is judged by the half stride: the mean
            // of two consecutive intervals.
            let intervals: Vec<f64> = steps.windows(2).map(|w| w[1] - w[0]).collect();
            let half_strides: Vec<f64> = intervals
                .windows(2)
                .filter(|w| w[0] < 2.0 && w[1] < 2.0)
                .map(|w| 0.5 * (w[0] + w[1]))
                .collect();
            let walking = half_strides
                .iter()
                .filter(|d| (0.4..1.0).contains(*d))
                .count();
            assert!(
                walking as f64 > 0.8 * half_strides.len() as f64,
                "{}: {walking} of {} half strides at a walking cadence",
                walk.display(),
                half_strides.len()
            );
        }
    }
}
