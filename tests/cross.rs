//! The wearable's architectures under emulation: the aarch64 `pns` that
//! `tools/cross.sh aarch64` builds, run by `qemu-aarch64 -L
//! /usr/aarch64-linux-gnu`, computes the same bytes as the x86 binary
//! (`CARGO_BIN_EXE_pns`): a short simulator walk through the in-process
//! pipeline and through the four processes (the supervisor starting its
//! children through `[supervisor] launcher`, so that no binfmt_misc handler
//! is needed), and the golden walks of `tests/golden.rs`, whose tracks must
//! also equal the blessed `tests/golden/NAME/track.csv`. The armv7 build
//! (`tools/cross.sh armv7`, `qemu-arm`) runs the in-process walk and the
//! golden walks too, where a printed value may be one unit of its last
//! digit apart (32-bit ARM's floating point puts a value on a rounding
//! boundary on the other side of it); such lines are counted and printed.
//!
//! The test never cross-compiles: it looks for each binary at
//! `PNS_AARCH64_BIN` (`PNS_ARMV7_BIN`), else at
//! `<triple>/release/pns` in the target directory this test was built into
//! (where `tools/cross.sh` puts it with the same `CARGO_TARGET_DIR`), and
//! skips, saying why, when that binary, its qemu or its libc are absent (as
//! on a CI machine without the cross toolchain). A binary there that is
//! older than a source of `pns` fails, naming the source: it would be an
//! older version's.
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

/// A target architecture, run under qemu's user-mode emulation.
struct Target {
    name: &'static str,
    triple: &'static str,
    qemu: &'static str,
    sysroot: &'static str,
    /// Debian's package of its libc.
    libc: &'static str,
    /// The variable that names its binary elsewhere.
    variable: &'static str,
    /// Byte for byte the x86 tracks; else a printed value may be one unit
    /// of its last digit apart (a value on a rounding boundary), counted
    /// and printed.
    exact: bool,
}

const AARCH64: Target = Target {
    name: "aarch64",
    triple: "aarch64-unknown-linux-gnu",
    qemu: "qemu-aarch64",
    sysroot: "/usr/aarch64-linux-gnu",
    libc: "libc6-dev-arm64-cross",
    variable: "PNS_AARCH64_BIN",
    exact: true,
};

const ARMV7: Target = Target {
    name: "armv7",
    triple: "armv7-unknown-linux-gnueabihf",
    qemu: "qemu-arm",
    sysroot: "/usr/arm-linux-gnueabihf",
    libc: "libc6-dev-armhf-cross",
    variable: "PNS_ARMV7_BIN",
    exact: false,
};

/// A target's binary.
struct Emulated {
    target: &'static Target,
    bin: PathBuf,
}

impl Emulated {
    /// The target's binary, or why its tests are skipped. A binary at the
    /// default place that is older than a source it is built from fails
    /// the test (where it would otherwise run), naming that source: its
    /// tracks would be an older version's, and differ for no fault of the
    /// target's.
    fn find(target: &'static Target) -> Result<Self, String> {
        let (bin, chosen) = match std::env::var_os(target.variable) {
            Some(path) => (PathBuf::from(path), true),
            None => (target_dir().join(target.triple).join("release/pns"), false),
        };
        let name = target.name;
        if !bin.is_file() {
            return Err(format!(
                "no {name} pns at {} (build it with tools/cross.sh {name}, or set {})",
                bin.display(),
                target.variable
            ));
        }
        if !on_path(target.qemu) {
            return Err(format!(
                "no {} on PATH (Debian: apt-get install qemu-user)",
                target.qemu
            ));
        }
        if !Path::new(target.sysroot).join("lib").is_dir() {
            return Err(format!(
                "no {name} libc at {} (Debian: apt-get install {})",
                target.sysroot, target.libc
            ));
        }
        if !chosen && let Some(newer) = source_newer_than(&bin) {
            panic!(
                "the {name} pns at {} is older than {} (rebuild it with tools/cross.sh {name}, or set {})",
                bin.display(),
                newer.display(),
                target.variable
            );
        }
        Ok(Self { target, bin })
    }

    /// Found, or the skip said.
    fn or_skip(target: &'static Target) -> Option<Self> {
        Self::find(target)
            .map_err(|why| eprintln!("skipped: {why}"))
            .ok()
    }
}

