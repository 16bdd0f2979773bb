//! Bad input gets a clear refusal or a flag, never a silent wrong answer
//! (issue 18), through the real `pns` binary: `pns eval` fails a track
//! that covers too little of the truth; a doubled or time-reversed
//! `.pnsrec` is refused naming the record and offset; a directory or FIFO
//! where a recording is expected says what it is; and a run's outputs
//! (a person's location history) get the modes of `[output]`.

#![allow(
    clippy::unwrap_used,
    clippy::expect_used,
    clippy::panic,
    clippy::indexing_slicing
)]

mod common;

use common::*;
use std::os::unix::fs::PermissionsExt as _;
use std::path::Path;
use std::process::{Command, Output, Stdio};
use std::time::Duration;

const MINUTE: Duration = Duration::from_secs(60);

/// Asserts exit status 2 (bad input) and that stderr says `says`.
fn assert_refused(out: &Output, says: &str) {
    assert_eq!(out.status.code(), Some(2), "{out:?}");
    assert!(
        stderr(out).contains(says),
        "stderr lacks {says:?}:\n{}",
        stderr(out)
    );
}

// ---- case 10: pns eval and coverage ----

/// `pns eval --truth DIR --track FILE --json`: exit status and JSON.
fn eval(sb: &Sandbox, truth: &Path, track: &Path) -> (Output, serde_json::Value) {
    let out = sb.run(
        &[
            "eval",
            "--truth",
            arg(truth),
            "--track",
            arg(track),
            "--json",
        ],
        MINUTE,
    );
    let json = serde_json::from_slice(&out.stdout).unwrap_or(serde_json::Value::Null);
    (out, json)
}

#[test]
fn eval_fails_a_truncated_or_one_row_track_and_passes_the_whole_one() {
    let sb = Sandbox::new("evalcover");
    let dir = sb.path("walk");
    sb.sim(&["--scenario", "stadium", "--duration", "120"], &dir);
    let run = run_args("sim:stadium", "120", "max");
    assert_success(&sb.run_out(&[&run[..], &["--in-process"]].concat(), &dir, MINUTE));
    let track = dir.join("track.csv");
    let lines: Vec<String> = std::fs::read_to_string(&track)
        .unwrap()
        .lines()
        .map(str::to_owned)
        .collect();
    assert!(lines.len() > 100, "{} rows", lines.len());

    let (out, whole) = eval(&sb, &dir, &track);
    assert_success(&out);
    assert_eq!(whole["failed"], false, "{whole}");
    assert!(
        whole["coverage"]["time_span"].as_f64().unwrap() > 0.97,
        "{whole}"
    );
    assert!(
        whole["coverage"]["steps_covered"].as_f64().unwrap() > 0.97,
        "{whole}"
    );

    for (name, rows) in [("cut", 17), ("one", 2)] {
        let part = sb.path(&format!("{name}.csv"));
        std::fs::write(&part, lines[..rows].join("\n") + "\n").unwrap();
        let (out, e) = eval(&sb, &dir, &part);
        assert_eq!(out.status.code(), Some(1), "{name}: {out:?}");
        assert_eq!(e["failed"], true, "{name}: {e}");
        assert!(
            e["coverage"]["time_span"].as_f64().unwrap() < 0.2,
            "{name}: {e}"
        );
        // The broken track scores better: that is why it must fail.
        assert!(
            e["horizontal_p75_m"].as_f64().unwrap() < whole["horizontal_p75_m"].as_f64().unwrap(),
            "{name}: {e}"
        );
        let err = stderr(&out);
        assert!(
            err.contains(&format!(
                "pns eval: FAILED: {}: the track covers",
                part.display()
            )) && err.contains("at least 90% is needed"),
            "{name}: {err}"
        );
        // The text report says it too.
        let text = sb.run(
            &["eval", "--truth", arg(&dir), "--track", arg(&part)],
            MINUTE,
        );
        assert_eq!(text.status.code(), Some(1));
        assert!(String::from_utf8_lossy(&text.stdout).contains("FAILED: the track covers"));
    }
}

// ---- case 14: .pnsrec receive times and doubled files ----

/// A recording of this build: a session and `n` IMU samples, received
/// from `recv_from` ns on.
fn recording(n: u64, recv_from: u64) -> Vec<u8> {
    still_recording(
        pns_formats::pnsrec::Writer::new(Vec::new()).unwrap(),
        n,
        recv_from,
    )
}

