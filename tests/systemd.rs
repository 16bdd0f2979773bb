//! `pns run` under systemd, without systemd: a Unix datagram socket of the
//! test stands in for `NOTIFY_SOCKET` (READY, STATUS, WATCHDOG, STOPPING,
//! and the pings stop while a stage is stalled); one folder per run under
//! `--out-root`; log lines into the journal's stream (`JOURNAL_STREAM`).

#![allow(
    clippy::unwrap_used,
    clippy::expect_used,
    clippy::panic,
    clippy::indexing_slicing
)]

mod common;

use common::notify::NotifySocket;
use common::watch::{Background, service_pid, signal};
use common::*;
use nix::sys::signal::Signal;
use pns_ipc::clock::monotonic_ns;
use std::os::unix::fs::MetadataExt as _;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::Duration;

const MS: u64 = 1_000_000;

/// `pns run <args>` in the sandbox's prefix and the test domain, started
/// through `sh` so that `WATCHDOG_PID` is the pid `pns` runs as (`exec`
/// keeps it), as systemd sets it for the unit's main process.
fn spawn_as_unit(sb: &Sandbox, args: &[&str], env: &[(&str, &str)], own_pid: bool) -> Background {
    let stderr = sb.path("stderr-unit.txt");
    let script = if own_pid {
        "export WATCHDOG_PID=$$; exec \"$0\" \"$@\""
    } else {
        "exec \"$0\" \"$@\""
    };
    let mut command = Command::new("sh");
    command
        .args(["-c", script, env!("CARGO_BIN_EXE_pns")])
        .args(args)
        .args(["--prefix", &sb.prefix, "--domain", TEST_DOMAIN])
        .env("RUST_LOG", "warn")
        .env_remove("WATCHDOG_PID")
        .envs(env.iter().copied())
        .stdout(Stdio::null())
        .stderr(std::fs::File::create(&stderr).unwrap());
    Background {
        child: command.spawn().unwrap(),
        stderr,
    }
}

/// A stopped process continued when the test ends, however it ends.
struct Continue(u32);

impl Drop for Continue {
    fn drop(&mut self) {
        let _ = nix::sys::signal::kill(
            nix::unistd::Pid::from_raw(i32::try_from(self.0).unwrap()),
            Signal::SIGCONT,
        );
    }
}

fn lines_between<'a>(seen: &'a [(u64, String)], line: &str, from: u64, to: u64) -> Vec<&'a u64> {
    seen.iter()
        .filter(|(t, l)| l == line && *t >= from && *t < to)
        .map(|(t, _)| t)
        .collect()
}

#[test]
fn systemd_notify_says_ready_status_and_stopping_and_the_watchdog_pings_stop_while_a_stage_is_stalled()
 {
    let sb = Sandbox::new("notify");
    let socket = NotifySocket::bind(&sb);
    let out = sb.path("out");
    let run = spawn_as_unit(
        &sb,
        &with_out(&run_args("sim:stadium", "9", "realtime"), &out),
        &[
            ("NOTIFY_SOCKET", socket.path.to_str().unwrap()),
            // A ping every 100 ms.
            ("WATCHDOG_USEC", "200000"),
        ],
        true,
    );
    let ready_at = socket.wait_for("READY=1", Duration::from_secs(30));

    // The stages do not speak for the unit: the socket is not theirs.
    let heading = service_pid(&sb.prefix, "heading", Duration::from_secs(10));
    let environ = std::fs::read(format!("/proc/{heading}/environ")).unwrap();
    let environ = String::from_utf8_lossy(&environ);
    for var in ["NOTIFY_SOCKET=", "WATCHDOG_USEC=", "WATCHDOG_PID="] {
        assert!(
            !environ.split('\0').any(|v| v.starts_with(var)),
            "heading inherited {var}"
        );
    }

    std::thread::sleep(Duration::from_millis(1500));
    let stopped_at = monotonic_ns();
    let resume = Continue(heading);
    signal(heading, Signal::SIGSTOP);
    std::thread::sleep(Duration::from_millis(2500));
    let continued_at = monotonic_ns();
    drop(resume);
    let (status, stderr) = run.wait(Duration::from_secs(60));
    let seen = socket.stop();
    assert!(status.success(), "{status:?}\n{stderr}");
    let show = || {
        seen.iter()
            .map(|(t, l)| {
                format!(
                    "{:+} ms from SIGSTOP: {l}",
                    (*t as i64 - stopped_at as i64) / MS as i64
                )
            })
            .collect::<Vec<_>>()
            .join("\n")
    };

    // Pings while everything is healthy: the 1.5 s between READY and the
    // stop hold 15 at 100 ms; a loaded machine may delay a few ticks.
    let before = lines_between(&seen, "WATCHDOG=1", ready_at, stopped_at);
    assert!(
        before.len() >= 5,
        "{} pings before the stop:\n{}",
        before.len(),
        show()
    );
    // Heading is stalled 3 sensor periods (30 ms) after its last beat: no
    // ping from then until it runs again.
    let during = lines_between(&seen, "WATCHDOG=1", stopped_at + 200 * MS, continued_at);
    assert!(
        during.is_empty(),
        "pings while heading was stopped:\n{}",
        show()
    );
    // And they come back once it does.
    let after = lines_between(&seen, "WATCHDOG=1", continued_at, u64::MAX);
    assert!(!after.is_empty(), "no ping after SIGCONT:\n{}", show());

    let statuses: Vec<&str> = seen
        .iter()
        .filter_map(|(_, l)| l.strip_prefix("STATUS="))
        .collect();
    assert!(
        statuses.first().is_some_and(|s| s.starts_with("starting")),
        "{statuses:?}"
    );
    assert!(
        statuses.iter().any(|s| s.starts_with("running: ")
            && s.contains(" steps, ")
            && s.ends_with(" m, all ok")),
        "{statuses:?}"
    );
    assert!(
        statuses.iter().any(|s| s.contains("heading stalled")),
        "{statuses:?}"
    );
    assert!(
        statuses.last().is_some_and(|s| s.starts_with("stopping: ")),
        "{statuses:?}"
    );
    // A modest rate: at most one STATUS a second, but for a new phase.
    assert!(
        statuses.len() < 20,
        "{} STATUS lines:\n{}",
        statuses.len(),
        show()
    );
    let at = |line: &str| seen.iter().position(|(_, l)| l == line);
    let (ready, stopping) = (at("READY=1"), at("STOPPING=1"));
    assert!(
        ready.is_some() && stopping.is_some() && ready < stopping,
        "{}",
        show()
    );
    assert_eq!(seen.iter().filter(|(_, l)| l == "READY=1").count(), 1);
    assert_eq!(seen.iter().filter(|(_, l)| l == "STOPPING=1").count(), 1);
    assert!(out.join("track.csv").is_file());
    sb.assert_clean();
}

