//! The tools against a running system, end to end: `pns echo` and `pns top`
//! attached to `pns run`; a stopped tool never holds a lossless run up;
//! `pns record` → `pns replay` reproduces the run byte for byte (twice,
//! both pipelines, and through `pns export` to CSV v1); bad recordings are
//! refused with their record and offset; `pns plot` writes PNG and SVG.

#![allow(
    clippy::unwrap_used,
    clippy::expect_used,
    clippy::panic,
    clippy::indexing_slicing
)]

mod common;

use common::*;
use nix::sys::signal::{Signal, kill};
use nix::unistd::Pid;
use std::path::Path;
use std::process::{Child, Stdio};
use std::time::{Duration, Instant};

fn signal(child: &Child, s: Signal) {
    kill(Pid::from_raw(child.id() as i32), s).unwrap();
}

/// A simulated walk in real time, in the background (its own process group).
fn start_realtime(sb: &Sandbox, out: &Path) -> Child {
    use std::os::unix::process::CommandExt;
    let mut cmd = sb.pns(&with_out(&run_args("sim:stadium", "120", "realtime"), out));
    cmd.process_group(0)
        .stdout(Stdio::null())
        .stderr(Stdio::piped());
    cmd.spawn().unwrap()
}

fn stop(sb: &Sandbox, child: Child) {
    signal(&child, Signal::SIGTERM);
    let out = wait_with_timeout(child, Duration::from_secs(20));
    assert!(
        out.status.code().is_some(),
        "the system did not exit by itself: {:?}",
        out.status
    );
    sb.assert_clean();
}

