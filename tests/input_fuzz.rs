//! The input property harness (issue 18): one corrupted row of a CSV v1
//! walk, whatever the corruption, changes the track by at most that row's
//! step, is counted when it cannot be used, never refuses the file, and
//! the multi-process pipeline gives the in-process answer on the same
//! input. A file with nothing usable exits non-zero.
//!
//! Fixed seed; `PNS_FUZZ_CASES=N` runs more cases (CI runs the default).

#![allow(
    clippy::unwrap_used,
    clippy::expect_used,
    clippy::panic,
    clippy::indexing_slicing
)]

mod common;

use common::Sandbox;
use proptest::prelude::*;
use proptest::test_runner::{Config, RngAlgorithm, TestCaseError, TestRng, TestRunner};
use std::path::Path;
use std::time::Duration;

/// What a run's `summary.json` says of the walk.
#[derive(Debug, Clone, PartialEq)]
struct Walk {
    steps: u64,
    distance_m: f64,
    end_east_m: f64,
    end_north_m: f64,
    last_step_s: f64,
    rows_rejected: u64,
    fields_ignored: u64,
}

fn walk_of(out: &Path) -> Walk {
    let text = std::fs::read_to_string(out.join("summary.json")).unwrap();
    let s: serde_json::Value = serde_json::from_str(&text).unwrap();
    let track = std::fs::read_to_string(out.join("track.csv")).unwrap();
    let last_step_s = track
        .lines()
        .last()
        .and_then(|l| l.split(',').next())
        .and_then(|t| t.parse().ok())
        .unwrap_or(0.0);
    Walk {
        steps: s["steps"].as_u64().unwrap(),
        distance_m: s["distance_m"].as_f64().unwrap(),
        end_east_m: s["end_east_m"].as_f64().unwrap(),
        end_north_m: s["end_north_m"].as_f64().unwrap(),
        last_step_s,
        rows_rejected: s["rows_rejected"].as_u64().unwrap(),
        fields_ignored: s["fields_ignored"].as_u64().unwrap_or(0),
    }
}

/// One way to spoil one row.
#[derive(Debug, Clone)]
enum Spoil {
    /// A field replaced by this text.
    Field(usize, String),
    /// A field replaced by bytes that are not UTF-8.
    Bytes(usize, Vec<u8>),
    /// The row cut after this many bytes.
    Cut(usize),
    /// The row doubled.
    Doubled,
    /// The row gone.
    Gone,
    /// The row's time moved by this many seconds.
    Time(f64),
}

impl Spoil {
    /// The row cannot be used whole: it must show in the counts.
    fn must_count(&self, row: &str) -> bool {
        match self {
            Spoil::Field(column, text) => {
                let old = row.split(',').nth(*column).unwrap_or("");
                let usable = text.parse::<f64>().is_ok_and(f64::is_finite);
                // An empty optional field is a missing one, as in any row.
                !(usable || (text.is_empty() && (old.is_empty() || *column >= 10))) && text != old
            }
            Spoil::Bytes(..) | Spoil::Doubled => true,
            Spoil::Cut(n) => *n < row.len(),
            Spoil::Gone => false,
            // Within a sample period it is a jittered, still good time.
            Spoil::Time(dt) => dt.abs() >= 0.01,
        }
    }

    fn apply(&self, row: &str) -> Vec<u8> {
        let mut fields: Vec<Vec<u8>> = row.split(',').map(|f| f.as_bytes().to_vec()).collect();
        match self {
            Spoil::Field(column, text) => {
                let column = column % fields.len();
                fields[column] = text.as_bytes().to_vec();
            }
            Spoil::Bytes(column, bytes) => {
                let column = column % fields.len();
                fields[column] = bytes.clone();
            }
            Spoil::Cut(n) => return row.as_bytes()[..(*n).min(row.len())].to_vec(),
            Spoil::Doubled => return [row, "\n", row].concat().into_bytes(),
            Spoil::Gone => return Vec::new(),
            Spoil::Time(dt) => {
                let t: f64 = row.split(',').next().unwrap().parse().unwrap();
                fields[0] = format!("{}", t + dt).into_bytes();
            }
        }
        fields.join(&b","[..])
    }
}

fn spoil() -> impl Strategy<Value = Spoil> {
    let text = prop_oneof![
        Just("nan".to_owned()),
        Just("inf".to_owned()),
        Just("-inf".to_owned()),
        Just("1e20".to_owned()),
        Just("-1e308".to_owned()),
        Just("1e309".to_owned()),
        Just(String::new()),
        Just("30.0.5".to_owned()),
        Just("1..5".to_owned()),
        Just("0x10".to_owned()),
        "[ -~]{1,12}",
        (-1e6f64..1e6).prop_map(|v| v.to_string()),
    ];
    prop_oneof![
        4 => (0usize..19, text).prop_map(|(c, t)| Spoil::Field(c, t)),
        1 => (0usize..19, proptest::collection::vec(0x80u8..=0xff, 1..4)).prop_map(|(c, b)| Spoil::Bytes(c, b)),
        1 => (0usize..60).prop_map(Spoil::Cut),
        1 => Just(Spoil::Doubled),
        1 => Just(Spoil::Gone),
        1 => prop_oneof![Just(-5.0), Just(-0.005), Just(3600.0), Just(0.004), Just(1e9)].prop_map(Spoil::Time),
    ]
}

/// The walk with `spoil` applied to data row `index` (0: the first after
/// the header and comments).
fn spoiled(lines: &[String], index: usize, spoil: &Spoil) -> (Vec<u8>, String) {
    let mut out = Vec::new();
    let mut k = 0;
    let mut original = String::new();
    for line in lines {
        let data = !line.starts_with('#') && !line.starts_with("t_s");
        if data && k == index {
            original = line.clone();
            out.extend(spoil.apply(line));
        } else {
            out.extend(line.as_bytes());
        }
        if data {
            k += 1;
        }
        out.push(b'\n');
    }
    (out, original)
}