#[test]
fn a_doubled_or_time_reversed_recording_is_refused_naming_the_record() {
    let sb = Sandbox::new("pnsrecjoin");
    let one = recording(50, 1_000);
    // `cat a.pnsrec a.pnsrec`.
    let doubled = sb.path("doubled.pnsrec");
    std::fs::write(&doubled, [one.clone(), one.clone()].concat()).unwrap();
    // A second recording's records (received earlier) after the first's,
    // without its header: every CRC is right, the times go backwards.
    let header_len = recording(0, 0).len() - (24 + size_of::<pns_msgs::Session>());
    let earlier = recording(50, 10);
    let spliced = sb.path("spliced.pnsrec");
    std::fs::write(&spliced, [&one[..], &earlier[header_len..]].concat()).unwrap();
    for (file, expect) in [
        (
            &doubled,
            format!(
                "doubled.pnsrec: a second .pnsrec file header at byte {}, where record 51 should start",
                one.len()
            ),
        ),
        (
            &spliced,
            format!(
                "spliced.pnsrec: record 51 at byte {}: receive time 10 ns goes backwards (the record before it has 1050 ns)",
                one.len()
            ),
        ),
    ] {
        let out = sb.replay(file, &sb.path("o"), &["--in-process"], MINUTE);
        assert_refused(&out, &expect);
        let export = sb.run_out(&["export", arg(file)], &sb.path("x.csv"), MINUTE);
        assert_refused(&export, &expect);
    }
    // The recording alone replays.
    let alone = sb.path("alone.pnsrec");
    std::fs::write(&alone, &one).unwrap();
    assert_success(&sb.replay(&alone, &sb.path("ok"), &["--in-process"], MINUTE));
}

// ---- case 15: directories, FIFOs and missing files ----

#[test]
fn a_directory_or_a_missing_file_is_named_for_what_it_is() {
    let sb = Sandbox::new("notafile");
    let dir = sb.path("a-directory");
    std::fs::create_dir_all(&dir).unwrap();
    let missing = sb.path("missing.csv");
    for in_process in [true, false] {
        let extra: &[&str] = if in_process { &["--in-process"] } else { &[] };
        let out = sb.replay(&dir, &sb.path("o"), extra, MINUTE);
        assert_refused(
            &out,
            &format!(
                "{}: is a directory, expected a CSV v1 or .pnsrec file",
                dir.display()
            ),
        );
        let out = sb.replay(&missing, &sb.path("o"), extra, MINUTE);
        assert_refused(
            &out,
            &format!(
                "{}: no such file, expected a CSV v1 or .pnsrec file",
                missing.display()
            ),
        );
    }
    for (source, expected) in [("replay", "a CSV v1 file"), ("recording", "a .pnsrec file")] {
        let spec = format!("{source}:{}", dir.display());
        let out = sb.run_out(
            &[&run_args(&spec, "5", "max")[..], &["--in-process"]].concat(),
            &sb.path("o"),
            MINUTE,
        );
        assert_refused(
            &out,
            &format!("{}: is a directory, expected {expected}", dir.display()),
        );
    }
    let out = sb.run_out(&["export", arg(&dir)], &sb.path("x.csv"), MINUTE);
    assert_refused(&out, "is a directory, expected a .pnsrec file");
}

#[test]
fn a_fifo_is_refused_where_a_file_is_needed_and_streamed_by_a_csv_run() {
    let sb = Sandbox::new("fifo");
    let fifo = sb.path("walk.fifo");
    nix::unistd::mkfifo(&fifo, nix::sys::stat::Mode::from_bits_truncate(0o600)).unwrap();
    // A replay reads a file to its end, a .pnsrec several times over.
    let out = sb.replay(&fifo, &sb.path("o"), &["--in-process"], MINUTE);
    assert_refused(
        &out,
        &format!(
            "{}: is a FIFO (named pipe), expected a CSV v1 or .pnsrec file; a stream of CSV v1 can be read with `pns run --source replay:FIFO`",
            fifo.display()
        ),
    );
    let spec = format!("recording:{}", fifo.display());
    let out = sb.run_out(
        &[&run_args(&spec, "5", "max")[..], &["--in-process"]].concat(),
        &sb.path("o"),
        MINUTE,
    );
    assert_refused(&out, "is a FIFO (named pipe), expected a .pnsrec file");

    // `pns run --source replay:FIFO` reads CSV v1 as a stream, and says so.
    let sim = sb.path("sim");
    sb.sim(&["--scenario", "stadium", "--duration", "60"], &sim);
    let out = sb.path("streamed");
    let spec = format!("replay:{}", fifo.display());
    let args = with_out(
        &[&run_args(&spec, "100", "max")[..], &["--in-process"]].concat(),
        &out,
    );
    let child = sb
        .pns(&args)
        .env("RUST_LOG", "info")
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    // Opening the FIFO for writing waits for the run to open it for
    // reading: in a thread, so that a run that never does fails the test
    // by its timeout instead of hanging it.
    let input = std::fs::read(sim.join("input.csv")).unwrap();
    let writer = {
        let fifo = fifo.clone();
        std::thread::spawn(move || std::fs::write(&fifo, input))
    };
    let done = wait_with_timeout(child, MINUTE);
    if !writer.is_finished() {
        // The run never read it: drain the writer, so that the test fails
        // on the run's status below instead of hanging here.
        let _ = std::fs::read(&fifo);
    }
    writer.join().unwrap().unwrap();
    assert_success(&done);
    assert!(
        stderr(&done).contains(&format!(
            "{}: a FIFO: reading CSV v1 as a stream, waiting for its writer",
            fifo.display()
        )),
        "{}",
        stderr(&done)
    );
    assert!(track(&out).len() > 10);
}