#[test]
fn echo_and_top_decode_a_running_system() {
    let sb = Sandbox::new("echotop");
    let run = start_realtime(&sb, &sb.path("run"));

    // The first two solutions, as JSON lines (nav has history 1; the walk
    // makes its first step within seconds).
    let out = sb.run_tool(
        &[
            "echo",
            "nav",
            "--count",
            "2",
            "--json",
            "--wait",
            "20",
            "--timeout",
            "60",
        ],
        Duration::from_secs(90),
    );
    assert_success(&out);
    let text = String::from_utf8(out.stdout).unwrap();
    let lines: Vec<serde_json::Value> = text
        .lines()
        .map(|l| serde_json::from_str(l).unwrap_or_else(|e| panic!("{e}: {l}")))
        .collect();
    assert_eq!(lines.len(), 2, "{text}");
    for l in &lines {
        assert_eq!(l["topic"], "nav");
        assert!(l["steps"].as_u64().unwrap() >= 1, "{l}");
        assert!(
            l["east_m"].is_number() && l["sigma_north_m"].is_number(),
            "{l}"
        );
        assert!(
            l["header"]["publish_ns"].as_u64().unwrap()
                >= l["header"]["origin_ns"].as_u64().unwrap()
        );
    }
    assert!(lines[1]["header"]["seq"].as_u64() > lines[0]["header"]["seq"].as_u64());

    // Every heading sample says how far the compass calibration has come.
    let out = sb.run_tool(
        &[
            "echo",
            "heading",
            "--count",
            "3",
            "--json",
            "--timeout",
            "30",
        ],
        Duration::from_secs(60),
    );
    assert_success(&out);
    let text = String::from_utf8(out.stdout).unwrap();
    assert_eq!(text.lines().count(), 3, "{text}");
    for l in text.lines() {
        let h: serde_json::Value = serde_json::from_str(l).unwrap();
        assert_eq!(h["topic"], "heading");
        let c = &h["calibration"];
        use pns_msgs::{calibration_reason, calibration_source, calibration_state};
        let named = |names: &[(u32, &str)], key: &str| {
            let name = c[key].as_str().unwrap_or_default();
            assert!(names.iter().any(|(_, n)| *n == name), "{key}: {l}");
        };
        named(calibration_state::NAMES, "state");
        named(calibration_source::NAMES, "source");
        named(calibration_reason::NAMES, "reason");
        assert!(c["samples"].is_u64(), "{l}");
        for key in ["residual_ut", "sigma_deg"] {
            // A number, or null for NaN (unknown).
            assert!(c[key].is_number() || c[key].is_null(), "{key}: {l}");
        }
    }
    let out = sb.run_tool(
        &["echo", "heading", "--count", "1", "--timeout", "30"],
        Duration::from_secs(60),
    );
    assert_success(&out);
    let text = String::from_utf8(out.stdout).unwrap();
    for field in [
        "calibration.state ",
        "calibration.source ",
        "calibration.reason ",
        "calibration.samples ",
        "calibration.residual ",
        "calibration.sigma ",
    ] {
        assert!(
            text.lines().any(|l| l.starts_with(&format!("  {field}"))),
            "{field} missing: {text}"
        );
    }

    // Text: a title line per sample, then its fields.
    let out = sb.run_tool(
        &["echo", "heartbeat", "--count", "3", "--timeout", "30"],
        Duration::from_secs(60),
    );
    assert_success(&out);
    let text = String::from_utf8(out.stdout).unwrap();
    let titles = text.lines().filter(|l| !l.starts_with(' ')).count();
    assert_eq!(titles, 3, "{text}");
    assert!(
        text.lines()
            .all(|l| l.starts_with("heartbeat #") || l.starts_with("  ")),
        "{text}"
    );

    // One frame of top.
    let out = sb.run_tool(
        &["top", "--once", "--interval", "1.5"],
        Duration::from_secs(60),
    );
    assert_success(&out);
    let frame = String::from_utf8(out.stdout).unwrap();
    for topic in topic_names() {
        let row = frame
            .lines()
            .find(|l| l.starts_with(&format!("{topic} ")))
            .unwrap_or_else(|| panic!("no {topic} row:\n{frame}"));
        assert!(!row.contains("not running"), "{row}");
    }
    // The IMU runs at 100 Hz in real time: the rate column says so.
    let imu: Vec<&str> = frame
        .lines()
        .find(|l| l.starts_with("imu "))
        .unwrap()
        .split_whitespace()
        .collect();
    let rate: f64 = imu[4].parse().unwrap();
    assert!((60.0..140.0).contains(&rate), "imu rate {rate}:\n{frame}");
    for p in ["acquisition", "heading", "navigation"] {
        let row = frame
            .lines()
            .find(|l| l.starts_with(p) && !l.contains("pns::"))
            .unwrap_or_else(|| panic!("no {p} row:\n{frame}"));
        assert!(row.contains("running") && row.contains(" ok "), "{row}");
    }
    assert!(frame.contains("system: pipeline-ready"), "{frame}");

    // A tool-mode recording of two seconds of the live system.
    let rec = sb.path("live.pnsrec");
    let out = sb.run_tool(
        &["record", "--out", rec.to_str().unwrap(), "--duration", "2"],
        Duration::from_secs(60),
    );
    assert_success(&out);
    assert!(String::from_utf8_lossy(&out.stderr).contains("duration reached"));
    let file = std::fs::File::open(&rec).unwrap();
    let mut reader =
        pns_formats::pnsrec::Reader::new(std::io::BufReader::new(file), "live").unwrap();
    let imu_id = reader
        .header()
        .check_layout(pns_msgs::Topic::Imu)
        .unwrap()
        .unwrap();
    let mut seqs = Vec::new();
    while let Some(r) = reader.next_record().unwrap() {
        if r.topic_id == imu_id {
            seqs.push(r.decode::<pns_msgs::Imu>().unwrap().header.seq);
        }
    }
    assert!(seqs.len() > 100, "{} imu samples in 2 s", seqs.len());
    assert!(
        seqs.windows(2).all(|w| w[1] == w[0] + 1),
        "a live tool keeps up at 100 Hz"
    );
    stop(&sb, run);
}

#[test]
fn tools_fail_clearly_when_nothing_runs() {
    let sb = Sandbox::new("nothing");
    let out = sb.run_tool(&["echo", "nav", "--wait", "0.2"], Duration::from_secs(20));
    assert_eq!(out.status.code(), Some(2));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains(&format!("{}nav", sb.prefix)) && err.contains("no system runs here"),
        "{err}"
    );
    let out = sb.run_tool(&["echo", "speed"], Duration::from_secs(20));
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("unknown topic \"speed\""));
    let out = sb.run_tool(&["top", "--once", "--wait", "0.2"], Duration::from_secs(20));
    assert_eq!(out.status.code(), Some(2));
    sb.assert_clean();
}

