//! `pns fleet`: the command post. It subscribes to every unit's `nav` and
//! `health` (`pns/*/nav`, `pns/*/health`) and liveliness (`pns/*/alive`),
//! asks the units' queryables for their newest state when it starts and
//! when a unit's token appears (so a command post that joins late, or
//! restarts, has it at once, not at each unit's next report), and shows a
//! table as `pns top` does, once a second: a unit silent for `[fleet]
//! lost_after_s` is lost, one whose token went away offline
//! (`pns_fleet::Fleet`). `--json` prints one line per report instead,
//! `--geojson FILE` keeps a live GeoJSON of the units.

use super::link::{self, EndpointArgs, zenoh_error};
use crate::CliError;
use crate::args::SystemArgs;
use crate::tools::decode::Decode;
use crossbeam_channel::{Receiver, Sender};
use pns_fleet::{Fleet, FleetTopic, LinkSettings, Row, UnitId, WireEncoding, keys};
use pns_msgs::{Health, Message, Nav};
use serde_json::Value;
use std::io::{IsTerminal as _, Write as _};
use std::path::PathBuf;
use std::time::{Duration, Instant};
use zenoh::Wait as _;
use zenoh::sample::{Sample, SampleKind};

/// `pns fleet`.
#[derive(Debug, Clone, clap::Args)]
pub struct FleetArgs {
    /// Shared options (the configuration: [fleet]).
    #[command(flatten)]
    pub system: SystemArgs,
    /// Zenoh endpoints (default: [fleet.link]).
    #[command(flatten)]
    pub endpoints: EndpointArgs,
    /// Print one JSON line per report (`unit`, `topic`, `presence` and the
    /// report's view) instead of the table.
    #[arg(long)]
    pub json: bool,
    /// Keep a GeoJSON FeatureCollection of the units with a position in FILE
    /// (rewritten once a second).
    #[arg(long, value_name = "FILE")]
    pub geojson: Option<PathBuf>,
    /// Stop after this long, s.
    #[arg(long, value_name = "S", value_parser = crate::args::seconds)]
    pub duration: Option<f64>,
    /// A unit silent this long is lost, s (default: [fleet] lost_after_s).
    #[arg(long, value_name = "S", value_parser = crate::args::seconds)]
    pub lost_after: Option<f64>,
}

/// What the link brought.
enum Event {
    /// A unit's report (its decoded view).
    Report(UnitId, FleetTopic, Value),
    /// A unit's liveliness token came (true) or went.
    Alive(UnitId, bool),
    /// Something that is not PNS's, or a layout this build does not know.
    Refused(String),
}

/// The view of a sample of `M` in `payload`, as `encoding` says it is.
fn view_of<M: Decode>(wire: WireEncoding, payload: &[u8]) -> Result<Value, String> {
    match wire {
        WireEncoding::Json => serde_json::from_slice(payload).map_err(|e| format!("not JSON: {e}")),
        WireEncoding::Raw => {
            if payload.len() != std::mem::size_of::<M>() {
                return Err(format!(
                    "{} bytes, not the {} of {}",
                    payload.len(),
                    std::mem::size_of::<M>(),
                    M::TYPE_NAME
                ));
            }
            let sample: M = bytemuck::pod_read_unaligned(payload);
            serde_json::to_value(sample.decode()).map_err(|e| e.to_string())
        }
    }
}

/// A sample from the link as an event.
fn event(sample: &Sample) -> Event {
    let key = sample.key_expr().as_str();
    let Some((unit, last)) = keys::split(key) else {
        return Event::Refused(format!("{key}: not a PNS key"));
    };
    let Some(topic) = FleetTopic::parse(last) else {
        return Event::Refused(format!("{key}: not a PNS topic"));
    };
    let encoding = sample.encoding().to_string();
    let Some((wire, type_name)) = WireEncoding::parse(&encoding) else {
        return Event::Refused(format!("{key}: encoding {encoding:?} is not PNS's"));
    };
    let payload = sample.payload().to_bytes();
    let view = match topic {
        FleetTopic::Nav if type_name == Nav::TYPE_NAME => view_of::<Nav>(wire, &payload),
        FleetTopic::Health if type_name == Health::TYPE_NAME => view_of::<Health>(wire, &payload),
        FleetTopic::Heading => return Event::Refused(format!("{key}: not subscribed")),
        _ => Err(format!("type {type_name}, which this build does not know")),
    };
    match view {
        Ok(view) => Event::Report(unit, topic, view),
        Err(why) => Event::Refused(format!("{key}: {why}")),
    }
}

