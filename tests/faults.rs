//! Fault injection into the real multi-process system: a killed heading
//! fusion, a stopped navigation, a CPU hog, a process that dies at every
//! start. Each test watches `health` and the heartbeats from outside, as
//! a tool would, under its own service prefix; the tests of this file run
//! one at a time, since they judge timing.

#![allow(
    clippy::unwrap_used,
    clippy::expect_used,
    clippy::panic,
    clippy::indexing_slicing
)]

mod common;

use common::watch::{self, Seen, Watcher, service_pid, signal};
use common::*;
use nix::sys::signal::Signal;
use pns_ipc::clock::monotonic_ns;
use pns_msgs::{health_flags, health_state, process, run_state};
use pns_sim::{Scenario, SimSettings, Simulator};
use std::path::{Path, PathBuf};
use std::sync::Mutex;
use std::time::Duration;

/// The tests judge timing: one at a time.
static SERIAL: Mutex<()> = Mutex::new(());

fn serial() -> std::sync::MutexGuard<'static, ()> {
    SERIAL.lock().unwrap_or_else(|e| e.into_inner())
}

const MS: u64 = 1_000_000;

/// Walking starts after 5 s (no calibration turn), so that a fault a few
/// seconds in lands mid-walk.
const WALK_SOON: &str = "[sim.route]\ncalibration_turn = false\nstart_standstill_s = 5.0\n";

fn write_config(sb: &Sandbox, name: &str, text: &str) -> PathBuf {
    let path = sb.path(name);
    std::fs::write(&path, text).unwrap();
    path
}

/// A fault test: alone (the serial guard), in its own sandbox, with a
/// configuration whose walk starts soon.
fn walk_soon(test: &str) -> (std::sync::MutexGuard<'static, ()>, Sandbox, PathBuf) {
    let serial = serial();
    let sb = Sandbox::new(test);
    let config = write_config(&sb, "walk.toml", WALK_SOON);
    (serial, sb, config)
}

/// Stops navigation 3 s into `run` for 2 s, then waits for the run to
/// succeed: when it was stopped and continued, and what `watcher` saw.
fn stop_navigation(sb: &Sandbox, run: watch::Background, watcher: Watcher) -> (u64, u64, Seen) {
    let navigation = service_pid(&sb.prefix, "navigation", Duration::from_secs(10));
    std::thread::sleep(Duration::from_secs(3));
    let stopped_at = monotonic_ns();
    signal(navigation, Signal::SIGSTOP);
    std::thread::sleep(Duration::from_secs(2));
    let continued_at = monotonic_ns();
    signal(navigation, Signal::SIGCONT);
    let (status, stderr) = run.wait(Duration::from_secs(60));
    assert!(status.success(), "{status:?}\n{stderr}");
    (stopped_at, continued_at, watcher.stop())
}

/// Horizontal error of the last row against the simulator's truth.
fn end_error(settings: &SimSettings, rows: &[TrackRow]) -> f64 {
    let last = rows.last().unwrap();
    let truth = Simulator::new(Scenario::Stadium, settings, 1)
        .unwrap()
        .find(|o| o.truth.t_ns >= last.t_ns)
        .unwrap()
        .truth;
    (last.east - truth.east_m).hypot(last.north - truth.north_m)
}

fn sim_settings(config: &Path) -> SimSettings {
    pns_config::LoadedConfig::load(Some(config))
        .unwrap()
        .config
        .sim
}

