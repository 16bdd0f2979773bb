//! A team on one machine: three units (`pns run --bridge`, each its own
//! system under its own service prefix, unit ids alpha, bravo, charlie) and
//! a command post (`pns fleet`) over Zenoh on localhost, the units
//! connecting to the command post's listener, multicast scouting off (so
//! nothing else on the machine joins). The command post's live GeoJSON is
//! what the test reads.
//!
//! - every unit arrives, with a position (one unit's bridge sends raw
//!   bytes, the others JSON), and `--json` has its reports;
//! - a bridge killed is restarted by its supervisor and the unit comes back;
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
//!   and nothing dropped;
//! - mutual TLS with certificates the test makes: the team's unit in, a
//!   stranger out (and in, without mutual TLS: the control).
//!
//! The router (client mode through `pns router` and `zenohd`) is
//! `tests/fleet_router.rs`.

#![allow(
    clippy::unwrap_used,
    clippy::expect_used,
    clippy::panic,
    clippy::indexing_slicing
)]

mod common;

use common::team::*;
use common::*;
use nix::sys::signal::Signal;
use nix::unistd::Pid;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::Duration;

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

/// The pid of the supervised bridge of the system under `prefix`.
fn bridge_pid(prefix: &str) -> Option<u32> {
    std::fs::read_dir("/proc").ok()?.flatten().find_map(|e| {
        let pid: u32 = e.file_name().to_str()?.parse().ok()?;
        let cmdline = std::fs::read(e.path().join("cmdline")).ok()?;
        let args: Vec<&[u8]> = cmdline.split(|b| *b == 0).collect();
        let has = |word: &str| args.contains(&word.as_bytes());
        (has("bridge") && has("--supervised") && has(prefix)).then_some(pid)
    })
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

#[test]
fn fleet_a_bridge_stuck_on_an_unreachable_router_holds_up_neither_the_start_nor_the_end() {
    let sb = Sandbox::new("fleetstuck");
    // Client mode: Zenoh's open waits for the router, which never answers.
    let config = sb.path("stuck.toml");
    std::fs::write(
        &config,
        format!(
            "[bridge.link]\nmode = \"client\"\nconnect = [\"{}\"]\nmulticast_scouting = false\n",
            endpoint(free_port())
        ),
    )
    .unwrap();
    let out = sb.path("out");
    let mut args = run_args("sim:stadium", "30", "max");
    args.extend(["--config", arg(&config), "--bridge", "--unit-id", "stuck"]);
    let run = sb.run_out(&args, &out, Duration::from_secs(60));
    assert_success(&run);
    let summary = summary(&out);
    for stage in ["acquisition", "heading", "navigation"] {
        assert_eq!(
            summary["processes"][stage]["final_state"], "finished",
            "{stage}"
        );
    }
    // Stopped with the rest at the end, after the shutdown's grace.
    assert_ne!(summary["processes"]["bridge"]["final_state"], "finished");
    assert!(summary["steps"].as_u64().unwrap() > 5);
    sb.assert_clean();
}
