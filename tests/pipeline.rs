//! The four processes end to end on the simulator: the contract files,
//! multi-process = in-process = replay, bad rows, clean shutdown.

#![allow(
    clippy::unwrap_used,
    clippy::expect_used,
    clippy::panic,
    clippy::indexing_slicing
)]

mod common;

use common::*;
use pns_sim::{Scenario, SimSettings, Simulator};
use std::time::Duration;

const TRACK_HEADER: &str = "t_s,east_m,north_m,up_m,lat_deg,lon_deg,alt_m,azimuth_deg,sigma_azimuth_deg,sigma_east_m,sigma_north_m,steps,distance_m,mode,disturbed,redundancy_pct,reliability_plan_pct,reliability_alt_pct,external_reliability_m,health_flags";

/// Truth at time `t_ns` of the default stadium walk (seed 1).
fn stadium_truth_at(t_ns: u64) -> (f64, f64) {
    let sim = Simulator::new(Scenario::Stadium, &SimSettings::default(), 1).unwrap();
    let mut last = (0.0, 0.0);
    for o in sim {
        if o.truth.t_ns > t_ns {
            break;
        }
        last = (o.truth.east_m, o.truth.north_m);
    }
    last
}

#[test]
fn pns_run_spawns_four_processes_and_follows_the_stadium() {
    let sb = Sandbox::new("four");
    let out = sb.path("run");
    let args = run_args("sim:stadium", "120", "max");
    let result = sb.run_out(&args, &out, Duration::from_secs(120));
    assert_success(&result);

    let s = summary(&out);
    let processes = s["processes"].as_object().unwrap();
    let mut pids: Vec<u64> = ["supervisor", "acquisition", "heading", "navigation"]
        .iter()
        .map(|p| {
            processes[*p]["pid"]
                .as_u64()
                .unwrap_or_else(|| panic!("{p} has no pid"))
        })
        .collect();
    pids.sort_unstable();
    pids.dedup();
    assert_eq!(pids.len(), 4, "four separate processes: {pids:?}");
    for p in ["acquisition", "heading", "navigation"] {
        assert_eq!(
            processes[p]["final_state"], "finished",
            "{p}: {:?}",
            processes[p]
        );
    }
    assert_summary_has(&s, &["calibration"]);
    // The walk starts with a turn on the spot: the compass is calibrated from it.
    assert_calibrated_from_the_turn(&s);
    assert_eq!(s["samples_in"], 12001);
    assert_eq!(s["samples_dropped"], 0);
    assert!(s["latency"]["navigation"]["p99_us"].as_f64().unwrap() > 0.0);

    let (header, rows) = read_csv(&out.join("track.csv"));
    assert_eq!(header.join(","), TRACK_HEADER);
    assert_eq!(
        rows.len() as u64,
        s["steps"].as_u64().unwrap(),
        "one row per step"
    );
    let geojson: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("track.geojson")).unwrap()).unwrap();
    assert_eq!(geojson["type"], "FeatureCollection");
    assert_eq!(
        geojson["features"][0]["geometry"]["coordinates"]
            .as_array()
            .unwrap()
            .len(),
        rows.len()
    );

    // The track follows the stadium: end point within 5 % of the distance.
    let last = rows.last().unwrap();
    let t_ns = pns_acquisition_core::csv_v1::parse_seconds_to_ns(&last[0]).unwrap();
    let (e, n): (f64, f64) = (last[1].parse().unwrap(), last[2].parse().unwrap());
    let (te, tn) = stadium_truth_at(t_ns);
    let distance: f64 = s["distance_m"].as_f64().unwrap();
    let error = (e - te).hypot(n - tn);
    assert!(distance > 80.0, "walked {distance} m");
    assert!(
        error < 0.05 * distance,
        "end-point error {error:.2} m over {distance:.1} m"
    );
    sb.assert_clean();
}