#[test]
fn a_killed_heading_is_seen_dead_restarted_within_a_second_and_the_track_does_not_jump() {
    let (_serial, sb, config) = walk_soon("kill");
    let config_s = config.to_str().unwrap();
    let common = [
        "--source",
        "sim:stadium",
        "--duration",
        "80",
        "--config",
        config_s,
    ];

    // The undisturbed run (in-process, lossless: the reference answer).
    let reference = sb.path("reference");
    let mut args = vec!["run", "--speed", "max", "--in-process"];
    args.extend(common);
    args.extend(["--out", reference.to_str().unwrap()]);
    assert_success(&sb.run(&args, Duration::from_secs(120)));

    let watcher = Watcher::start(&sb.prefix);
    let out = sb.path("killed");
    let mut args = vec!["run", "--speed", "4x"];
    args.extend(common);
    args.extend(["--out", out.to_str().unwrap()]);
    let run = sb.spawn(&args);
    let heading = service_pid(&sb.prefix, "heading", Duration::from_secs(10));
    // 8 s of wall time at 4x: 32 s into the walk's sensor time, walking.
    std::thread::sleep(Duration::from_secs(8));
    let killed_at = monotonic_ns();
    signal(heading, Signal::SIGKILL);
    let (status, stderr) = run.wait(Duration::from_secs(60));
    assert!(status.success(), "{status:?}\n{stderr}");
    let seen = watcher.stop();

    let dead = seen
        .first_state(process::HEADING, health_state::DEAD, killed_at)
        .expect("heading never reported dead");
    // Dead by the first verdict judged 100 ms after the kill: when that
    // was is up to the scheduler of a loaded machine, what it said is not.
    let due = seen
        .first_verdict_at_or_after(killed_at + 100 * MS)
        .expect("no verdict after the kill");
    assert!(
        dead <= due,
        "dead reported {} ms after the kill, a verdict {} ms after it said otherwise",
        (dead - killed_at) / MS,
        (due - killed_at) / MS
    );
    let running = seen
        .first_beat_of_new_pid(process::HEADING, heading, run_state::RUNNING, killed_at)
        .expect("heading never ran again");
    assert!(
        running - killed_at <= 1000 * MS,
        "running again {} ms after the kill",
        (running - killed_at) / MS
    );
    let states = seen.states_of(process::HEADING);
    assert!(
        states
            .windows(2)
            .any(|w| w == [health_state::DEAD, health_state::RESTARTED]),
        "{states:?}"
    );
    assert_eq!(states.last(), Some(&health_state::FINISHED), "{states:?}");

    let s = summary(&out);
    assert_eq!(s["processes"]["heading"]["restarts"], 1);
    assert_eq!(
        s["processes"]["heading"]["pids"].as_array().unwrap().len(),
        2
    );
    for p in ["acquisition", "navigation"] {
        assert_eq!(s["processes"][p]["restarts"], 0, "{p}");
    }

    // Navigation's solutions say the heading was away...
    let rows = track(&out);
    let flagged: Vec<&TrackRow> = rows
        .iter()
        .filter(|r| r.health_flags & health_flags::HEADING_DEGRADED != 0)
        .collect();
    assert!(
        !flagged.is_empty(),
        "no solution flagged the heading's restart"
    );
    assert!(
        flagged.len() < rows.len() / 3,
        "{} of {} flagged",
        flagged.len(),
        rows.len()
    );
    // ...but kept their position: no jump, no return to the origin.
    let worst = rows
        .windows(2)
        .map(|w| (w[1].east - w[0].east).hypot(w[1].north - w[0].north))
        .fold(0.0f64, f64::max);
    assert!(
        worst < 3.0,
        "the track jumps {worst:.1} m between two steps"
    );
    let settings = sim_settings(&config);
    let walked = track(&reference).len() as f64 * 0.75;
    let (e_ref, e_killed) = (
        end_error(&settings, &track(&reference)),
        end_error(&settings, &rows),
    );
    assert!(
        e_killed <= e_ref + 0.01 * walked,
        "end error {e_killed:.2} m after the kill, {e_ref:.2} m without, {walked:.0} m walked"
    );
    sb.assert_clean();
}