#[test]
fn systemd_the_watchdog_is_not_pinged_when_watchdog_pid_names_another_process() {
    let sb = Sandbox::new("notifypid");
    let socket = NotifySocket::bind(&sb);
    // WATCHDOG_PID names another process: the watchdog is not ours to ping
    // (a ping every 10 ms otherwise), but READY, STATUS and STOPPING are.
    let run = spawn_as_unit(
        &sb,
        &with_out(&run_args("sim:stadium", "3", "max"), &sb.path("other")),
        &[
            ("NOTIFY_SOCKET", socket.path.to_str().unwrap()),
            ("WATCHDOG_USEC", "20000"),
            ("WATCHDOG_PID", "1"),
        ],
        false,
    );
    let (status, stderr) = run.wait(Duration::from_secs(60));
    assert!(status.success(), "{status:?}\n{stderr}");
    let seen = socket.stop();
    let lines: Vec<&str> = seen.iter().map(|(_, l)| l.as_str()).collect();
    assert!(lines.contains(&"READY=1"), "{lines:?}");
    assert!(lines.contains(&"STOPPING=1"), "{lines:?}");
    assert!(lines.iter().any(|l| l.starts_with("STATUS=")), "{lines:?}");
    assert!(!lines.contains(&"WATCHDOG=1"), "{lines:?}");
    sb.assert_clean();
}

/// The entries of `root`, sorted.
fn entries(root: &Path) -> Vec<String> {
    let mut names: Vec<String> = std::fs::read_dir(root)
        .unwrap()
        .map(|e| e.unwrap().file_name().into_string().unwrap())
        .collect();
    names.sort();
    names
}

/// A run's folder name: `YYYYMMDDTHHMMSSZ`, or with `-N` (N ≥ 2).
fn is_run_name(name: &str) -> bool {
    let (stamp, n) = name.split_once('-').unwrap_or((name, "2"));
    let b = stamp.as_bytes();
    b.len() == 16
        && b[..8].iter().all(u8::is_ascii_digit)
        && b[8] == b'T'
        && b[9..15].iter().all(u8::is_ascii_digit)
        && b[15] == b'Z'
        && n.parse::<u32>().is_ok_and(|n| n >= 2)
}

