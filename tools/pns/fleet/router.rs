//! `pns router`: the team's Zenoh router, for units and a command post in
//! client mode (`[bridge.link]`, `[fleet.link]` `mode = "client"` with the
//! router in `connect`). It is what a `zenohd` does for the team, from the
//! same Zenoh release as the bridge, without installing one; it routes and
//! keeps nothing (no storage, no plugins). Where a deployment needs
//! Zenoh's access control on the router, run a `zenohd` with it instead
//! (docs/fleet.md).

use super::link::{self, EndpointArgs};
use crate::CliError;
use pns_fleet::LinkSettings;
use std::path::PathBuf;
use std::time::{Duration, Instant};

/// `pns router`.
#[derive(Debug, Clone, clap::Args)]
pub struct RouterArgs {
    /// Configuration file (default: the built-in config/pns.toml): [router.link].
    #[arg(long, value_name = "FILE")]
    pub config: Option<PathBuf>,
    /// Zenoh endpoints (default: [router.link]).
    #[command(flatten)]
    pub endpoints: EndpointArgs,
    /// Stop after this long, s.
    #[arg(long, value_name = "S", value_parser = crate::args::seconds)]
    pub duration: Option<f64>,
}

/// Routes until `--duration` or a termination request.
pub fn run(args: &RouterArgs) -> Result<i32, CliError> {
    pns_ipc::catch_termination();
    let loaded = pns_config::LoadedConfig::load_with_profile(args.config.as_deref(), None)
        .map_err(CliError::from)?;
    let settings = args.endpoints.apply(
        &loaded.config.router.link,
        "router.link",
        LinkSettings::validate_router,
    )?;
    let session = link::open(&settings)?;
    tracing::info!(
        "pns router {} listening on {}",
        session.zid(),
        settings.listen.join(", ")
    );
    let start = Instant::now();
    let end = args.duration.map(Duration::from_secs_f64);
    while !pns_ipc::termination_requested() && end.is_none_or(|end| start.elapsed() < end) {
        std::thread::sleep(Duration::from_millis(100));
    }
    drop(session);
    Ok(0)
}
