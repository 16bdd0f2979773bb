//! The wearable's architecture under emulation: the aarch64 `pns` that
//! `tools/cross.sh aarch64` builds, run by `qemu-aarch64 -L
//! /usr/aarch64-linux-gnu`, computes the same bytes as the x86 binary
//! (`CARGO_BIN_EXE_pns`): a short simulator walk through the in-process
//! pipeline and through the four processes (the supervisor starting its
//! children through `[supervisor] launcher`, as no binfmt_misc handler is
//! needed then), and the golden walks of `tests/golden.rs`, whose tracks
//! must also equal the blessed `tests/golden/NAME/track.csv`.
//!
//! The test never cross-compiles: it looks for the binary at
//! `PNS_AARCH64_BIN`, else at `aarch64-unknown-linux-gnu/release/pns` in the
//! target directory this test was built into (where `tools/cross.sh aarch64`
//! puts it with the same `CARGO_TARGET_DIR`), and skips, saying why, when
//! that binary, `qemu-aarch64` or the aarch64 libc are absent (as on a CI
//! machine without the cross toolchain).
//!
//! Emulation is slow, so by default the golden simulator walks run only
//! their first 60 s (compared with the x86 binary, and with the golden track
//! up to that time); `PNS_CROSS_FULL=1` runs them at their full length and
//! compares the whole golden track and counts, plus the two recordings of
//! `../shared/data` where that folder is there.

#![allow(
    clippy::unwrap_used,
    clippy::expect_used,
    clippy::panic,
    clippy::indexing_slicing
)]

mod common;

use common::golden::*;
use common::*;
use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::{Duration, Instant};

const TRIPLE: &str = "aarch64-unknown-linux-gnu";
const SYSROOT: &str = "/usr/aarch64-linux-gnu";

/// The aarch64 binary, or why the test is skipped.
fn aarch64_pns() -> Result<PathBuf, String> {
    let bin = match std::env::var_os("PNS_AARCH64_BIN") {
        Some(path) => PathBuf::from(path),
        None => {
            // CARGO_BIN_EXE_pns is <target dir>/<profile>/pns.
            let target_dir = Path::new(env!("CARGO_BIN_EXE_pns"))
                .parent()
                .and_then(Path::parent)
                .unwrap();
            target_dir.join(TRIPLE).join("release/pns")
        }
    };
    if !bin.is_file() {
        return Err(format!(
            "no aarch64 pns at {} (build it with tools/cross.sh aarch64, or set PNS_AARCH64_BIN)",
            bin.display()
        ));
    }
    if !on_path("qemu-aarch64") {
        return Err("no qemu-aarch64 on PATH (Debian: apt-get install qemu-user)".to_owned());
    }
    if !Path::new(SYSROOT).join("lib").is_dir() {
        return Err(format!(
            "no aarch64 libc at {SYSROOT} (Debian: apt-get install libc6-dev-arm64-cross)"
        ));
    }
    Ok(bin)
}

/// `pns ARGS` by the x86 binary or, given `aarch64`, under qemu; with the
/// sandbox's prefix and test domain like [`Sandbox::pns`].
fn pns(sb: &Sandbox, aarch64: Option<&Path>, args: &[&str]) -> Command {
    let mut c = match aarch64 {
        Some(bin) => {
            let mut c = Command::new("qemu-aarch64");
            c.arg("-L").arg(SYSROOT).arg(bin);
            c
        }
        None => Command::new(env!("CARGO_BIN_EXE_pns")),
    };
    c.args(args);
    c.args(["--prefix", &sb.prefix, "--domain", TEST_DOMAIN]);
    c.env("RUST_LOG", "warn");
    c
}

/// Runs `args --out DIR` by one binary; returns the track, the counts and
/// the output directory.
fn run(
    sb: &Sandbox,
    aarch64: Option<&Path>,
    name: &str,
    args: &[&str],
) -> (String, String, PathBuf) {
    let arch = if aarch64.is_some() { "aarch64" } else { "x86" };
    let out = sb.path(&format!("{name}-{arch}"));
    let start = Instant::now();
    let mut command = pns(sb, aarch64, args);
    command.arg("--out").arg(&out);
    assert_success(&run_to_end(command, Duration::from_secs(900)));
    eprintln!("{name} on {arch}: {:.1} s", start.elapsed().as_secs_f64());
    let track = std::fs::read_to_string(out.join("track.csv")).unwrap();
    (track, golden_counts(&summary(&out)), out)
}

/// Pushes onto `differs` where two tracks first differ, if they do.
fn judge(differs: &mut Vec<String>, what: &str, a: &str, b: &str) {
    if a != b {
        differs.push(format!(
            "{what}: differ from line {}",
            first_difference(a, b)
        ));
    }
}

/// The lines of a track whose time (first column, seconds) is at most
/// `until_s`, with the header.
fn track_until(track: &str, until_s: f64) -> String {
    let mut out = String::new();
    for (i, line) in track.lines().enumerate() {
        let keep = i == 0
            || line
                .split(',')
                .next()
                .and_then(|t| t.parse::<f64>().ok())
                .is_some_and(|t| t <= until_s);
        if keep {
            out += line;
            out.push('\n');
        }
    }
    out
}