#[test]
fn a_stopped_tool_never_holds_up_a_lossless_run() {
    let sb = Sandbox::new("stuck");
    let seen = sb.path("echo.txt");
    let echo = sb
        .tool(&["echo", "imu", "--wait", "60"])
        .stdout(std::fs::File::create(&seen).unwrap())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    let out = sb.path("run");
    let run = sb
        .pns(&with_out(&run_args("sim:stadium", "600", "max"), &out))
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let mut run = run;
    // Once the tool has taken samples, freeze it: its buffer fills up.
    let start = Instant::now();
    while std::fs::metadata(&seen).map_or(0, |m| m.len()) == 0 {
        assert!(
            start.elapsed() < Duration::from_secs(60),
            "echo printed nothing"
        );
        std::thread::sleep(Duration::from_millis(5));
    }
    signal(&echo, Signal::SIGSTOP);
    assert!(
        run.try_wait().unwrap().is_none(),
        "the run ended before the tool was stopped: the test proves nothing"
    );
    // Were the tool waited for, each of 60 000 samples would wait the
    // 10 s lossless budget; the run finishes as if it were not there.
    let result = wait_with_timeout(run, Duration::from_secs(180));
    signal(&echo, Signal::SIGCONT);
    signal(&echo, Signal::SIGTERM);
    let _ = wait_with_timeout(echo, Duration::from_secs(20));
    assert_success(&result);
    let s = summary(&out);
    assert_eq!(s["samples_in"], 60001);
    assert_eq!(s["samples_dropped"], 0, "a tool is not the pipeline's loss");
    assert_eq!(s["delivery"], "lossless");
    sb.assert_clean();
}

fn read(path: &Path) -> Vec<u8> {
    std::fs::read(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()))
}

#[test]
fn record_then_replay_reproduces_the_run_byte_for_byte() {
    let sb = Sandbox::new("record");
    let rec = sb.path("walk.pnsrec");
    // The recorder first: it waits for the system and gets it from the start.
    let recorder = sb
        .tool(&[
            "record",
            "--out",
            rec.to_str().unwrap(),
            "--lossless",
            "--wait",
            "60",
        ])
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let run_dir = sb.path("run");
    assert_success(&sb.run_out(
        &[&run_args("sim:indoor", "60", "max")[..], &["--seed", "3"]].concat(),
        &run_dir,
        Duration::from_secs(120),
    ));
    // It stops by itself once the system has gone.
    let recorded = wait_with_timeout(recorder, Duration::from_secs(30));
    assert_success(&recorded);
    let report = String::from_utf8_lossy(&recorded.stderr);
    assert!(
        report.contains("the system has ended; missed: none"),
        "{report}"
    );
    assert!(
        report.contains("6002 imu"),
        "every sample and the end marker: {report}"
    );

    let track = read(&run_dir.join("track.csv"));
    assert!(track.len() > 2000);
    let replay = |dir: &str, extra: &[&str]| {
        let out = sb.path(dir);
        assert_success(&sb.replay(&rec, &out, extra, Duration::from_secs(120)));
        out
    };
    let first = replay("replay1", &[]);
    let second = replay("replay2", &[]);
    let in_process = replay("replay3", &["--in-process"]);
    assert!(
        read(&first.join("track.csv")) == read(&second.join("track.csv")),
        "two replays differ"
    );
    assert!(
        read(&first.join("track.csv")) == track,
        "the replay differs from the recorded run"
    );
    assert!(
        read(&in_process.join("track.csv")) == track,
        "the in-process replay differs"
    );
    assert_eq!(summary(&first)["delivery"], "lossless");
    assert!(
        summary(&first)["source"]
            .as_str()
            .unwrap()
            .starts_with("recording:")
    );

    // `--source recording:` is the same source.
    let via_run = sb.path("via-run");
    let source = format!("recording:{}", rec.display());
    assert_success(&sb.run_out(
        &["run", "--source", &source, "--speed", "max", "--in-process"],
        &via_run,
        Duration::from_secs(120),
    ));
    assert!(read(&via_run.join("track.csv")) == track);

    // Exported to CSV v1, the inputs replay to the same track.
    let csv = sb.path("input.csv");
    assert_success(&sb.run_out(
        &["export", rec.to_str().unwrap()],
        &csv,
        Duration::from_secs(60),
    ));
    let text = String::from_utf8(read(&csv)).unwrap();
    assert!(
        text.starts_with("t_s,ax,ay,az,gx,gy,gz,mx,my,mz,"),
        "{}",
        &text[..80]
    );
    assert!(
        text.contains("\n# declination_deg: "),
        "the session's metadata is kept"
    );
    let rows = text.lines().skip(1).filter(|l| !l.starts_with('#')).count();
    assert_eq!(rows, 6001);
    let from_csv = sb.path("from-csv");
    assert_success(&sb.replay(&csv, &from_csv, &["--in-process"], Duration::from_secs(120)));
    assert!(
        read(&from_csv.join("track.csv")) == track,
        "the CSV export loses something"
    );
    sb.assert_clean();
}

