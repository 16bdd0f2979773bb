//! `[bridge]` and `[fleet]`: what a unit sends over the team's link, and
//! how the command post judges it; each with the Zenoh session it opens
//! (`[bridge.link]`, `[fleet.link]`). `[router]`: the team's router
//! (`pns router`, `[router.link]`).

use crate::encoding::WireEncoding;
use crate::keys::UnitId;
use serde::{Deserialize, Serialize};

/// A Zenoh session: its mode, endpoints and TLS.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
#[derive(documented::DocumentedFields)]
pub struct LinkSettings {
    /// "peer": units and command post reach each other directly (through
    /// `connect`/`listen`, or multicast scouting on a LAN); "client": through
    /// the router (`pns router` or a `zenohd`) named in `connect`; "router":
    /// `[router.link]`'s only.
    pub mode: String,
    /// Endpoints to listen on, in Zenoh's syntax (`tcp/0.0.0.0:7447`,
    /// `tls/0.0.0.0:7448`); empty: none (peer mode then listens on a port of
    /// Zenoh's choosing).
    pub listen: Vec<String>,
    /// Endpoints to connect to (`tcp/192.168.1.10:7447`; the router in
    /// client mode), tried again and again while they do not answer.
    pub connect: Vec<String>,
    /// Find other peers by UDP multicast scouting (224.0.0.224:7446).
    pub multicast_scouting: bool,
    /// TLS (`tls/` endpoints): the CA certificate, PEM, that signed the
    /// other side's certificate; empty: no TLS settings.
    pub tls_root_ca_certificate: String,
    /// This side's certificate chain, PEM: a listener's, and with
    /// `tls_mutual` a connector's too.
    pub tls_certificate: String,
    /// The private key of `tls_certificate`, PEM.
    pub tls_private_key: String,
    /// Mutual TLS: a listener accepts only a peer whose certificate the CA
    /// signed, and a connector shows its own.
    pub tls_mutual: bool,
}

impl Default for LinkSettings {
    fn default() -> Self {
        Self {
            mode: "peer".to_owned(),
            listen: Vec::new(),
            connect: Vec::new(),
            multicast_scouting: true,
            tls_root_ca_certificate: String::new(),
            tls_certificate: String::new(),
            tls_private_key: String::new(),
            tls_mutual: false,
        }
    }
}

impl LinkSettings {
    /// A member's link (a unit's bridge, the command post): checks the
    /// mode (peer or client), the endpoints' shape and the TLS files'
    /// presence.
    pub fn validate(&self, table: &str) -> Result<(), String> {
        if !matches!(self.mode.as_str(), "peer" | "client") {
            return Err(format!(
                "{table}.mode {:?} is neither \"peer\" nor \"client\"",
                self.mode
            ));
        }
        if self.mode == "client" && self.connect.is_empty() {
            return Err(format!(
                "{table}.mode = \"client\" needs the router in {table}.connect"
            ));
        }
        self.validate_endpoints(table)
    }

    /// A router's link (`pns router`): mode router, listening somewhere;
    /// the endpoints and TLS as a member's.
    pub fn validate_router(&self, table: &str) -> Result<(), String> {
        if self.mode != "router" {
            return Err(format!("{table}.mode {:?} is not \"router\"", self.mode));
        }
        if self.listen.is_empty() {
            return Err(format!(
                "{table}.listen is empty: a router that listens nowhere is reached by nobody"
            ));
        }
        self.validate_endpoints(table)
    }

    fn validate_endpoints(&self, table: &str) -> Result<(), String> {
        for endpoint in self.listen.iter().chain(&self.connect) {
            let shaped = endpoint
                .split_once('/')
                .is_some_and(|(proto, addr)| !proto.is_empty() && !addr.is_empty());
            if !shaped {
                return Err(format!(
                    "{table}: endpoint {endpoint:?} is not PROTOCOL/ADDRESS (tcp/127.0.0.1:7447)"
                ));
            }
        }
        let tls = self
            .listen
            .iter()
            .chain(&self.connect)
            .any(|e| e.starts_with("tls/"));
        if tls && self.tls_root_ca_certificate.trim().is_empty() {
            return Err(format!(
                "{table}: a tls/ endpoint needs {table}.tls_root_ca_certificate"
            ));
        }
        let listens_tls = self.listen.iter().any(|e| e.starts_with("tls/"));
        let needs_own = listens_tls || (self.tls_mutual && tls);
        if needs_own && (self.tls_certificate.is_empty() || self.tls_private_key.is_empty()) {
            return Err(format!(
                "{table}: TLS here needs {table}.tls_certificate and {table}.tls_private_key"
            ));
        }
        Ok(())
    }
}

