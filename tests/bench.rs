//! `pns bench` end to end at a tiny duration: every transport runs the
//! same pipeline on the same walk and reports sane counts. Times are not
//! asserted (the machine is shared); the benchmark itself judges them.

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
fn pns_bench_measures_all_three_transports_on_the_same_walk() {
    let sb = Sandbox::new("bench");
    let json = sb.path("bench.json");
    let bench = ["bench", "--duration", "1", "--rates", "1000", "--no-load"];
    let system = ["--prefix", &sb.prefix, "--domain", TEST_DOMAIN];
    let out = sb.run(
        &[&bench[..], &system, &["--json", arg(&json)]].concat(),
        Duration::from_secs(120),
    );
    assert_success(&out);
    let table = String::from_utf8_lossy(&out.stdout);
    assert!(table.contains("iceoryx2 : UDS : in-process"), "{table}");

    let report: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&json).unwrap()).unwrap();
    assert_eq!(report["format"], "pns-bench/v1");
    assert!(report["machine"]["nproc"].as_u64().unwrap() >= 1);
    let runs = report["runs"].as_array().unwrap();
    let transports: Vec<&str> = runs
        .iter()
        .map(|r| r["transport"].as_str().unwrap())
        .collect();
    assert_eq!(transports, ["iceoryx2", "uds", "in-process"]);
    // 1 s at 1 kHz: 10 s of the 100 Hz walk, replayed at 10x.
    for r in runs {
        let t = r["transport"].as_str().unwrap();
        assert_eq!(r["rate"], "1 kHz", "{t}");
        assert_eq!(r["samples"], 1001, "{t}: {r}");
        assert_eq!(r["dropped"], 0, "{t}: {r}");
        assert!(r["notes"].as_array().unwrap().is_empty(), "{t}: {r}");
        let steps = r["steps"].as_u64().unwrap();
        assert!(steps >= 5, "{t}: {steps} steps");
        assert_eq!(r["steps"], runs[0]["steps"], "{t}: same walk, same steps");
        assert_eq!(r["e2e"]["count"], steps, "{t}: one e2e sample per solution");
        assert_eq!(r["heading_to_nav"]["count"], steps, "{t}");
        assert!(
            r["imu_to_heading"]["count"].as_u64().unwrap() >= 1000,
            "{t}"
        );
        let e2e = &r["e2e"];
        let p50 = e2e["p50_us"].as_f64().unwrap();
        assert!(
            p50 > 0.0 && p50 <= e2e["max_us"].as_f64().unwrap(),
            "{t}: {e2e}"
        );
        let cpu: Vec<&str> = r["cpu"]
            .as_array()
            .unwrap()
            .iter()
            .map(|c| c["process"].as_str().unwrap())
            .collect();
        for p in ["acquisition", "heading", "navigation"] {
            assert!(cpu.contains(&p), "{t}: no CPU for {p}: {cpu:?}");
        }
        assert!(r["cpu_total_pct"].as_f64().unwrap() > 0.0, "{t}");
    }
    let ratios = report["ratios"].as_array().unwrap();
    assert!(
        ratios
            .iter()
            .any(|r| r["statistic"] == "e2e_p99" && r["uds"].as_f64().is_some()),
        "{ratios:?}"
    );
    sb.assert_clean();
}
