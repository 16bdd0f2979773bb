//! The command post's table: per unit its newest `nav` and `health` views
//! (the JSON `pns echo --json` prints), when it last reported, and whether
//! its liveliness token is there. A unit silent for `lost_after` is lost;
//! one whose token went away (its bridge ended, or its link dropped past
//! Zenoh's lease) is offline until a token of it comes again.

use crate::keys::{FleetTopic, UnitId};
use serde_json::{Value, json};
use std::collections::BTreeMap;

/// Whether a unit is there, as the command post sees it.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Presence {
    /// It reported within `lost_after`.
    Live,
    /// Silent for longer than `lost_after`, its token still there (or never
    /// seen): a radio link that drops, a pipeline that stopped.
    Lost,
    /// Its liveliness token went away and no new one came.
    Offline,
}

impl Presence {
    /// Its name in the table and the JSON.
    pub fn name(self) -> &'static str {
        match self {
            Presence::Live => "live",
            Presence::Lost => "lost",
            Presence::Offline => "offline",
        }
    }
}

/// What the command post knows of one unit.
#[derive(Debug, Clone, Default)]
struct Unit {
    first_seen_ns: u64,
    last_report_ns: Option<u64>,
    nav: Option<Value>,
    health: Option<Value>,
    /// When its token went away (None: there, or never seen go).
    gone_since_ns: Option<u64>,
}

/// One line of the table.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct Row {
    /// The unit.
    pub unit: String,
    /// Live, lost or offline.
    pub presence: Presence,
    /// Seconds since its last report (None: none yet).
    pub age_s: Option<f64>,
    /// East and north of its start, m.
    pub east_m: Option<f64>,
    /// North of its start, m.
    pub north_m: Option<f64>,
    /// WGS84 latitude, degrees (None without a reference position).
    pub lat_deg: Option<f64>,
    /// WGS84 longitude, degrees.
    pub lon_deg: Option<f64>,
    /// Horizontal 1-sigma, m (the root sum of the east and north sigmas).
    pub sigma_m: Option<f64>,
    /// Planimetric reliability indicator, %.
    pub reliability_plan_pct: Option<f64>,
    /// Steps so far.
    pub steps: Option<u64>,
    /// Distance walked, m.
    pub distance_m: Option<f64>,
    /// `ok`, or what is wrong (`heading stalled, 1 restart`); None before
    /// the first health report.
    pub health: Option<String>,
}

/// Every unit heard of.
#[derive(Debug, Clone)]
pub struct Fleet {
    lost_after_ns: u64,
    units: BTreeMap<UnitId, Unit>,
}

fn number(view: Option<&Value>, field: &str) -> Option<f64> {
    view?.get(field)?.as_f64()
}

/// `ok`, or the processes that are not, and the restarts.
fn health_summary(view: &Value) -> String {
    let mut wrong = Vec::new();
    let mut restarts = 0;
    if let Some(processes) = view.get("processes").and_then(Value::as_object) {
        for (name, p) in processes {
            let state = p.get("state").and_then(Value::as_str).unwrap_or("unknown");
            // `absent`: not part of that run (a bridge the unit's
            // supervisor did not start: a standalone one).
            if !matches!(state, "ok" | "finished" | "starting" | "absent") {
                wrong.push(format!("{name} {state}"));
            }
            restarts += p.get("restarts").and_then(Value::as_u64).unwrap_or(0);
        }
    }
    let mut summary = if wrong.is_empty() {
        "ok".to_owned()
    } else {
        wrong.join(", ")
    };
    if restarts > 0 {
        let s = if restarts == 1 { "" } else { "s" };
        summary += &format!(", {restarts} restart{s}");
    }
    summary
}

impl Fleet {
    /// A unit silent for `lost_after_ns` is lost.
    pub fn new(lost_after_ns: u64) -> Self {
        Self {
            lost_after_ns,
            units: BTreeMap::new(),
        }
    }

