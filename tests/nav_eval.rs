//! `pns eval nav`: the whole pipeline over seeds of the simulator, scored
//! against the truth; the command's table and JSON, and their seeds'
//! independence of how many walks run at once.

#![allow(
    clippy::unwrap_used,
    clippy::expect_used,
    clippy::panic,
    clippy::indexing_slicing
)]

mod common;

use common::*;
use std::time::Duration;

#[test]
fn pns_eval_nav_scores_every_seed_and_does_not_depend_on_the_jobs() {
    let sb = Sandbox::new("evalnav");
    let args = |jobs: &'static str| {
        [
            "eval",
            "nav",
            "--scenario",
            "stadium",
            "--seeds",
            "2",
            "--turn",
            "with",
            "--jobs",
            jobs,
            "--json",
        ]
    };
    let one = sb.run(&args("1"), Duration::from_secs(120));
    assert_success(&one);
    let two = sb.run(&args("2"), Duration::from_secs(120));
    assert_success(&two);
    assert_eq!(one.stdout, two.stdout, "the seeds do not depend on --jobs");

    let text = String::from_utf8_lossy(&one.stdout);
    let lines: Vec<serde_json::Value> = text
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect();
    assert_eq!(lines.len(), 1, "{text}");
    let l = &lines[0];
    assert_eq!(l["scenario"], "stadium");
    assert_eq!(l["calibration_turn"], true);
    assert_eq!(l["seeds"], 2);
    // The stadium's open sky: the track holds to its fixes and its sigma
    // covers it (what docs/navigation.md reports over 50 seeds).
    let ratio = l["p95_over_hacc_worst"].as_f64().unwrap();
    assert!((0.2..2.5).contains(&ratio), "p95 / hacc {ratio}");
    let inside = l["inside_two_drms_min"].as_f64().unwrap();
    assert!((0.9..=1.0).contains(&inside), "inside 2DRMS {inside}");
    let end = l["end_error_worst_pct"].as_f64().unwrap();
    assert!((0.0..2.0).contains(&end), "end error {end} %");
    assert!(l["horizontal_p95_worst_m"].as_f64().unwrap() > 0.0);
    // Quiet: an evaluation does not log every walk's stages.
    let stderr = String::from_utf8_lossy(&one.stderr);
    assert!(!stderr.contains("end of stream"), "{stderr}");

    let table = sb.run(
        &["eval", "nav", "--scenario", "stadium", "--turn", "with"],
        Duration::from_secs(120),
    );
    assert_success(&table);
    let table = String::from_utf8_lossy(&table.stdout);
    assert!(table.contains("p95 / mean hacc"), "{table}");
    assert!(table.contains("stadium, with turn"), "{table}");
}
