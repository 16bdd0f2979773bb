//! A team on one machine: three units (`pns run --bridge`, each its own
//! system under its own service prefix, unit ids alpha, bravo, charlie) and
//! a command post (`pns fleet`) over Zenoh on localhost, the units
//! connecting to the command post's listener, multicast scouting off (so
//! nothing else on the machine joins). The command post's live GeoJSON is
//! what the test reads.
//!
//! - every unit arrives, with a position;
//! - a unit stopped (SIGSTOP: silent, its link still up) is lost within
//!   `lost_after`, and live again when it goes on;
//! - a unit killed is offline (its liveliness token gone), and live again
//!   when it is started anew;
//! - a command post restarted in the middle has every unit's position
//!   within seconds, though the bridges send `nav` only once a minute here:
//!   from the queryables, not from the next report;
//! - a link that is down for the whole of a walk (nothing listens where the
//!   bridge connects), and one that goes away for 10 s in the middle, leave
//!   the unit's track byte for byte that of the same walk without a bridge,
//!   and nothing dropped.

#![allow(
    clippy::unwrap_used,
    clippy::expect_used,
    clippy::panic,
    clippy::indexing_slicing
)]

mod common;

use common::*;
use nix::sys::signal::{Signal, killpg};
use nix::unistd::Pid;
use std::collections::BTreeMap;
use std::os::unix::process::CommandExt as _;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

/// A free TCP port on localhost (bound, then let go).
fn free_port() -> u16 {
    std::net::TcpListener::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port()
}

/// A process group the test started (a unit: its supervisor and children;
/// or a command post), killed when dropped.
struct Group {
    child: Child,
    name: String,
    stderr: PathBuf,
}