#[test]
fn a_stopped_navigation_is_stalled_within_five_periods_and_a_lossless_replay_loses_nothing() {
    let (_serial, sb, config) = walk_soon("stop");
    let recording = sb.path("walk");
    let config_s = config.to_str().unwrap();
    sb.sim(
        &[
            "--scenario",
            "stadium",
            "--duration",
            "9",
            "--config",
            config_s,
        ],
        &recording,
    );
    let input = recording.join("input.csv");
    let source = format!("replay:{}", input.display());
    let reference = sb.path("reference");
    assert_success(&sb.replay(
        &input,
        &reference,
        &["--in-process"],
        Duration::from_secs(60),
    ));

    let watcher = Watcher::start(&sb.prefix);
    let out = sb.path("stopped");
    let run = sb.spawn_out(
        &[
            "run",
            "--source",
            &source,
            "--speed",
            "realtime",
            "--delivery",
            "lossless",
        ],
        &out,
    );
    let (stopped_at, continued_at, seen) = stop_navigation(&sb, run, watcher);

    // 100 Hz: five sensor periods are 50 ms. Every verdict the supervisor
    // judged from then until SIGCONT says stalled. When it got to judge is
    // up to the scheduler of a loaded machine; what it said is not.
    let verdicts = seen.verdicts_between(process::NAVIGATION, stopped_at + 50 * MS, continued_at);
    assert!(
        verdicts.len() > 10,
        "{} verdicts in the 2 s stopped",
        verdicts.len()
    );
    assert!(
        verdicts.iter().all(|&s| s == health_state::STALLED),
        "verdicts from 50 ms after SIGSTOP: {verdicts:?}"
    );
    let back = seen
        .first_state(process::NAVIGATION, health_state::OK, continued_at)
        .expect("navigation never came back to ok");
    assert!(back - continued_at < 2000 * MS);
    // Its producers were not the ones stuck.
    for p in [process::ACQUISITION, process::HEADING] {
        let states = seen.states_of(p);
        let when = |state| {
            seen.first_state(p, state, 0).map(|t| {
                format!(
                    "{state} at {:+} ms from SIGSTOP, {:+} ms from SIGCONT",
                    (t as i64 - stopped_at as i64) / MS as i64,
                    (t as i64 - continued_at as i64) / MS as i64
                )
            })
        };
        // The longest silence between its heartbeats, and its end.
        let beats: Vec<(u64, u32)> = seen
            .heartbeats
            .iter()
            .filter(|(_, h)| h.process == p)
            .map(|(t, h)| (*t, h.state))
            .collect();
        let silence = beats
            .windows(2)
            .map(|w| (w[1].0.saturating_sub(w[0].0), w[1]))
            .max()
            .map(|(gap, (t, state))| {
                format!(
                    "{} ms of silence until {:+} ms from SIGCONT (beat state {state})",
                    gap / MS,
                    (t as i64 - continued_at as i64) / MS as i64
                )
            });
        for state in [health_state::STALLED, health_state::DEAD] {
            assert!(
                !states.contains(&state),
                "{p}: {states:?}; {:?}; {silence:?}",
                when(state)
            );
        }
    }

    // Lossless: the same track as an undisturbed replay, nothing dropped.
    let s = summary(&out);
    assert_eq!(
        s["samples_dropped"],
        0,
        "{}",
        serde_json::to_string_pretty(&s["processes"]).unwrap()
    );
    assert!(
        std::fs::read(out.join("track.csv")).unwrap()
            == std::fs::read(reference.join("track.csv")).unwrap(),
        "the stop changed the track"
    );
    sb.assert_clean();
}

#[test]
fn a_stopped_navigation_in_live_delivery_drops_samples_and_says_so() {
    let (_serial, sb, config) = walk_soon("stoplive");
    let watcher = Watcher::start(&sb.prefix);
    let out = sb.path("live");
    // Twice real time: 2 s stopped is 4 s of samples, more than the
    // subscriber buffers hold.
    let args = run_args("sim:stadium", "16", "2x");
    let run = sb.spawn_out(
        &[&args[..], &["--config", config.to_str().unwrap()]].concat(),
        &out,
    );
    let (stopped_at, _, seen) = stop_navigation(&sb, run, watcher);
    assert!(
        seen.first_state(process::NAVIGATION, health_state::STALLED, stopped_at)
            .is_some()
    );
    let s = summary(&out);
    let dropped = s["processes"]["navigation"]["samples_dropped"]
        .as_u64()
        .unwrap();
    assert!(dropped > 100, "{dropped} dropped");
    assert_eq!(s["samples_dropped"].as_u64().unwrap(), dropped);
    // The solutions after the stop say their input had a gap.
    assert!(
        track(&out)
            .iter()
            .any(|r| r.health_flags & health_flags::INPUT_GAP != 0)
    );
    sb.assert_clean();
}

/// Busy threads on every core, for `duration`.
fn cpu_hog(duration: Duration) -> Vec<std::thread::JoinHandle<()>> {
    let cores = std::thread::available_parallelism().map_or(2, |n| n.get());
    (0..2 * cores)
        .map(|_| {
            std::thread::spawn(move || {
                let start = std::time::Instant::now();
                let mut x = 0u64;
                while start.elapsed() < duration {
                    x = x.wrapping_mul(6_364_136_223_846_793_005).wrapping_add(1);
                    std::hint::black_box(x);
                }
            })
        })
        .collect()
}

/// This process's niceness, from /proc/self/stat (field 19).
fn own_niceness() -> Option<i32> {
    let stat = std::fs::read_to_string("/proc/self/stat").ok()?;
    // Fields after the parenthesised command name; nice is the 17th of them.
    stat.rsplit_once(')')?
        .1
        .split_whitespace()
        .nth(16)?
        .parse()
        .ok()
}