/// The fields of the `summary.json` contract, and `extra` besides.
fn assert_summary_has(s: &serde_json::Value, extra: &[&str]) {
    const CONTRACT: [&str; 8] = [
        "distance_m",
        "steps",
        "duration_s",
        "end_east_m",
        "end_north_m",
        "samples_in",
        "samples_dropped",
        "rows_rejected",
    ];
    for key in CONTRACT.iter().chain(extra) {
        assert!(s.get(key).is_some(), "summary lacks {key}");
    }
}

/// `summary.json`'s `calibration`: from the stadium's turn on the spot.
fn assert_calibrated_from_the_turn(s: &serde_json::Value) {
    let c = &s["calibration"];
    assert_eq!(c["state"], "calibrated", "{c}");
    assert_eq!(c["source"], "turn", "{c}");
    assert_eq!(c["reason"], "none", "{c}");
    assert!(c["samples"].as_u64().unwrap() > 0, "{c}");
    let residual = c["residual_ut"].as_f64().unwrap();
    assert!(residual.is_finite() && residual >= 0.0, "{c}");
    let sigma = c["sigma_deg"].as_f64().unwrap();
    assert!(sigma.is_finite() && sigma > 0.0 && sigma < 10.0, "{c}");
}

#[test]
fn an_in_process_stadium_run_ends_calibrated_from_its_turn_on_the_spot() {
    let sb = Sandbox::new("calturn");
    let out = sb.path("run");
    let args = [
        &run_args("sim:stadium", "120", "max")[..],
        &["--in-process"],
    ]
    .concat();
    assert_success(&sb.run_out(&args, &out, Duration::from_secs(120)));
    let s = summary(&out);
    assert_eq!(s["pipeline"], "in-process");
    assert_calibrated_from_the_turn(&s);
    // Only added: the contract's fields are all still there.
    assert_summary_has(&s, &["processes", "latency", "aiding"]);
}

/// Both ways a stage can sleep on its input (`[ipc] wakeup`) give the
/// in-process track, byte for byte.
#[test]
fn in_process_and_multi_process_tracks_are_identical() {
    let sb = Sandbox::new("same");
    let event = sb.path("event.toml");
    std::fs::write(&event, "[ipc]\nwakeup = \"event\"\n").unwrap();
    let run = |dir: &str, extra: &[&str]| {
        let out = sb.path(dir);
        let args = [
            &run_args("sim:urban", "90", "max")[..],
            &["--seed", "7"],
            extra,
        ]
        .concat();
        assert_success(&sb.run_out(&args, &out, Duration::from_secs(120)));
        out
    };
    let multi = run("multi", &[]);
    let on_events = run("events", &["--config", event.to_str().unwrap()]);
    let single = run("single", &["--in-process"]);
    for file in ["track.csv", "track.geojson"] {
        let b = std::fs::read(single.join(file)).unwrap();
        assert!(!b.is_empty());
        for (dir, how) in [(&multi, "futex"), (&on_events, "event")] {
            let a = std::fs::read(dir.join(file)).unwrap();
            assert!(
                a == b,
                "{file} differs between multi-process ({how} wake-ups) and in-process"
            );
        }
    }
    let (ms, ss) = (summary(&multi), summary(&single));
    assert_eq!(ms["pipeline"], "multi-process");
    assert_eq!(ss["pipeline"], "in-process");
    assert_eq!(ms["steps"], ss["steps"]);
    // What the aiding did with the walk's GNSS fixes, the same both ways.
    assert_eq!(ms["aiding"], ss["aiding"]);
    // And how the compass calibration ended.
    assert_eq!(ms["calibration"], ss["calibration"]);
    assert_ne!(ms["calibration"]["state"], "unknown");
    let gnss = ms["aiding"]["gnss_accepted"].as_u64().unwrap();
    assert!(gnss > 30, "{}", ms["aiding"]);
    sb.assert_clean();
}