/// A source compiled into the `pns` binary that was modified after `bin`
/// was, if any: the configurations it embeds and the Rust sources of
/// `services/`, `shared/` and `tools/`, but not their tests, benches or
/// examples (directories so named, and `tests.rs` files). Only those: a
/// file a release build does not read would leave the binary as old as
/// it was, and the test failing. Symbolic links are not followed.
fn source_newer_than(bin: &Path) -> Option<PathBuf> {
    let built = std::fs::metadata(bin).and_then(|m| m.modified()).ok()?;
    let newer = |path: &Path| {
        std::fs::metadata(path)
            .and_then(|m| m.modified())
            .is_ok_and(|m| m > built)
    };
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let embedded = ["config/pns.toml", "config/iceoryx2.toml"].map(|f| root.join(f));
    if let Some(file) = embedded.into_iter().find(|f| newer(f)) {
        return Some(file);
    }
    let not_linked = |name: &std::ffi::OsStr| {
        ["tests", "benches", "examples", "tests.rs"]
            .iter()
            .any(|n| name == *n)
    };
    let mut dirs: Vec<PathBuf> = ["services", "shared", "tools"]
        .map(|d| root.join(d))
        .to_vec();
    while let Some(dir) = dirs.pop() {
        for entry in std::fs::read_dir(&dir).into_iter().flatten().flatten() {
            let (path, name) = (entry.path(), entry.file_name());
            let Ok(kind) = entry.file_type() else {
                continue;
            };
            if not_linked(&name) {
                continue;
            }
            if kind.is_dir() {
                dirs.push(path);
            } else if kind.is_file() && path.extension().is_some_and(|e| e == "rs") && newer(&path)
            {
                return Some(path);
            }
        }
    }
    None
}

