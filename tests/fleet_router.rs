//! The team through a `zenohd` router in client mode (units and command
//! post each a client of the router), the router stopped for 10 s in the
//! middle of a walk: the unit comes back on the command post, and its
//! track is byte for byte the same walk's without a bridge.
//!
//! `zenohd` comes from the PATH, else from `cargo install zenohd --locked`
//! into the target directory (`zenohd/`, once: about 8 minutes on two
//! cores, which is why this test has a binary of its own: nothing else runs
//! beside the build). Without a registry to install from, it skips, saying
//! why.

#![allow(
    clippy::unwrap_used,
    clippy::expect_used,
    clippy::panic,
    clippy::indexing_slicing
)]

mod common;

use common::team::*;
use common::*;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

/// The Zenoh release the `zenoh` crate of this build is.
const ZENOHD_VERSION: &str = "1.10.2";

/// `zenohd`, found or installed, or why the test is skipped.
fn zenohd() -> Result<PathBuf, String> {
    if let Some(found) = find_on_path("zenohd") {
        return Ok(found);
    }
    let target = target_dir();
    let root = target.join("zenohd");
    let bin = root.join("bin/zenohd");
    if bin.is_file() {
        return Ok(bin);
    }
    let cargo = std::env::var_os("CARGO").unwrap_or_else(|| "cargo".into());
    let start = Instant::now();
    let out = Command::new(cargo)
        .args(["install", "zenohd", "--locked", "--version", ZENOHD_VERSION])
        .arg("--root")
        .arg(&root)
        // cargo's own temporary build directory, removed after (900 MB).
        .env_remove("CARGO_TARGET_DIR")
        .stdin(Stdio::null())
        .output()
        .map_err(|e| format!("cannot run cargo install zenohd: {e}"))?;
    if !out.status.success() || !bin.is_file() {
        let stderr = String::from_utf8_lossy(&out.stderr);
        let last = stderr.lines().rev().take(3).collect::<Vec<_>>().join(" / ");
        return Err(format!(
            "cargo install zenohd {ZENOHD_VERSION} failed: {last}"
        ));
    }
    eprintln!(
        "installed zenohd {ZENOHD_VERSION} into {} in {:.0} s",
        root.display(),
        start.elapsed().as_secs_f64()
    );
    Ok(bin)
}

/// `zenohd` listening on `port` alone (no scouting, no plugins).
fn router(sb: &Sandbox, zenohd: &Path, port: u16, name: &str) -> Group {
    let mut c = Command::new(zenohd);
    c.args(["--listen", &endpoint(port), "--no-multicast-scouting"])
        .env("RUST_LOG", "warn")
        .stdout(Stdio::null());
    Group::spawn(c, name, sb)
}

#[test]
fn fleet_through_a_zenohd_router_that_stops_for_10_s() {
    let zenohd = match zenohd() {
        Ok(path) => path,
        Err(why) => {
            eprintln!("skipped: {why}");
            return;
        }
    };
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
    let hub = router(&sb, &zenohd, port, "zenohd");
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
    let hub = router(&sb, &zenohd, port, "zenohd-again");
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