// ---- case 13: modes of the outputs ----

/// `pns <args>` under `umask 027`, to completion.
fn under_umask(args: &[&str], timeout: Duration) -> Output {
    let sb_pns = env!("CARGO_BIN_EXE_pns");
    let child = Command::new("sh")
        .args(["-c", "umask 027; exec \"$0\" \"$@\"", sb_pns])
        .args(args)
        .env("RUST_LOG", "warn")
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    wait_with_timeout(child, timeout)
}

fn mode(path: &Path) -> u32 {
    std::fs::metadata(path).unwrap().permissions().mode() & 0o777
}

/// Asserts the mode of every file in `dir`, and of `dir` itself.
fn assert_modes(dir: &Path, files: &[&str], file_mode: u32, dir_mode: u32) {
    assert_eq!(mode(dir), dir_mode, "{}", dir.display());
    for name in files {
        let path = dir.join(name);
        assert_eq!(
            mode(&path),
            file_mode,
            "{} is {:o}",
            path.display(),
            mode(&path)
        );
    }
}

const RUN_FILES: [&str; 13] = [
    "track.csv",
    "track.geojson",
    "summary.json",
    "heading.csv",
    "gnss.csv",
    "covariance.csv",
    "plot-track.png",
    "plot-track.svg",
    "plot-time.png",
    "plot-time.svg",
    "input.csv",
    "truth.csv",
    "truth-steps.csv",
];

#[test]
fn a_runs_outputs_get_the_configured_modes_under_the_umask() {
    let sb = Sandbox::new("modes");
    let prefix = ["--prefix", &sb.prefix, "--domain", TEST_DOMAIN];
    let config = sb.path("private.toml");
    std::fs::write(
        &config,
        "[output]\nfile_mode = \"0600\"\ndir_mode = \"0700\"\n",
    )
    .unwrap();
    let wide = sb.path("wide.toml");
    std::fs::write(
        &wide,
        "[output]\nfile_mode = \"0666\"\ndir_mode = \"0777\"\n",
    )
    .unwrap();
    // Default modes, a configured private one, and a wide one the umask narrows.
    for (name, cfg, file_mode, dir_mode, in_process) in [
        ("default", None, 0o640, 0o750, true),
        ("private", Some(&config), 0o600, 0o700, true),
        ("private-processes", Some(&config), 0o600, 0o700, false),
        ("wide", Some(&wide), 0o640, 0o750, true),
    ] {
        let dir = sb.path(name);
        let config_args: Vec<&str> = cfg.map_or_else(Vec::new, |c| vec!["--config", arg(c)]);
        let sim = [
            &[
                "sim",
                "--scenario",
                "urban",
                "--duration",
                "30",
                "--out",
                arg(&dir),
            ][..],
            &config_args,
        ]
        .concat();
        assert_success(&under_umask(&sim, MINUTE));
        let mut run = [
            &run_args("sim:urban", "30", "max")[..],
            &["--plot", "--out", arg(&dir)],
            &prefix,
            &config_args,
        ]
        .concat();
        if in_process {
            run.push("--in-process");
        }
        assert_success(&under_umask(&run, Duration::from_secs(120)));
        assert_modes(&dir, &RUN_FILES, file_mode, dir_mode);
        // A .pnsrec exported to CSV v1.
        let rec = dir.join("walk.pnsrec");
        std::fs::write(&rec, recording(20, 0)).unwrap();
        let csv = dir.join("new/export.csv");
        let export = [&["export", arg(&rec), "--out", arg(&csv)][..], &config_args].concat();
        std::fs::create_dir_all(csv.parent().unwrap()).unwrap();
        assert_success(&under_umask(&export, MINUTE));
        assert_eq!(mode(&csv), file_mode, "{}", csv.display());
    }
    // An output file of an older run, readable by all, is narrowed.
    let again = sb.path("default");
    let old = again.join("track.csv");
    std::fs::set_permissions(&old, std::fs::Permissions::from_mode(0o644)).unwrap();
    let run = [
        &run_args("sim:urban", "10", "max")[..],
        &["--in-process", "--out", arg(&again)],
        &prefix,
    ]
    .concat();
    assert_success(&under_umask(&run, MINUTE));
    assert_eq!(mode(&old), 0o640);
    sb.assert_clean();
}