    fn unit(&mut self, unit: &UnitId, now_ns: u64) -> &mut Unit {
        self.units.entry(unit.clone()).or_insert_with(|| Unit {
            first_seen_ns: now_ns,
            ..Unit::default()
        })
    }

    /// A report of `unit` (its decoded view) arrived at `now_ns`.
    pub fn on_report(&mut self, unit: &UnitId, topic: FleetTopic, view: Value, now_ns: u64) {
        let u = self.unit(unit, now_ns);
        u.last_report_ns = Some(u.last_report_ns.map_or(now_ns, |t| t.max(now_ns)));
        // A report says nothing of the token: a bridge's last samples may
        // arrive after its token's end.
        match topic {
            FleetTopic::Nav => u.nav = Some(view),
            FleetTopic::Health => u.health = Some(view),
            FleetTopic::Heading => {}
        }
    }

    /// `unit`'s liveliness token appeared (`alive`) or went away.
    pub fn on_alive(&mut self, unit: &UnitId, alive: bool, now_ns: u64) {
        let u = self.unit(unit, now_ns);
        u.gone_since_ns = if alive { None } else { Some(now_ns) };
        if alive {
            // Back: its silence counts from now.
            u.first_seen_ns = now_ns;
        }
    }

    /// The units, in order of their ids.
    pub fn units(&self) -> impl Iterator<Item = &UnitId> {
        self.units.keys()
    }

    /// How `unit` stands at `now_ns` (None: never heard of).
    pub fn presence(&self, unit: &UnitId, now_ns: u64) -> Option<Presence> {
        let u = self.units.get(unit)?;
        if u.gone_since_ns.is_some() {
            return Some(Presence::Offline);
        }
        let heard = u
            .last_report_ns
            .map_or(u.first_seen_ns, |t| t.max(u.first_seen_ns));
        Some(if now_ns.saturating_sub(heard) > self.lost_after_ns {
            Presence::Lost
        } else {
            Presence::Live
        })
    }

    /// The table at `now_ns`.
    pub fn rows(&self, now_ns: u64) -> Vec<Row> {
        self.units
            .iter()
            .map(|(id, u)| {
                let nav = u.nav.as_ref();
                let sigma = match (number(nav, "sigma_east_m"), number(nav, "sigma_north_m")) {
                    (Some(e), Some(n)) => Some(e.hypot(n)),
                    _ => None,
                };
                Row {
                    unit: id.to_string(),
                    presence: self.presence(id, now_ns).unwrap_or(Presence::Lost),
                    age_s: u
                        .last_report_ns
                        .map(|t| now_ns.saturating_sub(t) as f64 * 1e-9),
                    east_m: number(nav, "east_m"),
                    north_m: number(nav, "north_m"),
                    lat_deg: number(nav, "lat_deg"),
                    lon_deg: number(nav, "lon_deg"),
                    sigma_m: sigma,
                    reliability_plan_pct: number(nav, "reliability_plan_pct"),
                    steps: nav.and_then(|v| v.get("steps")).and_then(Value::as_u64),
                    distance_m: number(nav, "distance_m"),
                    health: u.health.as_ref().map(health_summary),
                }
            })
            .collect()
    }