/// A 40 s simulator walk: the aarch64 track and counts are the x86 ones.
#[test]
fn aarch64_in_process_walk_matches_x86() {
    let bin = match aarch64_pns() {
        Ok(bin) => bin,
        Err(why) => {
            eprintln!("skipped: {why}");
            return;
        }
    };
    let sb = Sandbox::new("crosswalk");
    let args = [
        "run",
        "--source",
        "sim:stadium",
        "--seed",
        "3",
        "--duration",
        "40",
        "--speed",
        "max",
        "--in-process",
    ];
    let (x86_track, x86_counts, _) = run(&sb, None, "stadium", &args);
    let (arm_track, arm_counts, _) = run(&sb, Some(&bin), "stadium", &args);
    assert!(x86_track.lines().count() > 20, "a short track: {x86_track}");
    let mut differs = Vec::new();
    judge(
        &mut differs,
        "x86 and aarch64 tracks",
        &x86_track,
        &arm_track,
    );
    assert!(differs.is_empty(), "{differs:#?}");
    assert_eq!(x86_counts, arm_counts, "the counts differ");
    sb.assert_clean();
}

/// The four processes under emulation: the emulated supervisor starts its
/// children through `[supervisor] launcher` (qemu again; without it each
/// would exit with status 127), and the track and counts are those of the
/// x86 binary's four processes.
#[test]
fn aarch64_processes_match_x86() {
    let bin = match aarch64_pns() {
        Ok(bin) => bin,
        Err(why) => {
            eprintln!("skipped: {why}");
            return;
        }
    };
    let sb = Sandbox::new("crossprocs");
    let config = sb.path("launcher.toml");
    std::fs::write(
        &config,
        format!("[supervisor]\nlauncher = [\"qemu-aarch64\", \"-L\", \"{SYSROOT}\"]\n"),
    )
    .unwrap();
    let args = [
        "run",
        "--source",
        "sim:stadium",
        "--seed",
        "3",
        "--duration",
        "40",
        "--speed",
        "max",
    ];
    let (x86_track, x86_counts, _) = run(&sb, None, "processes", &args);
    let mut emulated = args.to_vec();
    emulated.extend(["--config", arg(&config)]);
    let (arm_track, arm_counts, out) = run(&sb, Some(&bin), "processes", &emulated);
    let summary = summary(&out);
    assert_eq!(summary["pipeline"], "multi-process");
    for name in ["acquisition", "heading", "navigation"] {
        let p = &summary["processes"][name];
        assert_eq!(p["final_state"], "finished", "{name}: {p}");
        assert_eq!(p["restarts"], 0, "{name}: {p}");
        eprintln!(
            "{name}, emulated: {} s CPU, {} KiB peak RSS (qemu's included)",
            p["cpu_s"], p["peak_rss_kib"]
        );
    }
    assert!(x86_track.lines().count() > 20, "a short track: {x86_track}");
    let mut differs = Vec::new();
    judge(
        &mut differs,
        "x86 and aarch64 tracks of the four processes",
        &x86_track,
        &arm_track,
    );
    assert!(differs.is_empty(), "{differs:#?}");
    assert_eq!(x86_counts, arm_counts, "the counts differ");
    sb.assert_clean();
}

/// The golden walks of tests/golden.rs: aarch64 = x86 = blessed golden.
#[test]
fn aarch64_golden_walks_match_x86_and_golden() {
    let bin = match aarch64_pns() {
        Ok(bin) => bin,
        Err(why) => {
            eprintln!("skipped: {why}");
            return;
        }
    };
    let full = std::env::var_os("PNS_CROSS_FULL").is_some_and(|v| v == "1");
    let sb = Sandbox::new("crossgolden");
    // The walks, and the seconds of the golden track to compare (None: all).
    let (duration, until) = if full {
        ("300", None)
    } else {
        ("60", Some(60.0))
    };
    let mut walks = golden_sim_walks(duration);
    if full {
        match data_dir() {
            Some(data) => walks.extend(golden_recordings(&data)),
            None => eprintln!("no ../shared/data beside the checkout: the two recordings skipped"),
        }
    } else {
        eprintln!(
            "the golden simulator walks' first 60 s (PNS_CROSS_FULL=1: all 300 s and the recordings)"
        );
    }
    let mut differs = Vec::new();
    for Walk { name, args } in &walks {
        let args: Vec<&str> = args.iter().map(String::as_str).collect();
        let (x86_track, x86_counts, _) = run(&sb, None, name, &args);
        let (arm_track, arm_counts, _) = run(&sb, Some(&bin), name, &args);
        judge(
            &mut differs,
            &format!("{name}: x86 and aarch64 tracks"),
            &x86_track,
            &arm_track,
        );
        if x86_counts != arm_counts {
            differs.push(format!(
                "{name}: counts differ: x86\n{x86_counts}aarch64\n{arm_counts}"
            ));
        }
        let golden = std::fs::read_to_string(golden_dir().join(name).join("track.csv")).unwrap();
        let (golden, arm) = match until {
            // The walk's last few rows may differ from the longer walk's
            // at the same time (the end of the run flushes): compare up to
            // a second before.
            Some(s) => (
                track_until(&golden, s - 1.0),
                track_until(&arm_track, s - 1.0),
            ),
            None => (golden, arm_track.clone()),
        };
        assert!(arm.lines().count() > 10, "{name}: a short track");
        judge(
            &mut differs,
            &format!("{name}: golden and aarch64 tracks"),
            &golden,
            &arm,
        );
        if until.is_none() {
            let golden =
                std::fs::read_to_string(golden_dir().join(name).join("counts.txt")).unwrap();
            if golden != arm_counts {
                differs.push(format!("{name}: counts differ from the golden counts.txt"));
            }
        }
    }
    sb.assert_clean();
    assert!(differs.is_empty(), "{differs:#?}");
}