/// The subscriptions, the liveliness subscriber and the start-up queries,
/// all into `events`; held as long as the command post runs.
struct Link {
    _subscribers: Vec<zenoh::pubsub::Subscriber<()>>,
    _alive: zenoh::pubsub::Subscriber<()>,
}

/// Asks the queryables under `key` for their newest samples, the replies
/// into `events`.
fn query(
    session: &zenoh::Session,
    key: &str,
    events: &Sender<Event>,
    timeout: Duration,
) -> Result<(), CliError> {
    let tx = events.clone();
    session
        .get(key)
        .timeout(timeout)
        .callback(move |reply| {
            if let Ok(sample) = reply.result() {
                let _ = tx.send(event(sample));
            }
        })
        .wait()
        .map_err(zenoh_error(key))
}

fn listen(
    session: &zenoh::Session,
    events: &Sender<Event>,
    query_timeout: Duration,
) -> Result<Link, CliError> {
    let mut subscribers = Vec::new();
    for topic in [FleetTopic::Nav, FleetTopic::Health] {
        let key = topic.of_every_unit();
        let tx = events.clone();
        subscribers.push(
            session
                .declare_subscriber(key.clone())
                .callback(move |sample| {
                    let _ = tx.send(event(&sample));
                })
                .wait()
                .map_err(zenoh_error(&key))?,
        );
        // The newest state of the units already there.
        query(session, &key, events, query_timeout)?;
    }
    let tx = events.clone();
    let alive = session
        .liveliness()
        .declare_subscriber(keys::every_alive())
        .history(true)
        .callback(move |sample| {
            if let Some((unit, "alive")) = keys::split(sample.key_expr().as_str()) {
                let _ = tx.send(Event::Alive(unit, sample.kind() == SampleKind::Put));
            }
        })
        .wait()
        .map_err(zenoh_error("liveliness"))?;
    Ok(Link {
        _subscribers: subscribers,
        _alive: alive,
    })
}

fn cell(v: Option<f64>, decimals: usize) -> String {
    v.map_or_else(|| "-".to_owned(), |v| format!("{v:.decimals$}"))
}

/// The table as text.
fn table(rows: &[Row]) -> String {
    let mut out = format!(
        "{:<12} {:<8} {:>6} {:>9} {:>9} {:>12} {:>12} {:>7} {:>5}  {}\n",
        "UNIT", "STATE", "AGE s", "E m", "N m", "LAT", "LON", "SIGMA m", "REL%", "HEALTH"
    );
    for r in rows {
        out += &format!(
            "{:<12} {:<8} {:>6} {:>9} {:>9} {:>12} {:>12} {:>7} {:>5}  {}\n",
            r.unit,
            r.presence.name(),
            cell(r.age_s, 1),
            cell(r.east_m, 1),
            cell(r.north_m, 1),
            cell(r.lat_deg, 7),
            cell(r.lon_deg, 7),
            cell(r.sigma_m, 1),
            cell(r.reliability_plan_pct, 0),
            r.health.as_deref().unwrap_or("-")
        );
    }
    if rows.is_empty() {
        out += "(no unit yet)\n";
    }
    out
}

/// Writes `value` to `path` through a temporary file beside it, so a
/// reader never sees half a file; with the output files' mode (`[output]
/// file_mode`: the units' positions are location history).
fn write_atomically(path: &std::path::Path, value: &Value) -> Result<(), CliError> {
    let tmp = path.with_extension("geojson.tmp");
    let io = |e: std::io::Error| CliError(format!("{}: {e}", path.display()));
    let bytes = serde_json::to_vec(value).unwrap_or_default();
    pns_formats::output::write(&tmp, bytes).map_err(io)?;
    std::fs::rename(&tmp, path).map_err(io)
}