#[test]
fn a_lossless_recorder_is_connected_before_a_publishers_first_sample() {
    // A system creates its publishers, gets ready (the other processes
    // start and connect), then sends. A recorder that brought its side of
    // the connection up only when a sample woke it would be late whenever
    // the system filled its buffer first, and iceoryx2 drops the rest
    // unseen. Here nothing wakes the recorder: twice its buffer of quiet
    // samples, 50 ms after the system's publishers appeared (after that
    // the recorder is on its 100 ms tick, and the publisher waits for it).
    use pns_ipc::ipc;
    use pns_msgs::*;
    let sb = Sandbox::new("connect");
    let domain = pns_ipc::Domain::new(
        test_config(),
        &sb.prefix,
        pns_ipc::Delivery::Lossless,
        Duration::from_secs(10),
    )
    .unwrap();
    let node = domain
        .node::<ipc::Service>(&format!("{}system", sb.prefix))
        .unwrap();
    macro_rules! open {
        ($($t:ty),*) => { ($(domain.open::<ipc::Service, $t>(&node).unwrap()),*) };
    }
    let (session, imu, baro, gnss, heading, steps, nav, heartbeat, health) = open!(
        Session, Imu, Baro, Gnss, Heading, Step, Nav, Heartbeat, Health
    );
    let rec = sb.path("imu.pnsrec");
    let recorder = sb
        .tool(&["record", "--out", arg(&rec), "--lossless", "--wait", "30"])
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let deadline = Instant::now() + Duration::from_secs(20);
    while imu.subscriber_count() == 0 || health.subscriber_count() == 0 {
        assert!(Instant::now() < deadline, "the recorder never subscribed");
        std::thread::sleep(Duration::from_millis(5));
    }
    let others = (
        session.publisher().unwrap(),
        baro.publisher().unwrap(),
        gnss.publisher().unwrap(),
        heading.publisher().unwrap(),
        steps.publisher().unwrap(),
        nav.publisher().unwrap(),
        heartbeat.publisher().unwrap(),
        health.publisher().unwrap(),
    );
    let mut publisher = imu.publisher().unwrap();
    std::thread::sleep(Duration::from_millis(50));
    let n = 2 * imu.settings().subscriber_max_buffer;
    for _ in 0..n {
        publisher.publish_quiet(Imu::default()).unwrap();
    }
    assert_eq!(publisher.undelivered(), 0);
    std::thread::sleep(Duration::from_millis(300));
    drop((publisher, others));
    let recorded = wait_with_timeout(recorder, Duration::from_secs(30));
    assert_success(&recorded);
    let report = stderr(&recorded);
    assert!(report.contains("the system has ended"), "{report}");
    assert!(report.contains(&format!(", {n} imu,")), "{report}");
    assert!(report.contains("missed: none"), "{report}");
}

/// A small recording of this build: a session and `n` IMU samples.
fn small_recording(path: &Path, entries: Option<Vec<pns_formats::pnsrec::TopicEntry>>, n: u64) {
    use pns_formats::pnsrec::Writer;
    let file = std::io::BufWriter::new(std::fs::File::create(path).unwrap());
    let w = match entries {
        Some(e) => Writer::with_entries(file, &e).unwrap(),
        None => Writer::new(file).unwrap(),
    };
    still_recording(w, n, 0);
}

#[test]
fn a_recording_of_another_layout_is_refused_naming_the_topic() {
    let sb = Sandbox::new("layout");
    let path = sb.path("old.pnsrec");
    let entries = entries_with_an_old_imu();
    small_recording(&path, Some(entries), 0);
    for extra in [&[][..], &["--in-process"][..]] {
        let out = sb.path("o");
        let result = sb.replay(&path, &out, extra, Duration::from_secs(60));
        assert_eq!(result.status.code(), Some(2), "{result:?}");
        let err = String::from_utf8_lossy(&result.stderr);
        assert!(
            err.contains("old.pnsrec: topic imu was recorded as pns::Imu/v0 (120 bytes")
                && err.contains("layouts differ"),
            "{err}"
        );
    }
    sb.assert_clean();
}