#[test]
fn a_cpu_hog_makes_stages_late_or_stalled_but_nothing_dies_and_all_recover() {
    if let Some(nice) = own_niceness().filter(|n| *n > 0) {
        // The hog runs at the tests' own priority; niced, it no longer
        // outweighs a pipeline below it enough to delay it by a period.
        eprintln!(
            "skipped: the tests run at niceness {nice}; the CPU hog needs them at 0 or below"
        );
        return;
    }
    let _serial = serial();
    let sb = Sandbox::new("hog");
    // Late beyond one sensor period; the pipeline runs at the lowest
    // priority, so the hog (at the normal one) really takes its cores.
    // A stage the scheduler gives no slice for three periods is silent,
    // and stalled rather than late: which of the two depends on the
    // scheduler; that the hog is seen, that nothing is killed for it and
    // that all recover does not.
    let config = write_config(
        &sb,
        "hog.toml",
        &format!("{WALK_SOON}[supervisor]\nlate_latency_periods = 1.0\n"),
    );
    let watcher = Watcher::start(&sb.prefix);
    let out = sb.path("hogged");
    let mut command = std::process::Command::new("nice");
    command
        .args(["-n", "19"])
        .arg(env!("CARGO_BIN_EXE_pns"))
        .args(run_args("sim:stadium", "12", "realtime"))
        .args(["--config", arg(&config)])
        .args(with_out(&["--prefix", &sb.prefix], &out))
        .args(["--domain", TEST_DOMAIN])
        .env("RUST_LOG", "warn")
        .stdout(std::process::Stdio::null())
        .stderr(std::fs::File::create(sb.path("stderr.txt")).unwrap());
    let run = common::watch::Background {
        child: command.spawn().unwrap(),
        stderr: sb.path("stderr.txt"),
    };
    std::thread::sleep(Duration::from_secs(3));
    let hog_from = monotonic_ns();
    for t in cpu_hog(Duration::from_secs(4)) {
        t.join().unwrap();
    }
    let hog_until = monotonic_ns();
    let (status, stderr) = run.wait(Duration::from_secs(60));
    assert!(status.success(), "{status:?}\n{stderr}");
    let seen = watcher.stop();

    let stages = [process::ACQUISITION, process::HEADING, process::NAVIGATION];
    let during: Vec<Vec<u32>> = stages
        .iter()
        .map(|&p| seen.verdicts_between(p, hog_from, hog_until))
        .collect();
    assert!(
        during
            .iter()
            .flatten()
            .any(|&s| s == health_state::LATE || s == health_state::STALLED),
        "no stage was late or stalled under the hog: {during:?}"
    );
    for p in stages {
        // Back to ok once the hog is gone (the walk runs 5 s more).
        let after = seen.verdicts_between(p, hog_until + 500 * MS, u64::MAX);
        assert!(
            after.contains(&health_state::OK),
            "{p} never ok after the hog: {:?}",
            seen.states_of(p)
        );
        let states = seen.states_of(p);
        for bad in [
            health_state::DEAD,
            health_state::RESTARTED,
            health_state::FAILED,
        ] {
            assert!(!states.contains(&bad), "{p}: {states:?}");
        }
    }
    let s = summary(&out);
    for p in ["acquisition", "heading", "navigation"] {
        assert_eq!(s["processes"][p]["restarts"], 0, "{p}");
        assert_eq!(s["processes"][p]["final_state"], "finished", "{p}");
    }
    sb.assert_clean();
}

#[test]
fn a_process_that_dies_at_every_start_is_backed_off_then_failed_and_the_rest_runs() {
    let _serial = serial();
    let sb = Sandbox::new("crashloop");
    let out = sb.path("crashing");
    let mut command = sb.pns(&with_out(&run_args("sim:stadium", "60", "max"), &out));
    command.env("FAILPOINTS", "navigation-start=panic");
    let output = run_to_end(command, Duration::from_secs(120));
    let stderr = String::from_utf8_lossy(&output.stderr);
    assert_eq!(output.status.code(), Some(1), "{stderr}");
    assert!(stderr.contains("navigation failed"), "{stderr}");
    assert!(
        stderr.contains("navigation panicked (status 101)"),
        "{stderr}"
    );

    let s = summary(&out);
    let nav = &s["processes"]["navigation"];
    assert_eq!(nav["final_state"], "failed");
    assert_eq!(nav["restarts"], 5);
    assert_eq!(nav["pids"].as_array().unwrap().len(), 6);
    assert_eq!(
        nav["deaths"],
        serde_json::json!(vec!["panicked (status 101)"; 6]),
        "how each instance ended"
    );
    // Back-off: the time from each death to the next start grows.
    let states = nav["states"].as_array().unwrap();
    let mut waits = Vec::new();
    let mut died = None;
    for span in states {
        let t = span["t_s"].as_f64().unwrap();
        match span["state"].as_str().unwrap() {
            "dead" => died = Some(t),
            "restarted" => waits.push(t - died.take().unwrap()),
            _ => {}
        }
    }
    assert_eq!(waits.len(), 5, "{states:?}");
    assert!(
        waits.windows(2).all(|w| w[1] > w[0]) && waits[4] > 8.0 * waits[0],
        "restart delays {waits:?}"
    );
    // The rest ran to the end of the walk without it.
    for p in ["acquisition", "heading"] {
        assert_eq!(s["processes"][p]["final_state"], "finished", "{p}");
        assert_eq!(s["processes"][p]["restarts"], 0, "{p}");
    }
    assert_eq!(
        s["processes"]["heading"]["samples_in"], s["samples_in"],
        "heading fusion saw every sample"
    );
    sb.assert_clean();
}