fn replay(s: &Sandbox, input: &Path, out: &Path, in_process: bool) -> std::process::Output {
    let extra: &[&str] = if in_process { &["--in-process"] } else { &[] };
    s.replay(input, out, extra, Duration::from_secs(120))
}

#[test]
fn one_spoiled_row_changes_the_track_by_at_most_its_own_step() {
    let s = Sandbox::new("fuzz_rows");
    let sim = s.path("sim");
    s.sim(
        &["--scenario", "urban", "--duration", "120", "--seed", "3"],
        &sim,
    );
    let lines = common::input_lines(&sim);
    let data_rows = lines
        .iter()
        .filter(|l| !l.starts_with('#') && !l.starts_with("t_s"))
        .count();
    let base_out = s.path("base");
    let base = replay(&s, &sim.join("input.csv"), &base_out, true);
    assert!(
        base.status.success(),
        "{}",
        String::from_utf8_lossy(&base.stderr)
    );
    let base = walk_of(&base_out);
    assert!(base.steps > 100, "{base:?}");
    let step_m = base.distance_m / base.steps as f64;

    let cases = std::env::var("PNS_FUZZ_CASES")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(48);
    let config = Config {
        cases,
        failure_persistence: None,
        // A failing case is reported as found: every run is a replay.
        max_shrink_iters: 16,
        ..Config::default()
    };
    let mut runner =
        TestRunner::new_with_rng(config, TestRng::from_seed(RngAlgorithm::ChaCha, &[18; 32]));
    let case = std::cell::Cell::new(0u32);
    let check = |(index, spoil): (usize, Spoil)| {
        case.set(case.get() + 1);
        let input = s.path("spoiled.csv");
        let (bytes, row) = spoiled(&lines, index, &spoil);
        std::fs::write(&input, bytes).unwrap();
        let out = s.path("spoiled");
        let _ = std::fs::remove_dir_all(&out);
        let o = replay(&s, &input, &out, true);
        let why = format!(
            "row {index} ({row:?}) spoiled as {spoil:?}: {}",
            String::from_utf8_lossy(&o.stderr)
        );
        prop_assert!(o.status.success(), "refused: {why}");
        let w = walk_of(&out);
        prop_assert!(
            w.steps.abs_diff(base.steps) <= 1,
            "steps {} vs {}: {why}",
            w.steps,
            base.steps
        );
        prop_assert!(
            (w.distance_m - base.distance_m).abs() <= step_m,
            "distance {:.2} vs {:.2} m: {why}",
            w.distance_m,
            base.distance_m
        );
        let moved = (w.end_east_m - base.end_east_m).hypot(w.end_north_m - base.end_north_m);
        prop_assert!(moved <= step_m, "end moved {moved:.2} m: {why}");
        prop_assert!(
            (w.last_step_s - base.last_step_s).abs() < 1.5,
            "the track ends at {} s, not {} s: {why}",
            w.last_step_s,
            base.last_step_s
        );
        let counted = w.rows_rejected + w.fields_ignored;
        prop_assert!(counted <= 2, "{counted} rows or fields counted: {why}");
        if spoil.must_count(&row) {
            prop_assert!(counted >= 1, "nothing counted: {why}");
        }
        // Every eighth case also through the processes: the same answer.
        if case.get().is_multiple_of(8) {
            let multi = s.path("multi");
            let _ = std::fs::remove_dir_all(&multi);
            let m = replay(&s, &input, &multi, false);
            prop_assert!(m.status.success(), "multi-process refused: {why}");
            let m = walk_of(&multi);
            prop_assert_eq!(&m, &w, "multi-process and in-process differ: {}", why);
        }
        Ok::<(), TestCaseError>(())
    };
    // The rows a uniform draw all but never picks: the first ones (no
    // sample period yet) and the last (nothing to read ahead).
    let last = data_rows - 1;
    for fixed in [
        (0, Spoil::Time(3600.0)),
        (0, Spoil::Field(3, "1e20".to_owned())),
        (1, Spoil::Time(-0.005)),
        (1, Spoil::Gone),
        (last, Spoil::Time(-5.0)),
        (last, Spoil::Bytes(0, vec![0xff])),
        (last, Spoil::Doubled),
    ] {
        if let Err(e) = check(fixed.clone()) {
            panic!("{fixed:?}: {e}");
        }
    }
    if let Err(e) = runner.run(&(0..data_rows, spoil()), check) {
        panic!("{e}");
    }
    s.assert_clean();
}

#[test]
fn a_file_with_nothing_usable_exits_non_zero() {
    let s = Sandbox::new("fuzz_nothing");
    let header = "t_s,ax,ay,az,gx,gy,gz,mx,my,mz\n";
    for (name, text) in [
        ("header-only.csv", header.to_owned()),
        (
            "all-bad.csv",
            format!("{header}x,1,2,3,4,5,6,7,8,9\n0.02,a,b,c,d,e,f,g,h,i\n"),
        ),
    ] {
        let input = s.path(name);
        std::fs::write(&input, text).unwrap();
        for in_process in [true, false] {
            let o = replay(&s, &input, &s.path("out"), in_process);
            let e = String::from_utf8_lossy(&o.stderr);
            assert_eq!(
                o.status.code(),
                Some(2),
                "{name} (in-process {in_process}): {e}"
            );
            assert!(
                e.contains(name) && e.contains("nothing usable"),
                "{name}: {e}"
            );
        }
    }
    s.assert_clean();
}