/// Runs the command post until `--duration` or a termination request.
pub fn run(args: &FleetArgs) -> Result<i32, CliError> {
    pns_ipc::catch_termination();
    // The command post has no iceoryx2 system: the configuration only.
    let loaded = pns_config::LoadedConfig::load_with_profile(
        args.system.config.as_deref(),
        args.system.profile.as_deref(),
    )
    .map_err(CliError::from)?;
    crate::apply_output_modes(&loaded.config);
    let mut settings = loaded.config.fleet.clone();
    if let Some(s) = args.lost_after {
        settings.lost_after_s = s;
        settings
            .validate()
            .map_err(|e| CliError(format!("--lost-after: {e}")))?;
    }
    let link_settings =
        args.endpoints
            .apply(&settings.link, "fleet.link", LinkSettings::validate)?;
    let lost_after = settings.lost_after_s;
    let session = link::open(&link_settings)?;
    let (tx, rx): (Sender<Event>, Receiver<Event>) = crossbeam_channel::unbounded();
    let query_timeout = Duration::from_secs_f64(settings.query_timeout_s);
    let _link = listen(&session, &tx, query_timeout)?;
    let start = Instant::now();
    let now_ns = || u64::try_from(start.elapsed().as_nanos()).unwrap_or(u64::MAX);
    let mut fleet = Fleet::new((lost_after * 1e9) as u64);
    let end = args.duration.map(Duration::from_secs_f64);
    let stdout = std::io::stdout();
    let tty = stdout.is_terminal();
    let mut out = stdout.lock();
    let io = |e: std::io::Error| CliError(format!("stdout: {e}"));
    let mut refused = 0u64;
    let mut next_draw = Duration::ZERO;
    loop {
        let elapsed = start.elapsed();
        if end.is_some_and(|end| elapsed >= end) || pns_ipc::termination_requested() {
            break;
        }
        let timeout = next_draw
            .saturating_sub(elapsed)
            .min(Duration::from_millis(100));
        if let Ok(event) = rx.recv_timeout(timeout) {
            let now = now_ns();
            match event {
                Event::Report(unit, topic, view) => {
                    if args.json {
                        let presence = fleet.presence(&unit, now).map(|p| p.name());
                        let line = serde_json::json!({
                            "unit": unit.as_str(),
                            "topic": topic.name(),
                            "presence": presence.unwrap_or("live"),
                            "report": view,
                        });
                        writeln!(out, "{line}").map_err(io)?;
                        out.flush().map_err(io)?;
                    }
                    fleet.on_report(&unit, topic, view, now);
                }
                Event::Alive(unit, alive) => {
                    fleet.on_alive(&unit, alive, now);
                    // A unit that joins (or comes back) after the start-up
                    // query: its newest state at once, not at its next report.
                    if alive {
                        for topic in [FleetTopic::Nav, FleetTopic::Health] {
                            query(&session, &unit.key(topic), &tx, query_timeout)?;
                        }
                    }
                }
                Event::Refused(why) => {
                    refused += 1;
                    if refused <= 10 {
                        tracing::warn!("fleet: refused a sample: {why}");
                    }
                }
            }
        }
        if start.elapsed() >= next_draw {
            next_draw = start.elapsed() + Duration::from_secs(1);
            let now = now_ns();
            if let Some(path) = &args.geojson {
                write_atomically(path, &fleet.geojson(now))?;
            }
            if !args.json {
                if tty {
                    write!(out, "\x1b[2J\x1b[H").map_err(io)?;
                }
                write!(out, "{}", table(&fleet.rows(now))).map_err(io)?;
                if !tty {
                    writeln!(out).map_err(io)?;
                }
                out.flush().map_err(io)?;
            }
        }
    }
    let now = now_ns();
    if let Some(path) = &args.geojson {
        write_atomically(path, &fleet.geojson(now))?;
    }
    if !args.json {
        write!(out, "{}", table(&fleet.rows(now))).map_err(io)?;
    }
    if refused > 0 {
        tracing::warn!("fleet: {refused} samples refused in all");
    }
    Ok(0)
}
