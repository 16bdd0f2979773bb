//! The team through a router in client mode (units and command post each
//! a client of it), the router stopped for 10 s in the middle of a walk:
//! the unit comes back on the command post, and its track is byte for
//! byte the same walk's without a bridge. The router is `pns router`, and
//! a `zenohd` as well when one is on the PATH (the same walk through it;
//! skipped, saying so, when none is).

#![allow(
    clippy::unwrap_used,
    clippy::expect_used,
    clippy::panic,
    clippy::indexing_slicing
)]

mod common;

use common::team::*;
use common::*;
use std::path::Path;
use std::process::{Command, Stdio};
use std::time::Duration;

/// A router listening on `port` alone (no scouting, no plugins): `pns
/// router`, or the `zenohd` at `zenohd`.
fn router(sb: &Sandbox, zenohd: Option<&Path>, port: u16, name: &str) -> Group {
    let listen = endpoint(port);
    let c = match zenohd {
        Some(zenohd) => {
            let mut c = Command::new(zenohd);
            c.args(["--listen", &listen, "--no-multicast-scouting"])
                .env("RUST_LOG", "warn");
            c
        }
        None => {
            let config = sb.path(&format!("{name}.toml"));
            std::fs::write(&config, "[router.link]\nmulticast_scouting = false\n").unwrap();
            sb.pns(&["router", "--config", arg(&config), "--listen", &listen])
        }
    };
    let mut c = c;
    c.stdout(Stdio::null());
    Group::spawn(c, name, sb)
}

/// A unit and the command post through the router, which stops for 10 s.
fn through_a_router_that_stops_for_10_s(zenohd: Option<&Path>, test: &str) {
    let sb = Sandbox::new(test);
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
    let hub = router(&sb, zenohd, port, "router");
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
    let hub = router(&sb, zenohd, port, "router-again");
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

#[test]
fn fleet_through_pns_router_and_zenohd_that_stop_for_10_s() {
    through_a_router_that_stops_for_10_s(None, "pnsrouter");
    match find_on_path("zenohd") {
        Some(zenohd) => through_a_router_that_stops_for_10_s(Some(&zenohd), "zenohd"),
        None => eprintln!("zenohd skipped: no zenohd on the PATH (pns router was tested)"),
    }
}
