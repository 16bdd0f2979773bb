//! The team's processes in the fleet tests: process groups the tests start
//! and kill (units, command posts, routers), the command post's GeoJSON as
//! the observable, and the reference walk a bridged walk must equal.

use super::{Sandbox, TEST_DOMAIN, arg, summary};
use nix::sys::signal::{Signal, killpg};
use nix::unistd::Pid;
use std::collections::BTreeMap;
use std::os::unix::process::CommandExt as _;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

/// A free TCP port on localhost (bound, then let go).
pub fn free_port() -> u16 {
    std::net::TcpListener::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port()
}

/// A process group the test started (a unit: its supervisor and children;
/// or a command post), killed when dropped.
pub struct Group {
    /// The group's leader.
    pub child: Child,
    /// Its name in messages.
    pub name: String,
    /// Where its stderr goes.
    pub stderr: PathBuf,
}

impl Group {
    pub fn spawn(mut command: Command, name: &str, sb: &Sandbox) -> Self {
        let stderr = sb.path(&format!("{name}-{}.err", std::process::id()));
        command
            .process_group(0)
            .stdin(Stdio::null())
            .stderr(std::fs::File::create(&stderr).unwrap());
        Self {
            child: command.spawn().unwrap(),
            name: name.to_owned(),
            stderr,
        }
    }

    pub fn signal(&self, signal: Signal) {
        let pgid = Pid::from_raw(i32::try_from(self.child.id()).unwrap());
        let _ = killpg(pgid, signal);
    }

    pub fn stderr(&self) -> String {
        std::fs::read_to_string(&self.stderr).unwrap_or_default()
    }

    /// SIGTERM to its leader (a unit's supervisor stops its children), and
    /// its exit within `timeout`.
    pub fn stop(mut self, timeout: Duration) -> std::process::ExitStatus {
        let pid = Pid::from_raw(i32::try_from(self.child.id()).unwrap());
        let _ = nix::sys::signal::kill(pid, Signal::SIGTERM);
        let start = Instant::now();
        loop {
            if let Some(status) = self.child.try_wait().unwrap() {
                // Its group too (the children end with their supervisor).
                std::thread::sleep(Duration::from_millis(200));
                self.signal(Signal::SIGKILL);
                return status;
            }
            assert!(
                start.elapsed() < timeout,
                "{} did not stop within {timeout:?}:\n{}",
                self.name,
                self.stderr()
            );
            std::thread::sleep(Duration::from_millis(20));
        }
    }
}

impl Drop for Group {
    fn drop(&mut self) {
        self.signal(Signal::SIGCONT);
        self.signal(Signal::SIGKILL);
        let _ = self.child.wait();
    }
}

/// A configuration for the team's processes: no multicast scouting, and
/// `nav` once a minute (a restarted command post then has positions only
/// through the queryables).
pub fn team_config(sb: &Sandbox) -> PathBuf {
    let path = sb.path("team.toml");
    std::fs::write(
        &path,
        "[bridge]\nnav_rate_hz = 0.0166\nhealth_rate_hz = 2.0\n\n\
         [bridge.link]\nmulticast_scouting = false\n\n\
         [fleet.link]\nmulticast_scouting = false\n",
    )
    .unwrap();
    path
}

pub fn endpoint(port: u16) -> String {
    format!("tcp/127.0.0.1:{port}")
}

/// `pns fleet` with `extra` (its endpoints, `--json`), its GeoJSON at
/// `geojson`, its stdout in `<name>.out`.
pub fn command_post(
    sb: &Sandbox,
    config: &Path,
    extra: &[&str],
    geojson: &Path,
    name: &str,
) -> Group {
    let mut c = Command::new(env!("CARGO_BIN_EXE_pns"));
    c.args(["fleet", "--config", arg(config)])
        .args(extra)
        .args([
            "--lost-after",
            "2",
            "--duration",
            "300",
            "--geojson",
            arg(geojson),
        ])
        .env("RUST_LOG", "warn")
        .stdout(std::fs::File::create(sb.path(&format!("{name}.out"))).unwrap());
    Group::spawn(c, name, sb)
}

/// Each unit of the GeoJSON with its presence.
pub fn presences(geojson: &Path) -> BTreeMap<String, String> {
    let Ok(text) = std::fs::read_to_string(geojson) else {
        return BTreeMap::new();
    };
    let Ok(value) = serde_json::from_str::<serde_json::Value>(&text) else {
        return BTreeMap::new();
    };
    value["features"]
        .as_array()
        .into_iter()
        .flatten()
        .filter_map(|f| {
            let p = &f["properties"];
            Some((
                p["unit"].as_str()?.to_owned(),
                p["presence"].as_str()?.to_owned(),
            ))
        })
        .collect()
}