impl Group {
    fn spawn(mut command: Command, name: &str, sb: &Sandbox) -> Self {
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

    fn signal(&self, signal: Signal) {
        let pgid = Pid::from_raw(i32::try_from(self.child.id()).unwrap());
        let _ = killpg(pgid, signal);
    }

    fn stderr(&self) -> String {
        std::fs::read_to_string(&self.stderr).unwrap_or_default()
    }

    /// SIGTERM to its leader (a unit's supervisor stops its children), and
    /// its exit within `timeout`.
    fn stop(mut self, timeout: Duration) -> std::process::ExitStatus {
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
fn team_config(sb: &Sandbox) -> PathBuf {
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

fn endpoint(port: u16) -> String {
    format!("tcp/127.0.0.1:{port}")
}

/// `pns fleet` with `extra` (its endpoints, `--json`), its GeoJSON at
/// `geojson`, its stdout in `<name>.out`.
fn command_post(sb: &Sandbox, config: &Path, extra: &[&str], geojson: &Path, name: &str) -> Group {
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

/// Unit `id`: `pns run --bridge` at 4x real time, under its own prefix.
fn unit(sb: &Sandbox, config: &Path, id: &str, seed: &str, port: u16) -> Group {
    let mut c = Command::new(env!("CARGO_BIN_EXE_pns"));
    c.args(["run", "--source", "sim:stadium", "--seed", seed])
        .args([
            "--speed",
            "4x",
            "--duration",
            "1200",
            "--config",
            arg(config),
        ])
        .args([
            "--prefix",
            &format!("{}{id}/", sb.prefix),
            "--domain",
            TEST_DOMAIN,
        ])
        .args(["--unit-id", id, "--bridge", "--connect", &endpoint(port)])
        .arg("--out")
        .arg(sb.path(id))
        .env("RUST_LOG", "warn")
        .stdout(Stdio::null());
    Group::spawn(c, id, sb)
}

/// Each unit of the GeoJSON with its presence.
fn presences(geojson: &Path) -> BTreeMap<String, String> {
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
fn wait_until(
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

/// The pid of the supervised bridge of the system under `prefix`.
fn bridge_pid(prefix: &str) -> Option<u32> {
    std::fs::read_dir("/proc").ok()?.flatten().find_map(|e| {
        let pid: u32 = e.file_name().to_str()?.parse().ok()?;
        let cmdline = std::fs::read(e.path().join("cmdline")).ok()?;
        let args: Vec<&[u8]> = cmdline.split(|b| *b == 0).collect();
        let has = |word: &str| args.iter().any(|a| *a == word.as_bytes());
        (has("bridge") && has("--supervised") && has(prefix)).then_some(pid)
    })
}

fn is(presences: &BTreeMap<String, String>, unit: &str, presence: &str) -> bool {
    presences.get(unit).is_some_and(|p| p == presence)
}

const UNITS: [&str; 3] = ["alpha", "bravo", "charlie"];

#[test]
fn fleet_three_units_reach_the_command_post_lost_offline_and_back() {
    let sb = Sandbox::new("fleet");
    let config = team_config(&sb);
    let port = free_port();
    let geojson = sb.path("units.geojson");
    let post = command_post(
        &sb,
        &config,
        &["--listen", &endpoint(port), "--json"],
        &geojson,
        "post1",
    );
    // charlie sends the messages' own bytes, the others JSON.
    let raw = sb.path("team-raw.toml");
    let text = std::fs::read_to_string(&config).unwrap();
    std::fs::write(
        &raw,
        text.replace("[bridge]\n", "[bridge]\nencoding = \"raw\"\n"),
    )
    .unwrap();
    let config_of = |id: &str| {
        if id == "charlie" {
            raw.clone()
        } else {
            config.clone()
        }
    };
    let mut units: BTreeMap<&str, Group> = UNITS
        .iter()
        .zip(["1", "2", "3"])
        .map(|(id, seed)| (*id, unit(&sb, &config_of(id), id, seed, port)))
        .collect();
    let all_live = |p: &BTreeMap<String, String>| UNITS.iter().all(|u| is(p, u, "live"));
    let took = wait_until(
        &geojson,
        "three units live",
        Duration::from_secs(40),
        all_live,
    );
    eprintln!("three units live after {took:?}");
    // --json: a line per report, with its unit, whatever the encoding.
    let lines = std::fs::read_to_string(sb.path("post1.out")).unwrap();
    for id in UNITS {
        let reports: Vec<serde_json::Value> = lines
            .lines()
            .filter_map(|l| serde_json::from_str::<serde_json::Value>(l).ok())
            .filter(|v| v["unit"] == id)
            .collect();
        assert!(
            reports
                .iter()
                .any(|r| r["topic"] == "nav" && r["report"]["lat_deg"].is_f64()),
            "no nav report of {id} with a position:\n{lines}"
        );
        assert!(
            reports.iter().any(|r| r["topic"] == "health"),
            "no health of {id}"
        );
    }

    // The bridge killed: the supervisor restarts it, the unit comes back.
    let bridge = bridge_pid(&format!("{}alpha/", sb.prefix)).expect("alpha's bridge");
    nix::sys::signal::kill(
        Pid::from_raw(i32::try_from(bridge).unwrap()),
        Signal::SIGKILL,
    )
    .unwrap();
    wait_until(
        &geojson,
        "alpha's bridge back",
        Duration::from_secs(15),
        |_| bridge_pid(&format!("{}alpha/", sb.prefix)).is_some_and(|pid| pid != bridge),
    );
    wait_until(&geojson, "alpha back", Duration::from_secs(10), |p| {
        is(p, "alpha", "live")
    });

    // Stopped: silent, its link up; lost within lost_after (2 s).
    units["bravo"].signal(Signal::SIGSTOP);
    let took = wait_until(&geojson, "bravo lost", Duration::from_secs(6), |p| {
        is(p, "bravo", "lost") && is(p, "alpha", "live")
    });
    eprintln!("bravo lost {took:?} after SIGSTOP");
    units["bravo"].signal(Signal::SIGCONT);
    wait_until(&geojson, "bravo back", Duration::from_secs(10), |p| {
        is(p, "bravo", "live")
    });

    // Killed: its token goes with its session; started anew: back.
    drop(units.remove("charlie"));
    let took = wait_until(&geojson, "charlie offline", Duration::from_secs(20), |p| {
        is(p, "charlie", "offline")
    });
    eprintln!("charlie offline {took:?} after SIGKILL");
    units.insert(
        "charlie",
        unit(&sb, &config_of("charlie"), "charlie", "3", port),
    );
    wait_until(&geojson, "charlie back", Duration::from_secs(30), |p| {
        is(p, "charlie", "live")
    });

    // A new command post: every position within seconds, though nav comes
    // once a minute: from the queryables.
    post.stop(Duration::from_secs(10));
    let _ = std::fs::remove_file(&geojson);
    let post = command_post(
        &sb,
        &config,
        &["--listen", &endpoint(port)],
        &geojson,
        "post2",
    );
    let took = wait_until(
        &geojson,
        "the new post's units",
        Duration::from_secs(15),
        all_live,
    );
    eprintln!("a restarted command post had the three positions after {took:?}");
    assert!(took < Duration::from_secs(15));

    for (id, u) in std::mem::take(&mut units) {
        let stderr = u.stderr();
        let status = u.stop(Duration::from_secs(20));
        // A run stopped by a termination request exits 1 (the contract).
        assert_eq!(status.code(), Some(1), "{id}: {stderr}");
        let summary = summary(&sb.path(id));
        let restarts = if id == "alpha" { 1 } else { 0 };
        assert_eq!(summary["processes"]["bridge"]["restarts"], restarts, "{id}");
        assert_eq!(
            summary["processes"]["bridge"]["final_state"], "finished",
            "{id}: {summary}"
        );
    }
    let status = post.stop(Duration::from_secs(10));
    assert!(status.success());
    let table = std::fs::read_to_string(sb.path("post2.out")).unwrap();
    let last = table.rsplit("UNIT").next().unwrap();
    for id in UNITS {
        assert!(last.contains(id), "{id} not in the last table:\n{last}");
    }
    sb.assert_clean();
}

/// Whether a walk has a bridge, and where it connects.
#[derive(Clone, Copy)]
enum Bridge {
    No,
    /// To the command post's port.
    To(u16),
    /// As the configuration's `[bridge.link]` says.
    AsConfigured,
}

/// The same walk each time, `pns run --speed 8x --delivery lossless`.
fn walk(sb: &Sandbox, config: &Path, name: &str, bridge: Bridge) -> Group {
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

fn finish(group: Group, timeout: Duration) {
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

#[test]
fn fleet_a_link_that_is_down_leaves_the_units_track_and_counts_untouched() {
    let sb = Sandbox::new("fleetlink");
    let config = team_config(&sb);
    // Nothing listens at `down` for the whole walk; the command post at
    // `flaky` goes away for 10 s in the middle.
    let (down, flaky) = (free_port(), free_port());
    let geojson = sb.path("units.geojson");
    let post = command_post(
        &sb,
        &config,
        &["--listen", &endpoint(flaky)],
        &geojson,
        "post",
    );
    let reference = walk(&sb, &config, "reference", Bridge::No);
    let never = walk(&sb, &config, "never", Bridge::To(down));
    let dropped = walk(&sb, &config, "dropped", Bridge::To(flaky));
    wait_until(
        &geojson,
        "the unit on the post",
        Duration::from_secs(20),
        |p| is(p, "dropped", "live"),
    );
    post.stop(Duration::from_secs(10));
    std::thread::sleep(Duration::from_secs(10));
    let _ = std::fs::remove_file(&geojson);
    let post = command_post(
        &sb,
        &config,
        &["--listen", &endpoint(flaky)],
        &geojson,
        "post-again",
    );
    wait_until(
        &geojson,
        "the unit back on the post",
        Duration::from_secs(15),
        |p| is(p, "dropped", "live"),
    );
    for run in [reference, never, dropped] {
        finish(run, Duration::from_secs(60));
    }
    post.stop(Duration::from_secs(10));
    assert_untouched_by_the_link(&sb, &["never", "dropped"]);
    sb.assert_clean();
}

/// The walks `bridged` of [`walk`] have the track of the walk `reference`
/// byte for byte, dropped nothing, and their bridges finished without a
/// restart.
fn assert_untouched_by_the_link(sb: &Sandbox, bridged: &[&str]) {
    let track = |name: &str| std::fs::read_to_string(sb.path(name).join("track.csv")).unwrap();
    let reference = track("reference");
    assert!(reference.lines().count() > 100, "a short walk");
    for name in bridged {
        let summary = summary(&sb.path(name));
        assert_eq!(summary["samples_dropped"], 0, "{name}: {summary}");
        let bridge = &summary["processes"]["bridge"];
        assert_eq!(bridge["final_state"], "finished", "{name}: {bridge}");
        assert_eq!(bridge["restarts"], 0, "{name}: {bridge}");
        let t = track(name);
        assert!(
            t == reference,
            "{name}: the track differs from the walk without a bridge from line {}",
            common::golden::first_difference(&t, &reference)
        );
    }
}

/// A certificate and its key, as PEM files in the sandbox.
struct Pem {
    cert: PathBuf,
    key: PathBuf,
}

/// Certificates the test makes itself (rcgen): the team's CA, the command
/// post's (its name `localhost`, where the units connect), a unit's, and a
/// unit's signed by another CA.
struct TeamPki {
    ca: PathBuf,
    post: Pem,
    unit: Pem,
    stranger: Pem,
}

fn make_pki(sb: &Sandbox) -> TeamPki {
    use rcgen::{BasicConstraints, CertificateParams, CertifiedIssuer, IsCa, KeyPair};
    let ca = |name: &str| {
        let mut params = CertificateParams::new(Vec::<String>::new()).unwrap();
        params.is_ca = IsCa::Ca(BasicConstraints::Unconstrained);
        params
            .distinguished_name
            .push(rcgen::DnType::CommonName, name);
        CertifiedIssuer::self_signed(params, KeyPair::generate().unwrap()).unwrap()
    };
    let team = ca("pns team CA");
    let other = ca("another CA");
    let write = |name: &str, text: &str| {
        let path = sb.path(name);
        std::fs::write(&path, text).unwrap();
        path
    };
    let signed = |name: &str, by: &CertifiedIssuer<'_, KeyPair>| {
        let key = KeyPair::generate().unwrap();
        let cert = CertificateParams::new(vec!["localhost".to_owned()])
            .unwrap()
            .signed_by(&key, by)
            .unwrap();
        Pem {
            cert: write(&format!("{name}.pem"), &cert.pem()),
            key: write(&format!("{name}-key.pem"), &key.serialize_pem()),
        }
    };
    TeamPki {
        ca: write("team-ca.pem", &team.pem()),
        post: signed("post", &team),
        unit: signed("unit", &team),
        stranger: signed("stranger", &other),
    }
}

/// A configuration whose `[<table>.link]` speaks TLS with `own`, mutual or
/// not.
fn tls_config(
    sb: &Sandbox,
    name: &str,
    table: &str,
    (ca, own): (&Path, &Pem),
    mutual: bool,
) -> PathBuf {
    let path = sb.path(&format!("{name}.toml"));
    std::fs::write(
        &path,
        format!(
            "[bridge]\nhealth_rate_hz = 2.0\n\n[{table}.link]\nmulticast_scouting = false\n\
             tls_root_ca_certificate = \"{}\"\ntls_certificate = \"{}\"\n\
             tls_private_key = \"{}\"\ntls_mutual = {mutual}\n",
            ca.display(),
            own.cert.display(),
            own.key.display()
        ),
    )
    .unwrap();
    path
}

#[test]
fn fleet_mutual_tls_lets_the_teams_units_in_and_keeps_a_stranger_out() {
    let sb = Sandbox::new("fleettls");
    let pki = make_pki(&sb);
    let port = free_port();
    let geojson = sb.path("units.geojson");
    let post_config = tls_config(&sb, "post", "fleet", (&pki.ca, &pki.post), true);
    let listen = format!("tls/localhost:{port}");
    let post = command_post(&sb, &post_config, &["--listen", &listen], &geojson, "post");
    let connect = listen.clone();
    let start_unit = |id: &str, own: &Pem| {
        let config = tls_config(&sb, id, "bridge", (&pki.ca, own), true);
        let mut c = Command::new(env!("CARGO_BIN_EXE_pns"));
        c.args([
            "run",
            "--source",
            "sim:stadium",
            "--speed",
            "4x",
            "--duration",
            "600",
        ])
        .args(["--config", arg(&config)])
        .args([
            "--prefix",
            &format!("{}{id}/", sb.prefix),
            "--domain",
            TEST_DOMAIN,
        ])
        .args(["--unit-id", id, "--bridge", "--connect", &connect])
        .arg("--out")
        .arg(sb.path(id))
        .env("RUST_LOG", "warn")
        .stdout(Stdio::null());
        Group::spawn(c, id, &sb)
    };
    let member = start_unit("alpha", &pki.unit);
    let stranger = start_unit("stranger", &pki.stranger);
    wait_until(
        &geojson,
        "the team's unit over TLS",
        Duration::from_secs(30),
        |p| is(p, "alpha", "live"),
    );
    // The stranger has had as long as the member, and some more.
    std::thread::sleep(Duration::from_secs(5));
    let now = presences(&geojson);
    assert!(
        !now.contains_key("stranger"),
        "a unit the team's CA did not sign got in: {now:?}"
    );
    // The control: a command post that does not ask for the units'
    // certificates lets the stranger in (it trusts the post's CA), so it
    // was mutual TLS that kept it out.
    post.stop(Duration::from_secs(10));
    let _ = std::fs::remove_file(&geojson);
    let open_config = tls_config(&sb, "post-open", "fleet", (&pki.ca, &pki.post), false);
    let post = command_post(
        &sb,
        &open_config,
        &["--listen", &listen],
        &geojson,
        "post-open",
    );
    wait_until(
        &geojson,
        "the stranger without mutual TLS",
        Duration::from_secs(30),
        |p| is(p, "stranger", "live") && is(p, "alpha", "live"),
    );
    for u in [member, stranger] {
        u.stop(Duration::from_secs(20));
    }
    post.stop(Duration::from_secs(10));
    sb.assert_clean();
}

/// `zenohd` on the PATH, or why the router test is skipped.
fn zenohd() -> Result<(), String> {
    if on_path("zenohd") {
        Ok(())
    } else {
        Err(
            "no zenohd on PATH (cargo install zenohd --locked, the router of Zenoh 1.10)"
                .to_owned(),
        )
    }
}

/// `zenohd` listening on `port` alone (no scouting, no plugins).
fn router(sb: &Sandbox, port: u16, name: &str) -> Group {
    let mut c = Command::new("zenohd");
    c.args(["--listen", &endpoint(port), "--no-multicast-scouting"])
        .env("RUST_LOG", "warn")
        .stdout(Stdio::null());
    Group::spawn(c, name, sb)
}

#[test]
fn fleet_through_a_zenohd_router_that_stops_for_10_s() {
    if let Err(why) = zenohd() {
        eprintln!("skipped: {why}");
        return;
    }
    let sb = Sandbox::new("fleetrouter");
    let port = free_port();
    let config = sb.path("client.toml");
    let client = format!(
        "mode = \"client\"\nconnect = [\"{}\"]\nmulticast_scouting = false\n",
        endpoint(port)
    );
    std::fs::write(
        &config,
        format!(
            "[bridge]\nhealth_rate_hz = 2.0\n\n[bridge.link]\n{client}\n[fleet.link]\n{client}"
        ),
    )
    .unwrap();
    let hub = router(&sb, port, "zenohd");
    std::thread::sleep(Duration::from_millis(500));
    let geojson = sb.path("units.geojson");
    let post = command_post(&sb, &config, &[], &geojson, "post");
    let reference = walk(&sb, &config, "reference", Bridge::No);
    let bridged = walk(&sb, &config, "through", Bridge::AsConfigured);
    wait_until(
        &geojson,
        "the unit through the router",
        Duration::from_secs(20),
        |p| is(p, "through", "live"),
    );
    hub.stop(Duration::from_secs(10));
    std::thread::sleep(Duration::from_secs(10));
    let hub = router(&sb, port, "zenohd-again");
    wait_until(
        &geojson,
        "the unit back through the router",
        Duration::from_secs(20),
        |p| is(p, "through", "live"),
    );
    for run in [reference, bridged] {
        finish(run, Duration::from_secs(60));
    }
    post.stop(Duration::from_secs(10));
    hub.stop(Duration::from_secs(10));
    assert_untouched_by_the_link(&sb, &["through"]);
    sb.assert_clean();
}