/// `[bridge]`: a unit on the team's link.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
#[derive(documented::DocumentedFields)]
pub struct BridgeSettings {
    /// `pns run` starts `pns bridge` beside the pipeline (as `--bridge`
    /// does), supervised as the other processes.
    pub enabled: bool,
    /// The unit's name on the link (its keys are `pns/<unit_id>/...`); empty:
    /// the host name.
    pub unit_id: String,
    /// "json" (the decoded view, as `pns echo --json` prints it) or "raw"
    /// (the message's repr(C) bytes; the type name travels in the Zenoh
    /// encoding either way).
    pub encoding: WireEncoding,
    /// At most this many `nav` samples a second, Hz (the newest goes; 0:
    /// every step).
    pub nav_rate_hz: f64,
    /// At most this many `health` samples a second, Hz (0: every one the
    /// supervisor publishes, up to 100 Hz).
    pub health_rate_hz: f64,
    /// At most this many `heading` samples a second, Hz (0: every one).
    pub heading_rate_hz: f64,
    /// The Zenoh session.
    pub link: LinkSettings,
}

impl Default for BridgeSettings {
    fn default() -> Self {
        Self {
            enabled: false,
            unit_id: String::new(),
            encoding: WireEncoding::Json,
            nav_rate_hz: 1.0,
            health_rate_hz: 1.0,
            heading_rate_hz: 0.2,
            link: LinkSettings::default(),
        }
    }
}

impl BridgeSettings {
    /// Checks the unit id, the rates and the link.
    pub fn validate(&self) -> Result<(), String> {
        if !self.unit_id.is_empty() {
            UnitId::new(&self.unit_id).map_err(|e| format!("bridge.unit_id: {e}"))?;
        }
        for (key, rate) in [
            ("nav_rate_hz", self.nav_rate_hz),
            ("health_rate_hz", self.health_rate_hz),
            ("heading_rate_hz", self.heading_rate_hz),
        ] {
            if !(0.0..=1000.0).contains(&rate) {
                return Err(format!("bridge.{key} must be within 0..1000 Hz"));
            }
        }
        self.link.validate("bridge.link")
    }
}

/// `[fleet]`: the command post.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
#[derive(documented::DocumentedFields)]
pub struct FleetSettings {
    /// A unit that sent nothing for this long is shown lost, s (0.1..3600).
    pub lost_after_s: f64,
    /// How long to wait for the units' answers to the start-up query of
    /// their latest state, s (0.1..60).
    pub query_timeout_s: f64,
    /// The Zenoh session.
    pub link: LinkSettings,
}

impl Default for FleetSettings {
    fn default() -> Self {
        Self {
            lost_after_s: 5.0,
            query_timeout_s: 2.0,
            link: LinkSettings::default(),
        }
    }
}

impl FleetSettings {
    /// Checks the times and the link.
    pub fn validate(&self) -> Result<(), String> {
        if !(0.1..=3600.0).contains(&self.lost_after_s) {
            return Err("fleet.lost_after_s must be within 0.1..3600 s".to_owned());
        }
        if !(0.1..=60.0).contains(&self.query_timeout_s) {
            return Err("fleet.query_timeout_s must be within 0.1..60 s".to_owned());
        }
        self.link.validate("fleet.link")
    }
}

/// `[router]`: `pns router`, the team's Zenoh router (what a `zenohd`
/// does for a team in client mode, without installing one).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
#[derive(documented::DocumentedFields)]
pub struct RouterSettings {
    /// The router's Zenoh session (mode "router"; a key left out of this
    /// table keeps the router's default, not a member's).
    #[serde(deserialize_with = "over_router_defaults")]
    pub link: LinkSettings,
}