/// Waits until `check` holds for the presences, at most `timeout`.
pub fn wait_until(
    geojson: &Path,
    what: &str,
    timeout: Duration,
    check: impl Fn(&BTreeMap<String, String>) -> bool,
) -> Duration {
    let start = Instant::now();
    loop {
        let now = presences(geojson);
        if check(&now) {
            return start.elapsed();
        }
        assert!(
            start.elapsed() < timeout,
            "{what}: not within {timeout:?}; the command post shows {now:?}"
        );
        std::thread::sleep(Duration::from_millis(100));
    }
}

pub fn is(presences: &BTreeMap<String, String>, unit: &str, presence: &str) -> bool {
    presences.get(unit).is_some_and(|p| p == presence)
}

/// Whether a walk has a bridge, and where it connects.
#[derive(Clone, Copy)]
pub enum Bridge {
    No,
    /// To the command post's port.
    To(u16),
    /// As the configuration's `[bridge.link]` says.
    AsConfigured,
}

/// The same walk each time, `pns run --speed 8x --delivery lossless`.
pub fn walk(sb: &Sandbox, config: &Path, name: &str, bridge: Bridge) -> Group {
    let mut c = Command::new(env!("CARGO_BIN_EXE_pns"));
    c.args([
        "run",
        "--source",
        "sim:urban",
        "--seed",
        "5",
        "--duration",
        "200",
    ])
    .args([
        "--speed",
        "8x",
        "--delivery",
        "lossless",
        "--config",
        arg(config),
    ])
    .args([
        "--prefix",
        &format!("{}{name}/", sb.prefix),
        "--domain",
        TEST_DOMAIN,
    ])
    .arg("--out")
    .arg(sb.path(name))
    .env("RUST_LOG", "warn")
    .stdout(Stdio::null());
    match bridge {
        Bridge::No => {}
        Bridge::To(port) => {
            c.args(["--unit-id", name, "--bridge", "--connect", &endpoint(port)]);
        }
        Bridge::AsConfigured => {
            c.args(["--unit-id", name, "--bridge"]);
        }
    }
    Group::spawn(c, name, sb)
}

pub fn finish(group: Group, timeout: Duration) {
    let name = group.name.clone();
    let stderr = group.stderr.clone();
    let mut group = group;
    let start = Instant::now();
    loop {
        if let Some(status) = group.child.try_wait().unwrap() {
            let stderr = std::fs::read_to_string(&stderr).unwrap_or_default();
            assert!(status.success(), "{name}: {status}\n{stderr}");
            return;
        }
        assert!(
            start.elapsed() < timeout,
            "{name} did not finish within {timeout:?}"
        );
        std::thread::sleep(Duration::from_millis(50));
    }
}

/// The walks `bridged` of [`walk`] have the track of the walk `reference`
/// (run at the same time) byte for byte, dropped nothing, had its
/// latencies (a link that held the pipeline up would add seconds: at most
/// twice the reference's p99 and 5 ms), and their bridges finished without
/// a restart.
pub fn assert_untouched_by_the_link(sb: &Sandbox, bridged: &[&str]) {
    let track = |name: &str| std::fs::read_to_string(sb.path(name).join("track.csv")).unwrap();
    let reference = track("reference");
    assert!(reference.lines().count() > 100, "a short walk");
    let p99 = |summary: &serde_json::Value, stage: &str| {
        summary["latency"][stage]["p99_us"].as_f64().unwrap()
    };
    let unbridged = summary(&sb.path("reference"));
    for name in bridged {
        let summary = summary(&sb.path(name));
        for stage in ["heading", "navigation"] {
            let (ours, theirs) = (p99(&summary, stage), p99(&unbridged, stage));
            eprintln!("{name}: {stage} p99 {ours:.0} µs, without a bridge {theirs:.0} µs");
            assert!(
                ours <= 2.0 * theirs + 5000.0,
                "{name}: {stage} p99 {ours} µs against {theirs} µs without a bridge"
            );
        }
        assert_eq!(summary["samples_dropped"], 0, "{name}: {summary}");
        let bridge = &summary["processes"]["bridge"];
        assert_eq!(bridge["final_state"], "finished", "{name}: {bridge}");
        assert_eq!(bridge["restarts"], 0, "{name}: {bridge}");
        let t = track(name);
        assert!(
            t == reference,
            "{name}: the track differs from the walk without a bridge from line {}",
            super::golden::first_difference(&t, &reference)
        );
    }
}