#[test]
fn a_killed_acquisition_is_restarted_and_every_sample_is_counted_once() {
    let (_serial, sb, config) = walk_soon("acqkill");
    let recording = sb.path("walk");
    sb.sim(
        &[
            "--scenario",
            "stadium",
            "--duration",
            "30",
            "--config",
            config.to_str().unwrap(),
        ],
        &recording,
    );
    let input = recording.join("input.csv");
    // What the source produces: every data row of the recording.
    let produced = input_lines(&recording)
        .iter()
        .filter(|l| !l.starts_with('#') && !l.starts_with("t_s"))
        .count() as u64;
    assert!(produced > 2900, "{produced} rows");
    let source = format!("replay:{}", input.display());
    let out = sb.path("killed");
    let run = sb.spawn_out(
        &[
            "run",
            "--source",
            &source,
            "--speed",
            "4x",
            "--delivery",
            "lossless",
        ],
        &out,
    );
    let acquisition = service_pid(&sb.prefix, "acquisition", Duration::from_secs(10));
    // 3 s of wall time at 4x: 12 s into the 30 s recording.
    std::thread::sleep(Duration::from_secs(3));
    signal(acquisition, Signal::SIGKILL);
    let (status, stderr) = run.wait(Duration::from_secs(60));
    assert!(status.success(), "{status:?}\n{stderr}");

    let s = summary(&out);
    let acq = &s["processes"]["acquisition"];
    assert_eq!(acq["restarts"], 1, "{acq}");
    assert_eq!(acq["deaths"], serde_json::json!(["killed by SIGKILL"]));
    assert_eq!(acq["final_state"], "finished");
    // The restarted acquisition carries on after the sensor time of its
    // predecessor's last heartbeat, whose count carries over: every row
    // produced is in, once; none was lost in a lossless replay.
    let n = |v: &serde_json::Value| v.as_u64().unwrap();
    assert_eq!(n(&s["samples_in"]), produced, "summary samples_in");
    assert_eq!(n(&acq["samples_in"]), produced, "acquisition samples_in");
    assert_eq!(n(&s["samples_dropped"]), 0, "summary samples_dropped");
    assert_eq!(n(&acq["samples_dropped"]), 0, "acquisition samples_dropped");
    // What the predecessor published after its last heartbeat comes again:
    // heading fusion takes each sample once.
    let heading = &s["processes"]["heading"];
    assert_eq!(n(&heading["samples_in"]), produced, "heading samples_in");
    assert_eq!(n(&heading["samples_dropped"]), 0, "heading samples_dropped");
    sb.assert_clean();
}

#[test]
fn a_stage_thread_that_panics_fails_an_in_process_run_naming_the_stage() {
    let (_serial, sb, config) = walk_soon("panic");
    let config_s = config.to_str().unwrap();
    // In-process: the heading thread panics (the test-only fault point).
    let out = sb.path("inprocess");
    let mut command = sb.pns(&with_out(
        &[
            "run",
            "--in-process",
            "--source",
            "sim:stadium",
            "--duration",
            "10",
            "--speed",
            "max",
            "--config",
            config_s,
        ],
        &out,
    ));
    command.env("FAILPOINTS", "heading-start=panic");
    let output = run_to_end(command, Duration::from_secs(60));
    let stderr = String::from_utf8_lossy(&output.stderr);
    assert_eq!(output.status.code(), Some(1), "{stderr}");
    assert!(stderr.contains("the heading stage panicked"), "{stderr}");
    sb.assert_clean();
}