#[test]
fn systemd_out_root_gives_each_run_a_folder_keeps_the_newest_and_leaves_the_rest_alone() {
    let sb = Sandbox::new("outroot");
    let root = sb.path("runs");
    // What was there before: a folder of the user's, one named like a run
    // but not PNS's (no marker), and an old run of PNS's.
    for dir in ["my-walk", "20200101T000000Z", "20200101T000001Z"] {
        std::fs::create_dir_all(root.join(dir)).unwrap();
    }
    std::fs::write(root.join("my-walk/track.csv"), "mine\n").unwrap();
    std::fs::write(root.join("20200101T000000Z/notes.txt"), "mine\n").unwrap();
    std::fs::write(root.join("20200101T000001Z/.pns-run"), "").unwrap();
    let config = sb.path("keep.toml");
    std::fs::write(&config, "[output]\nkeep_runs = 2\n").unwrap();
    let run = || {
        let args = [
            &run_args("sim:stadium", "2", "max")[..],
            &["--config", arg(&config), "--out-root", arg(&root)],
        ]
        .concat();
        let before = entries(&root);
        let out = sb.run(&args, Duration::from_secs(60));
        assert_success(&out);
        let new: Vec<String> = entries(&root)
            .into_iter()
            .filter(|e| !before.contains(e) && e != "last")
            .collect();
        assert_eq!(new.len(), 1, "{new:?}");
        root.join(&new[0])
    };

    let first = run();
    let second = run();
    assert_ne!(first, second);
    for dir in [&first, &second] {
        assert_eq!(dir.parent(), Some(root.as_path()));
        let name = dir.file_name().unwrap().to_str().unwrap();
        assert!(is_run_name(name), "{name}");
        assert!(dir.join("track.csv").is_file() && dir.join("summary.json").is_file());
        assert!(dir.join(".pns-run").is_file());
    }
    assert!(
        second.file_name() > first.file_name(),
        "{first:?} {second:?}"
    );
    // keep_runs = 2: the old run of PNS's went, the two new ones stay; the
    // folders PNS did not create are untouched.
    let mut expected = vec![
        "20200101T000000Z".to_owned(),
        first.file_name().unwrap().to_str().unwrap().to_owned(),
        second.file_name().unwrap().to_str().unwrap().to_owned(),
        "last".to_owned(),
        "my-walk".to_owned(),
    ];
    expected.sort();
    assert_eq!(entries(&root), expected);
    assert_eq!(
        std::fs::read_to_string(root.join("my-walk/track.csv")).unwrap(),
        "mine\n"
    );
    assert_eq!(
        std::fs::read_to_string(root.join("20200101T000000Z/notes.txt")).unwrap(),
        "mine\n"
    );
    // `last` is a relative link to the newest.
    let link = std::fs::read_link(root.join("last")).unwrap();
    assert_eq!(link, PathBuf::from(second.file_name().unwrap()));
    assert_eq!(
        std::fs::read(root.join("last/summary.json")).unwrap(),
        std::fs::read(second.join("summary.json")).unwrap()
    );

    // A third: the first goes, last moves on.
    let third = run();
    assert!(!first.exists() && second.is_dir() && third.is_dir());
    assert_eq!(
        std::fs::read_link(root.join("last")).unwrap(),
        PathBuf::from(third.file_name().unwrap())
    );

    // --out and --out-root together are a usage error.
    let elsewhere = sb.path("x");
    let both = [
        &run_args("sim:stadium", "1", "max")[..],
        &["--out-root", arg(&root), "--out", arg(&elsewhere)],
    ]
    .concat();
    let out = sb.run(&both, Duration::from_secs(30));
    assert_eq!(out.status.code(), Some(2), "{}", stderr(&out));
    assert!(stderr(&out).contains("--out-root"), "{}", stderr(&out));
    sb.assert_clean();
}

#[test]
fn systemd_into_the_journal_a_log_line_has_its_priority_and_no_time_stamp_of_its_own() {
    let sb = Sandbox::new("journal");
    let run = |name: &str, journal: bool| {
        let log = sb.path(&format!("{name}.log"));
        let file = std::fs::File::create(&log).unwrap();
        let meta = file.metadata().unwrap();
        // The journal's stream is the file stderr goes to; a stream of
        // another file (inherited from a parent) does not count.
        let stream = if journal {
            format!("{}:{}", meta.dev(), meta.ino())
        } else {
            format!("{}:{}", meta.dev(), meta.ino() + 1)
        };
        let mut command = sb.pns(&with_out(
            &run_args("sim:stadium", "1", "max"),
            &sb.path(name),
        ));
        command
            .env("RUST_LOG", "info")
            .env("JOURNAL_STREAM", stream)
            .stdout(Stdio::null())
            .stderr(file);
        let status = command.status().unwrap();
        assert!(status.success(), "{status:?}");
        std::fs::read_to_string(&log).unwrap()
    };
    let journal = run("journal", true);
    let logged: Vec<&str> = journal.lines().filter(|l| l.starts_with('<')).collect();
    assert!(
        logged
            .iter()
            .any(|l| l.starts_with("<6>") && l.contains("started")),
        "{journal}"
    );
    for line in &logged {
        // `<6> INFO started ...`: no time stamp (`2026-12-21T15:30:00Z`), no colours.
        assert!(!line.contains('\u{1b}'), "{line}");
        let rest = line.get(3..).unwrap().trim_start();
        assert!(
            ["ERROR", "WARN", "INFO", "DEBUG", "TRACE"]
                .iter()
                .any(|level| rest.starts_with(level)),
            "{line}"
        );
        assert!(
            !rest
                .get(..4)
                .unwrap_or("")
                .chars()
                .all(|c| c.is_ascii_digit()),
            "{line}"
        );
    }
    let terminal = run("plain", false);
    let stamped: Vec<&str> = terminal.lines().filter(|l| l.contains("started")).collect();
    assert!(!stamped.is_empty(), "{terminal}");
    for line in stamped {
        assert!(
            line.get(..4)
                .is_some_and(|y| y.chars().all(|c| c.is_ascii_digit())),
            "{line}"
        );
    }
    sb.assert_clean();
}