    /// A GeoJSON FeatureCollection: a point per unit with a position in
    /// latitude and longitude, its row as the properties.
    pub fn geojson(&self, now_ns: u64) -> Value {
        let features: Vec<Value> = self
            .rows(now_ns)
            .into_iter()
            .filter_map(|row| {
                let (lat, lon) = (row.lat_deg?, row.lon_deg?);
                Some(json!({
                    "type": "Feature",
                    "geometry": {"type": "Point", "coordinates": [lon, lat]},
                    "properties": row,
                }))
            })
            .collect();
        json!({"type": "FeatureCollection", "features": features})
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used, clippy::indexing_slicing)]
    use super::*;

    const S: u64 = 1_000_000_000;

    fn nav(east: f64) -> Value {
        json!({"east_m": east, "north_m": 2.0, "lat_deg": 46.5, "lon_deg": 6.5,
               "sigma_east_m": 3.0, "sigma_north_m": 4.0, "reliability_plan_pct": 75.0,
               "steps": 12, "distance_m": 8.5})
    }

    fn health(heading: &str, restarts: u64) -> Value {
        json!({"processes": {
            "acquisition": {"state": "ok", "restarts": 0},
            "heading": {"state": heading, "restarts": restarts},
            "navigation": {"state": "ok", "restarts": 0},
            "supervisor": {"state": "ok", "restarts": 0}}, "flags": []})
    }

    #[test]
    fn a_report_makes_a_live_row_with_the_newest_position() {
        let alpha = UnitId::new("alpha").unwrap();
        let mut fleet = Fleet::new(5 * S);
        fleet.on_report(&alpha, FleetTopic::Nav, nav(1.0), S);
        fleet.on_report(&alpha, FleetTopic::Nav, nav(7.0), 2 * S);
        fleet.on_report(&alpha, FleetTopic::Health, health("ok", 0), 2 * S);
        let rows = fleet.rows(3 * S);
        assert_eq!(rows.len(), 1);
        let row = &rows[0];
        assert_eq!(row.presence, Presence::Live);
        assert_eq!(row.east_m, Some(7.0));
        assert_eq!(row.sigma_m, Some(5.0));
        assert_eq!(row.age_s, Some(1.0));
        assert_eq!(row.health.as_deref(), Some("ok"));
        let geo = fleet.geojson(3 * S);
        assert_eq!(
            geo["features"][0]["geometry"]["coordinates"],
            json!([6.5, 46.5])
        );
        assert_eq!(geo["features"][0]["properties"]["unit"], "alpha");
    }

    #[test]
    fn silence_is_lost_a_gone_token_offline_and_a_new_token_brings_it_back() {
        let bravo = UnitId::new("bravo").unwrap();
        let mut fleet = Fleet::new(5 * S);
        fleet.on_alive(&bravo, true, 0);
        assert_eq!(fleet.presence(&bravo, 4 * S), Some(Presence::Live));
        // Its token, but no report within lost_after.
        assert_eq!(fleet.presence(&bravo, 6 * S), Some(Presence::Lost));
        fleet.on_report(&bravo, FleetTopic::Nav, nav(0.0), 7 * S);
        assert_eq!(fleet.presence(&bravo, 8 * S), Some(Presence::Live));
        assert_eq!(fleet.presence(&bravo, 12 * S + 1), Some(Presence::Lost));
        fleet.on_alive(&bravo, false, 13 * S);
        assert_eq!(fleet.presence(&bravo, 13 * S), Some(Presence::Offline));
        fleet.on_alive(&bravo, true, 20 * S);
        assert_eq!(fleet.presence(&bravo, 21 * S), Some(Presence::Live));
        // Its last samples may come after its token's end: still offline.
        fleet.on_alive(&bravo, false, 22 * S);
        fleet.on_report(&bravo, FleetTopic::Nav, nav(1.0), 23 * S);
        assert_eq!(fleet.presence(&bravo, 23 * S), Some(Presence::Offline));
        assert_eq!(fleet.presence(&UnitId::new("x").unwrap(), 0), None);
    }

    #[test]
    fn health_says_ok_or_what_is_wrong_and_the_restarts() {
        assert_eq!(health_summary(&health("ok", 0)), "ok");
        assert_eq!(health_summary(&health("finished", 0)), "ok");
        assert_eq!(health_summary(&health("absent", 0)), "ok");
        assert_eq!(
            health_summary(&health("stalled", 1)),
            "heading stalled, 1 restart"
        );
        assert_eq!(health_summary(&health("ok", 2)), "ok, 2 restarts");
    }
}
