//! A Zenoh session from `[bridge.link]` or `[fleet.link]` and the command
//! line's endpoints.

use crate::CliError;
use pns_fleet::LinkSettings;
use zenoh::Wait as _;

/// `--listen` / `--connect` (Zenoh endpoints), which replace the
/// configuration's lists when given.
#[derive(Debug, Clone, Default, clap::Args)]
pub struct EndpointArgs {
    /// Listen on this Zenoh endpoint (`tcp/127.0.0.1:7447`); repeatable.
    #[arg(long, value_name = "ENDPOINT")]
    pub listen: Vec<String>,
    /// Connect to this Zenoh endpoint (a command post, a peer, or the
    /// router in client mode); repeatable.
    #[arg(long, value_name = "ENDPOINT")]
    pub connect: Vec<String>,
}

impl EndpointArgs {
    /// `link` with the command line's endpoints in place of its own,
    /// checked by `validate` (a member's [`LinkSettings::validate`], a
    /// router's [`LinkSettings::validate_router`]) as `table`.
    pub fn apply(
        &self,
        link: &LinkSettings,
        table: &str,
        validate: fn(&LinkSettings, &str) -> Result<(), String>,
    ) -> Result<LinkSettings, CliError> {
        let mut link = link.clone();
        if !self.listen.is_empty() {
            link.listen = self.listen.clone();
        }
        if !self.connect.is_empty() {
            link.connect = self.connect.clone();
        }
        validate(&link, table).map_err(CliError)?;
        Ok(link)
    }
}

fn json(value: &impl serde::Serialize) -> String {
    serde_json::to_string(value).unwrap_or_default()
}

/// The Zenoh configuration of `link`: its mode and endpoints; connecting
/// retried in the background (a unit starts before its link is up, and a
/// link that drops comes back by itself); TLS when configured.
pub fn config(link: &LinkSettings) -> Result<zenoh::Config, CliError> {
    let mut config = zenoh::Config::default();
    let mut set = |key: &str, value: String| {
        config
            .insert_json5(key, &value)
            .map_err(|e| CliError(format!("zenoh configuration {key} = {value}: {e}")))
    };
    set("mode", json(&link.mode))?;
    set("listen/endpoints", json(&link.listen))?;
    set("connect/endpoints", json(&link.connect))?;
    set("connect/timeout_ms", "-1".to_owned())?;
    set("connect/exit_on_failure", "false".to_owned())?;
    set("listen/exit_on_failure", "true".to_owned())?;
    set("scouting/multicast/enabled", json(&link.multicast_scouting))?;
    // No storage and no admin space (a router's neither: it only routes).
    set("adminspace/enabled", "false".to_owned())?;
    if !link.tls_root_ca_certificate.is_empty() {
        let tls = "transport/link/tls";
        set(
            &format!("{tls}/root_ca_certificate"),
            json(&link.tls_root_ca_certificate),
        )?;
        if !link.tls_certificate.is_empty() {
            for side in ["listen", "connect"] {
                set(
                    &format!("{tls}/{side}_certificate"),
                    json(&link.tls_certificate),
                )?;
                set(
                    &format!("{tls}/{side}_private_key"),
                    json(&link.tls_private_key),
                )?;
            }
        }
        set(&format!("{tls}/enable_mtls"), json(&link.tls_mutual))?;
    }
    Ok(config)
}

/// A Zenoh error on `what` (a key, a declaration) as a command's error.
pub fn zenoh_error(what: &str) -> impl Fn(zenoh::Error) -> CliError + '_ {
    move |e| CliError(format!("zenoh {what}: {e}"))
}

/// Opens the session.
pub fn open(link: &LinkSettings) -> Result<zenoh::Session, CliError> {
    zenoh::open(config(link)?)
        .wait()
        .map_err(|e| CliError(format!("cannot open the Zenoh session: {e}")))
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;

    #[test]
    fn the_command_line_replaces_the_configured_endpoints_and_is_checked() {
        let link = LinkSettings {
            connect: vec!["tcp/10.0.0.1:7447".to_owned()],
            ..LinkSettings::default()
        };
        let args = EndpointArgs {
            listen: vec!["tcp/127.0.0.1:7447".to_owned()],
            connect: Vec::new(),
        };
        let applied = args
            .apply(&link, "bridge.link", LinkSettings::validate)
            .unwrap();
        assert_eq!(applied.listen, ["tcp/127.0.0.1:7447"]);
        assert_eq!(applied.connect, ["tcp/10.0.0.1:7447"]);
        let bad = EndpointArgs {
            listen: vec!["127.0.0.1".to_owned()],
            connect: Vec::new(),
        };
        assert!(
            bad.apply(&link, "bridge.link", LinkSettings::validate)
                .is_err()
        );
        assert!(config(&applied).is_ok());
    }
}