#[test]
fn sim_then_replay_reproduces_the_run() {
    let sb = Sandbox::new("replay");
    let sim_dir = sb.path("sim");
    let run_dir = sb.path("run");
    let replay_dir = sb.path("replay");
    sb.sim(
        &["--scenario", "indoor", "--seed", "3", "--duration", "60"],
        &sim_dir,
    );
    for f in ["input.csv", "truth.csv", "truth-steps.csv"] {
        assert!(sim_dir.join(f).is_file(), "pns sim wrote no {f}");
    }
    let (truth_header, _) = read_csv(&sim_dir.join("truth.csv"));
    assert_eq!(
        truth_header.join(","),
        "t_s,east_m,north_m,up_m,heading_deg"
    );
    assert_success(&sb.run_out(
        &[&run_args("sim:indoor", "60", "max")[..], &["--seed", "3"]].concat(),
        &run_dir,
        Duration::from_secs(120),
    ));
    let input = sim_dir.join("input.csv");
    assert_success(&sb.replay(&input, &replay_dir, &[], Duration::from_secs(120)));
    let a = std::fs::read(run_dir.join("track.csv")).unwrap();
    let b = std::fs::read(replay_dir.join("track.csv")).unwrap();
    assert!(a.len() > TRACK_HEADER.len() + 100);
    assert!(a == b, "replaying the simulated input changes the track");
    assert_eq!(summary(&replay_dir)["delivery"], "lossless");
    sb.assert_clean();
}

fn csv_with_a_bad_row(sb: &Sandbox) -> std::path::PathBuf {
    let sim_dir = sb.path("sim");
    sb.sim(&["--scenario", "stadium", "--duration", "20"], &sim_dir);
    let mut lines = input_lines(&sim_dir);
    // Line 501 (1-based) becomes a row with a NaN.
    let fields: Vec<&str> = lines[500].split(',').collect();
    let mut broken: Vec<String> = fields.iter().map(|s| s.to_string()).collect();
    broken[3] = "NaN".to_owned();
    lines[500] = broken.join(",");
    let path = sb.path("bad.csv");
    std::fs::write(&path, lines.join("\n") + "\n").unwrap();
    path
}

#[test]
fn a_bad_csv_row_is_skipped_counted_and_reported_with_its_line_number() {
    let sb = Sandbox::new("badrow");
    let input = csv_with_a_bad_row(&sb);
    let out = sb.path("out");
    assert_success(&sb.replay(&input, &out, &[], Duration::from_secs(60)));
    let s = summary(&out);
    assert_eq!(s["rows_rejected"], 1);
    let rejected = s["rejected_rows"][0].as_str().unwrap();
    assert!(rejected.contains("bad.csv:501:"), "{rejected}");
    assert!(rejected.contains("az"), "{rejected}");
    sb.assert_clean();
}

#[test]
fn a_bad_csv_row_rejects_the_file_when_configured() {
    let sb = Sandbox::new("reject");
    let input = csv_with_a_bad_row(&sb);
    let config = sb.path("strict.toml");
    std::fs::write(&config, "[acquisition]\nbad_rows = \"reject\"\n").unwrap();
    let out = sb.path("out");
    let extra = ["--in-process", "--config", config.to_str().unwrap()];
    let result = sb.replay(&input, &out, &extra, Duration::from_secs(60));
    assert_eq!(result.status.code(), Some(2));
    let stderr = String::from_utf8_lossy(&result.stderr);
    assert!(stderr.contains("bad.csv:501:"), "{stderr}");
}

#[test]
fn a_missing_recording_is_a_clear_error() {
    let sb = Sandbox::new("missing");
    let result = sb.run(
        &[
            "replay",
            "/nonexistent/walk.csv",
            "--out",
            sb.path("o").to_str().unwrap(),
        ],
        Duration::from_secs(20),
    );
    assert_eq!(result.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&result.stderr).contains("/nonexistent/walk.csv"));
}

fn children_of(pid: u32) -> Vec<u32> {
    std::fs::read_to_string(format!("/proc/{pid}/task/{pid}/children"))
        .unwrap_or_default()
        .split_whitespace()
        .filter_map(|p| p.parse().ok())
        .collect()
}