#[test]
fn a_truncated_or_corrupt_recording_names_the_record_and_offset() {
    let sb = Sandbox::new("truncated");
    let good = sb.path("good.pnsrec");
    small_recording(&good, None, 50);
    let bytes = read(&good);
    let truncated = sb.path("cut.pnsrec");
    std::fs::write(&truncated, &bytes[..bytes.len() - 60]).unwrap();
    let corrupt = sb.path("flip.pnsrec");
    let mut flipped = bytes.clone();
    let at = bytes.len() - 100;
    flipped[at] ^= 0x40;
    std::fs::write(&corrupt, &flipped).unwrap();
    for (file, expect) in [
        (&truncated, "cut.pnsrec: truncated: record 50 at byte"),
        (&corrupt, "flip.pnsrec: corrupt record 50 at byte"),
    ] {
        let out = sb.path("o");
        let result = sb.replay(file, &out, &["--in-process"], Duration::from_secs(60));
        assert_eq!(result.status.code(), Some(2));
        let err = String::from_utf8_lossy(&result.stderr);
        assert!(err.contains(expect), "{err}");
        let export = sb.run_out(
            &["export", file.to_str().unwrap()],
            &sb.path("x.csv"),
            Duration::from_secs(60),
        );
        assert_eq!(export.status.code(), Some(2));
        assert!(String::from_utf8_lossy(&export.stderr).contains(expect));
    }
    // A CSV v1 file still replays as before (dispatch on the magic).
    let csv = sb.path("input.csv");
    sb.sim(&["--scenario", "stadium", "--duration", "5"], &sb.dir);
    assert_success(&sb.replay(
        &csv,
        &sb.path("csv"),
        &["--in-process"],
        Duration::from_secs(60),
    ));
}

#[test]
fn plot_writes_png_and_svg_of_a_run_with_its_truth() {
    let sb = Sandbox::new("plot");
    let dir = sb.path("run");
    sb.sim(&["--scenario", "urban", "--duration", "60"], &dir);
    let args = run_args("sim:urban", "60", "max");
    let out = sb.run_out(
        &[&args[..], &["--in-process", "--plot"]].concat(),
        &dir,
        Duration::from_secs(120),
    );
    assert_success(&out);
    let (header, rows) = read_csv(&dir.join("heading.csv"));
    assert_eq!(header.join(","), pns_formats::HEADING_HEADER);
    // 10 Hz over a minute, plus the edges of disturbed stretches.
    assert!(
        (600..700).contains(&rows.len()),
        "{} heading rows",
        rows.len()
    );
    let (_, steps) = read_csv(&dir.join("track.csv"));
    let (_, cov) = read_csv(&dir.join("covariance.csv"));
    assert_eq!(cov.len(), steps.len(), "one covariance row per step");
    let (_, fixes) = read_csv(&dir.join("gnss.csv"));
    assert!(fixes.len() > 30, "urban has GNSS at 1 Hz: {}", fixes.len());
    for name in ["plot-track", "plot-time"] {
        let png = read(&dir.join(format!("{name}.png")));
        assert!(
            png.starts_with(b"\x89PNG\r\n\x1a\n"),
            "{name}.png is no PNG"
        );
        assert!(png.len() > 20_000, "{name}.png is {} bytes", png.len());
        let svg = String::from_utf8(read(&dir.join(format!("{name}.svg")))).unwrap();
        assert!(svg.contains("<svg") && svg.contains("</svg>"), "{name}.svg");
        assert!(
            svg.contains("<polyline") || svg.contains("<path"),
            "{name}.svg has no curve"
        );
    }
    let track_svg = String::from_utf8(read(&dir.join("plot-track.svg"))).unwrap();
    for label in ["PNS track", "truth", "GNSS fix", "1σ ellipse"] {
        assert!(track_svg.contains(label), "plot-track.svg lacks {label:?}");
    }
    let time_svg = String::from_utf8(read(&dir.join("plot-time.svg"))).unwrap();
    for label in [
        "Azimuth",
        "Gyro bias",
        "Reliability indicators",
        "External reliability",
    ] {
        assert!(time_svg.contains(label), "plot-time.svg lacks {label:?}");
    }

    // A plain run directory (track.csv only) still plots, saying what is missing.
    let plain = sb.path("plain");
    let args = run_args("sim:stadium", "30", "max");
    assert_success(&sb.run_out(
        &[&args[..], &["--in-process"]].concat(),
        &plain,
        Duration::from_secs(120),
    ));
    assert_success(&sb.run(&["plot", plain.to_str().unwrap()], Duration::from_secs(60)));
    let svg = String::from_utf8(read(&plain.join("plot-time.svg"))).unwrap();
    assert!(
        svg.contains("no heading.csv"),
        "the missing bias data is said"
    );
    let missing = sb.run(
        &["plot", sb.path("nowhere").to_str().unwrap()],
        Duration::from_secs(20),
    );
    assert_eq!(missing.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&missing.stderr).contains("nowhere/track.csv"));
}