/// `pns ARGS` by the x86 binary or, given an emulated one, under qemu;
/// with the sandbox's prefix and test domain like [`Sandbox::pns`].
fn pns(sb: &Sandbox, on: Option<&Emulated>, args: &[&str]) -> Command {
    let mut c = match on {
        Some(e) => {
            let mut c = Command::new(e.target.qemu);
            c.arg("-L").arg(e.target.sysroot).arg(&e.bin);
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
    on: Option<&Emulated>,
    name: &str,
    args: &[&str],
) -> (String, String, PathBuf) {
    let arch = on.map_or("x86", |e| e.target.name);
    let out = sb.path(&format!("{name}-{arch}"));
    let start = Instant::now();
    let mut command = pns(sb, on, args);
    command.arg("--out").arg(&out);
    assert_success(&run_to_end(command, Duration::from_secs(900)));
    eprintln!("{name} on {arch}: {:.1} s", start.elapsed().as_secs_f64());
    let track = std::fs::read_to_string(out.join("track.csv")).unwrap();
    (track, golden_counts(&summary(&out)), out)
}

/// Two printed numbers one unit of their last digit apart (`113.973`,
/// `113.974`).
fn last_digit_apart(a: &str, b: &str) -> bool {
    let decimals = |v: &str| v.split_once('.').map_or(0, |(_, d)| d.len());
    match (a.parse::<f64>(), b.parse::<f64>()) {
        (Ok(x), Ok(y)) if decimals(a) == decimals(b) => {
            let unit = 10f64.powi(-i32::try_from(decimals(a)).unwrap());
            (x - y).abs() < 1.5 * unit
        }
        _ => false,
    }
}

/// Pushes onto `differs` where two tracks first differ, if they do: any
/// byte for an exact target; else beyond a last digit, whose lines are
/// counted and printed.
fn judge(differs: &mut Vec<String>, what: &str, exact: bool, a: &str, b: &str) {
    if a == b {
        return;
    }
    let same_shape = a.lines().count() == b.lines().count();
    if exact || !same_shape {
        differs.push(format!(
            "{what}: differ from line {}",
            first_difference(a, b)
        ));
        return;
    }
    let mut apart = 0;
    for (i, (x, y)) in a.lines().zip(b.lines()).enumerate() {
        if x == y {
            continue;
        }
        let (fx, fy): (Vec<&str>, Vec<&str>) = (x.split(',').collect(), y.split(',').collect());
        let close = fx.len() == fy.len()
            && fx
                .iter()
                .zip(&fy)
                .all(|(p, q)| p == q || last_digit_apart(p, q));
        if !close {
            differs.push(format!("{what}: differ from line {}", i + 1));
            return;
        }
        apart += 1;
    }
    eprintln!("{what}: the same but for a last printed digit on {apart} lines");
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

/// The short simulator walk of the in-process and the four-process checks.
const WALK_40_S: [&str; 9] = [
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

/// A 40 s simulator walk: the emulated track and counts are the x86 ones.
fn in_process_walk_matches_x86(target: &'static Target) {
    let Some(emulated) = Emulated::or_skip(target) else {
        return;
    };
    let sb = Sandbox::new(&format!("crosswalk{}", target.name));
    let mut args = WALK_40_S.to_vec();
    args.push("--in-process");
    let (x86_track, x86_counts, _) = run(&sb, None, "stadium", &args);
    let (arm_track, arm_counts, _) = run(&sb, Some(&emulated), "stadium", &args);
    assert!(x86_track.lines().count() > 20, "a short track: {x86_track}");
    let mut differs = Vec::new();
    let what = format!("x86 and {} tracks", target.name);
    judge(&mut differs, &what, target.exact, &x86_track, &arm_track);
    assert!(differs.is_empty(), "{differs:#?}");
    assert_eq!(x86_counts, arm_counts, "the counts differ");
    sb.assert_clean();
}

#[test]
fn aarch64_in_process_walk_matches_x86() {
    in_process_walk_matches_x86(&AARCH64);
}

#[test]
fn armv7_in_process_walk_matches_x86() {
    in_process_walk_matches_x86(&ARMV7);
}

/// The four processes under emulation: the emulated supervisor starts its
/// children through `[supervisor] launcher` (qemu again; without it each
/// would exit with status 127), and the track and counts are those of the
/// x86 binary's four processes. aarch64 only: under qemu-arm the armv7
/// processes run and match too, but iceoryx2 fails to remove their node
/// files at exit ("Unable to remove node resources"; docs/deployment.md).
#[test]
fn aarch64_processes_match_x86() {
    let Some(emulated) = Emulated::or_skip(&AARCH64) else {
        return;
    };
    let sb = Sandbox::new("crossprocs");
    let config = sb.path("launcher.toml");
    std::fs::write(
        &config,
        format!(
            "[supervisor]\nlauncher = [\"{}\", \"-L\", \"{}\"]\n",
            AARCH64.qemu, AARCH64.sysroot
        ),
    )
    .unwrap();
    let args = WALK_40_S;
    let (x86_track, x86_counts, _) = run(&sb, None, "processes", &args);
    let mut with_launcher = args.to_vec();
    with_launcher.extend(["--config", arg(&config)]);
    let (arm_track, arm_counts, out) = run(&sb, Some(&emulated), "processes", &with_launcher);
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
    let what = "x86 and aarch64 tracks of the four processes";
    judge(&mut differs, what, true, &x86_track, &arm_track);
    assert!(differs.is_empty(), "{differs:#?}");
    assert_eq!(x86_counts, arm_counts, "the counts differ");
    sb.assert_clean();
}

/// The golden walks of tests/golden.rs: emulated = x86 = blessed golden.
fn golden_walks_match_x86_and_golden(target: &'static Target) {
    let Some(emulated) = Emulated::or_skip(target) else {
        return;
    };
    let arch = target.name;
    let full = std::env::var_os("PNS_CROSS_FULL").is_some_and(|v| v == "1");
    let sb = Sandbox::new(&format!("crossgolden{arch}"));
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
        let (arm_track, arm_counts, _) = run(&sb, Some(&emulated), name, &args);
        let what = format!("{name}: x86 and {arch} tracks");
        judge(&mut differs, &what, target.exact, &x86_track, &arm_track);
        if x86_counts != arm_counts {
            differs.push(format!(
                "{name}: counts differ: x86\n{x86_counts}{arch}\n{arm_counts}"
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
        let what = format!("{name}: golden and {arch} tracks");
        judge(&mut differs, &what, target.exact, &golden, &arm);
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

#[test]
fn aarch64_golden_walks_match_x86_and_golden() {
    golden_walks_match_x86_and_golden(&AARCH64);
}

#[test]
fn armv7_golden_walks_match_x86_and_golden() {
    golden_walks_match_x86_and_golden(&ARMV7);
}