/// `[router.link]` as given, over the router's own defaults: a table that
/// sets only its TLS files still listens on 7447 as a router, where serde
/// would fill the rest from a member's link (a peer listening nowhere).
fn over_router_defaults<'de, D: serde::Deserializer<'de>>(
    deserializer: D,
) -> Result<LinkSettings, D::Error> {
    use serde::de::Error as _;
    let given = serde_json::Map::<String, serde_json::Value>::deserialize(deserializer)?;
    let serde_json::Value::Object(mut link) =
        serde_json::to_value(RouterSettings::default().link).map_err(D::Error::custom)?
    else {
        return Err(D::Error::custom(
            "router.link: the defaults are not a table",
        ));
    };
    // One key at a time, so that a refused value is named by its key; the
    // last one read is the table.
    let mut settings = RouterSettings::default().link;
    for (key, value) in given {
        link.insert(key.clone(), value);
        settings = serde_json::from_value(serde_json::Value::Object(link.clone()))
            .map_err(|e| D::Error::custom(format!("router.link.{key}: {e}")))?;
    }
    Ok(settings)
}

impl Default for RouterSettings {
    fn default() -> Self {
        Self {
            link: LinkSettings {
                mode: "router".to_owned(),
                listen: vec!["tcp/0.0.0.0:7447".to_owned()],
                ..LinkSettings::default()
            },
        }
    }
}

impl RouterSettings {
    /// Checks the link.
    pub fn validate(&self) -> Result<(), String> {
        self.link.validate_router("router.link")
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;

    #[test]
    fn the_defaults_hold_and_a_bad_link_is_refused_naming_the_key() {
        assert_eq!(BridgeSettings::default().validate(), Ok(()));
        assert_eq!(FleetSettings::default().validate(), Ok(()));
        assert_eq!(RouterSettings::default().validate(), Ok(()));
        let mut link = LinkSettings {
            mode: "router".to_owned(),
            ..LinkSettings::default()
        };
        assert!(
            link.validate("bridge.link")
                .unwrap_err()
                .contains("bridge.link.mode")
        );
        link.mode = "client".to_owned();
        assert!(link.validate("x").unwrap_err().contains("x.connect"));
        link.connect = vec!["127.0.0.1:7447".to_owned()];
        assert!(link.validate("x").unwrap_err().contains("PROTOCOL/ADDRESS"));
        link.connect = vec!["tls/127.0.0.1:7447".to_owned()];
        assert!(
            link.validate("x")
                .unwrap_err()
                .contains("tls_root_ca_certificate")
        );
        link.tls_root_ca_certificate = "ca.pem".to_owned();
        assert_eq!(link.validate("x"), Ok(()));
        link.tls_mutual = true;
        assert!(link.validate("x").unwrap_err().contains("tls_certificate"));
        let bridge = BridgeSettings {
            unit_id: "a/b".to_owned(),
            ..BridgeSettings::default()
        };
        assert!(bridge.validate().unwrap_err().contains("bridge.unit_id"));
    }

    #[test]
    fn a_router_link_is_a_listening_router_and_nothing_else() {
        let mut router = RouterSettings::default();
        router.link.listen.clear();
        let e = router.validate().unwrap_err();
        assert!(e.contains("router.link.listen"), "{e}");
        router.link.listen = vec!["tls/0.0.0.0:7448".to_owned()];
        let e = router.validate().unwrap_err();
        assert!(e.contains("router.link.tls_root_ca_certificate"), "{e}");
        router.link.mode = "peer".to_owned();
        let e = router.validate().unwrap_err();
        assert!(e.contains("router.link.mode"), "{e}");
        // Keys left out keep the router's defaults.
        let partial: RouterSettings =
            serde_json::from_str(r#"{"link": {"multicast_scouting": false}}"#).unwrap();
        assert_eq!(partial.link.mode, "router");
        assert_eq!(partial.link.listen, ["tcp/0.0.0.0:7447"]);
        assert!(!partial.link.multicast_scouting);
        for (bad, key) in [
            (r#"{"link": {"mod": "router"}}"#, "router.link.mod"),
            (
                r#"{"link": {"listen": "tcp/0.0.0.0:7447"}}"#,
                "router.link.listen",
            ),
        ] {
            let e = serde_json::from_str::<RouterSettings>(bad)
                .unwrap_err()
                .to_string();
            assert!(e.contains(key), "{e}");
        }
        // A member's link is never a router.
        let e = RouterSettings::default()
            .link
            .validate("fleet.link")
            .unwrap_err();
        assert!(e.contains("fleet.link.mode"), "{e}");
    }
}