fn start_realtime(sb: &Sandbox, out: &std::path::Path) -> std::process::Child {
    let mut cmd = sb.pns(&with_out(
        &["run", "--source", "sim:stadium", "--speed", "realtime"],
        out,
    ));
    use std::os::unix::process::CommandExt;
    cmd.process_group(0);
    cmd.stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::piped());
    cmd.spawn().unwrap()
}

fn wait_for_children(pid: u32) -> Vec<u32> {
    let start = std::time::Instant::now();
    loop {
        let c = children_of(pid);
        if c.len() == 3 {
            return c;
        }
        assert!(start.elapsed() < Duration::from_secs(20), "children: {c:?}");
        std::thread::sleep(Duration::from_millis(50));
    }
}

fn assert_shuts_down_cleanly(
    sb: &Sandbox,
    child: std::process::Child,
    children: &[u32],
    out: &std::path::Path,
) {
    let output = wait_with_timeout(child, Duration::from_secs(15));
    for pid in children {
        assert!(!process_exists(*pid), "child {pid} still running");
    }
    // Stopped by request: not a failure of the system, but not a finished walk either.
    assert_eq!(
        output.status.code(),
        Some(1),
        "{}",
        String::from_utf8_lossy(&output.stderr)
    );
    let s = summary(out);
    assert!(s["samples_in"].as_u64().unwrap() > 50, "{s}");
    let (_, rows) = read_csv(&out.join("track.csv"));
    assert!(!rows.is_empty() || s["steps"] == 0);
    sb.assert_clean();
}

/// Starts a realtime system, lets it walk 1.5 s, then `send` a signal to
/// the supervisor's PID; every process must stop and leave nothing behind.
fn stops_cleanly_on(test: &str, send: fn(nix::unistd::Pid) -> nix::Result<()>) {
    let sb = Sandbox::new(test);
    let out = sb.path("out");
    let child = start_realtime(&sb, &out);
    let pid = child.id();
    let children = wait_for_children(pid);
    std::thread::sleep(Duration::from_millis(1500));
    send(nix::unistd::Pid::from_raw(pid as i32)).unwrap();
    assert_shuts_down_cleanly(&sb, child, &children, &out);
}

#[test]
fn sigterm_to_the_supervisor_stops_every_process_and_leaves_nothing_behind() {
    stops_cleanly_on("sigterm", |pid| {
        nix::sys::signal::kill(pid, nix::sys::signal::Signal::SIGTERM)
    });
}

#[test]
fn ctrl_c_on_the_process_group_stops_every_process_and_leaves_nothing_behind() {
    // What a terminal does on Ctrl-C: SIGINT to the whole foreground group.
    stops_cleanly_on("sigint", |pid| {
        nix::sys::signal::killpg(pid, nix::sys::signal::Signal::SIGINT)
    });
}

#[test]
fn a_second_system_under_the_same_prefix_is_refused_and_the_first_runs_on() {
    let sb = Sandbox::new("twice");
    let first_out = sb.path("first");
    let first = sb.spawn_out(&run_args("sim:stadium", "5", "realtime"), &first_out);
    // The first system is up once its last stage is.
    let _ = watch::service_pid(&sb.prefix, "navigation", Duration::from_secs(10));
    let second_out = sb.path("second");
    let second = sb.run_out(
        &run_args("sim:stadium", "2", "max"),
        &second_out,
        Duration::from_secs(30),
    );
    let stderr = String::from_utf8_lossy(&second.stderr);
    assert!(!second.status.success(), "{stderr}");
    assert!(
        stderr.contains("another PNS system is running under the service prefix"),
        "{stderr}"
    );
    assert!(!second_out.join("summary.json").exists());

    let (status, stderr) = first.wait(Duration::from_secs(30));
    assert!(status.success(), "{stderr}");
    let summary = summary(&first_out);
    assert_eq!(summary["samples_dropped"], 0, "{summary}");
    assert_eq!(summary["samples_in"], 501, "{summary}");
    sb.assert_clean();
}
