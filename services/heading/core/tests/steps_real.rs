//! The step detector on real recordings (`../shared/data`, see its README):
//! a waist-worn Xsens with hand-checked foot contacts (ipol), phones held
//! in front of the chest (ipin), texting, in a pocket and swinging (tyrex).
//! The detector sees what the estimator gives it: the specific force
//! projected on its low-pass-filtered direction, minus its norm.

#![allow(
    clippy::unwrap_used,
    clippy::expect_used,
    clippy::panic,
    clippy::indexing_slicing
)]

use nalgebra::Vector3;
use pns_heading_core::attitude::LowPass3;
use pns_heading_core::steps::{StepDetector, StepSettings};
use std::path::{Path, PathBuf};

fn data_dir() -> Option<PathBuf> {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../../../shared/data");
    dir.is_dir().then_some(dir)
}

/// (t_s, specific force) rows of a CSV v1 file.
fn read(path: &Path) -> Vec<(f64, [f64; 3])> {
    let text = std::fs::read_to_string(path).unwrap();
    let mut lines = text.lines().filter(|l| !l.starts_with('#'));
    let header: Vec<&str> = lines.next().unwrap().split(',').collect();
    let col = |name: &str| header.iter().position(|h| *h == name).unwrap();
    let (t, ax, ay, az) = (col("t_s"), col("ax"), col("ay"), col("az"));
    lines
        .filter_map(|l| {
            let f: Vec<&str> = l.split(',').collect();
            let v = |i: usize| f.get(i).and_then(|s| s.parse::<f64>().ok());
            Some((v(t)?, [v(ax)?, v(ay)?, v(az)?]))
        })
        .collect()
}

/// Detected step times of a recording, s.
fn detect(path: &Path) -> Vec<f64> {
    let mut lp = LowPass3::new(1.0);
    let mut detector = StepDetector::new(StepSettings::default());
    let mut last_t: Option<f64> = None;
    let mut steps = Vec::new();
    for (t, acc) in read(path) {
        let dt = last_t.map_or(0.01, |l| (t - l).clamp(1e-4, 0.2));
        last_t = Some(t);
        let f = Vector3::from(acc);
        let f_lp = lp.update(f, dt);
        let g = f_lp.norm();
        let up = f.dot(&f_lp) / g - g;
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

#[test]
fn waist_worn_walks_count_the_hand_checked_footsteps() {
    let Some(dir) = data_dir() else {
        eprintln!("no ../shared/data: skipped");
        return;
    };
    let (mut detected, mut footsteps) = (0.0, 0.0);
    for entry in std::fs::read_dir(dir.join("ipol")).unwrap() {
        let walk = entry.unwrap().path();
        let truth = std::fs::read_to_string(walk.join("truth-ipol.json")).unwrap();
        let expected = json_number(&truth, "n_footsteps");
        let start = json_number(&truth, "t_walk_start_s");
        let steps = detect(&walk.join("input.csv"));
        let n = steps.len() as f64;
        eprintln!("{}: {n} steps, {expected} footsteps", walk.display());
        // Walks of 33-39 footsteps: the first and the last (slower, weaker)
        // are the hard ones.
        assert!(
            (n - expected).abs() <= 2.0,
            "{}: {n} steps, {expected} footsteps",
            walk.display()
        );
        // Standing before the walk: no phantom steps long before it starts.
        assert!(
            steps.iter().all(|t| *t > start - 1.0),
            "{}: {steps:?}",
            walk.display()
        );
        detected += n;
        footsteps += expected;
    }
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
            // Within a bout, steps are 0.3-2 s apart and mostly near a
            // walking cadence (1.2-2.5 Hz).
            let intervals: Vec<f64> = steps
                .windows(2)
                .map(|w| w[1] - w[0])
                .filter(|d| *d < 2.0)
                .collect();
            let walking = intervals
                .iter()
                .filter(|d| (0.4..0.85).contains(*d))
                .count();
            assert!(
                walking as f64 > 0.7 * intervals.len() as f64,
                "{}: {walking} of {} intervals at a walking cadence",
                walk.display(),
                intervals.len()
            );
        }
    }
}
