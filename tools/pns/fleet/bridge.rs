//! `pns bridge`: a running system's `nav`, `health` and `heading` on the
//! team's Zenoh link, under `pns/<unit-id>/<topic>`.
//!
//! It reads them as a tool does (a tool subscriber per topic: no publisher
//! ever waits for it, so the link, slow or gone, cannot slow the
//! pipeline), keeps the newest sample of each and sends it at most at its
//! topic's rate (`[bridge] nav_rate_hz`...; `pns_fleet::Throttle`), so a
//! thin radio link carries the state, never a backlog. Zenoh drops what it
//! cannot send (congestion control `Drop`). A liveliness token
//! `pns/<unit-id>/alive` says the unit is there; a queryable per topic
//! answers with the newest sample, so a command post that joins late, or
//! restarts, has the state at once. When the system ends, the newest of
//! each topic goes out at once and the bridge exits.

use super::link::{self, EndpointArgs, zenoh_error};
use crate::CliError;
use crate::args::SystemArgs;
use crate::tools::decode::{Decode, to_json};
use crate::tools::{attach_waiting, tool_node};
use pns_fleet::{FleetTopic, LinkSettings, Throttle, UnitId, WireEncoding};
use pns_ipc::{Domain, Node, Subscriber, TopicService, WaitSetBuilder, idle, ipc};
use pns_msgs::{Heading, Health, Nav, process};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};
use zenoh::Wait as _;
use zenoh::qos::CongestionControl;

/// How often the bridge looks for new samples.
const POLL: Duration = Duration::from_millis(50);

/// `pns bridge`.
#[derive(Debug, Clone, clap::Args)]
pub struct BridgeArgs {
    /// Shared options (the system to bridge: --prefix, --domain).
    #[command(flatten)]
    pub system: SystemArgs,
    /// The unit's name on the link (default: [bridge] unit_id, else the host name).
    #[arg(long, value_name = "ID")]
    pub unit_id: Option<String>,
    /// Zenoh endpoints (default: [bridge.link]).
    #[command(flatten)]
    pub endpoints: EndpointArgs,
    /// How samples travel (default: [bridge] encoding).
    #[arg(long, value_enum)]
    pub encoding: Option<EncodingArg>,
    /// How long to wait for the system to appear, s.
    #[arg(long, default_value_t = 10.0, value_name = "S", value_parser = crate::args::seconds)]
    pub wait: f64,
    /// Started by the supervisor: a node `<prefix>bridge` and heartbeats,
    /// and it ends with the system's run.
    #[arg(long, hide = true)]
    pub supervised: bool,
}

/// `--encoding`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum EncodingArg {
    /// The decoded view, as `pns echo --json` prints it.
    Json,
    /// The message's repr(C) bytes.
    Raw,
}

impl From<EncodingArg> for WireEncoding {
    fn from(arg: EncodingArg) -> Self {
        match arg {
            EncodingArg::Json => WireEncoding::Json,
            EncodingArg::Raw => WireEncoding::Raw,
        }
    }
}

/// The unit's id: given, configured, or the host name.
pub fn unit_id(given: Option<&str>, configured: &str) -> Result<UnitId, CliError> {
    if let Some(id) = given.or((!configured.is_empty()).then_some(configured)) {
        return UnitId::new(id).map_err(|e| CliError(e.to_string()));
    }
    let host = nix::unistd::gethostname()
        .ok()
        .and_then(|h| h.into_string().ok())
        .unwrap_or_default();
    UnitId::from_host_name(&host).ok_or_else(|| {
        CliError(format!(
            "no unit id: give --unit-id or [bridge] unit_id (the host name {host:?} is none)"
        ))
    })
}

/// One sample encoded for the link.
fn encode<M: Decode>(sample: &M, wire: WireEncoding) -> Vec<u8> {
    match wire {
        WireEncoding::Json => to_json(sample).unwrap_or_default(),
        WireEncoding::Raw => bytemuck::bytes_of(sample).to_vec(),
    }
}

/// One topic from iceoryx2 to Zenoh.
struct Feed<M: Decode> {
    service: TopicService<ipc::Service, M>,
    subscriber: Subscriber<ipc::Service, M>,
    throttle: Throttle<M>,
    /// The newest sample, for the queryable.
    newest: Arc<Mutex<Option<M>>>,
    publisher: zenoh::pubsub::Publisher<'static>,
    _queryable: zenoh::query::Queryable<()>,
    wire: WireEncoding,
    /// Samples read (a tool subscriber keeps only the newest few).
    read: u64,
    sent: u64,
    /// The end-of-stream marker came: the publisher's stream is over.
    ended: bool,
}

/// What every feed opens on.
struct Ends<'a> {
    domain: &'a Domain,
    node: &'a Node<ipc::Service>,
    session: &'a zenoh::Session,
    unit: &'a UnitId,
    wire: WireEncoding,
    wait: Duration,
}

impl<M: Decode> Feed<M> {
    fn open(ends: &Ends<'_>, topic: FleetTopic, rate_hz: f64) -> Result<Self, CliError> {
        let service = attach_waiting::<M>(ends.domain, ends.node, ends.wait)?;
        let subscriber = service.tool_subscriber().map_err(CliError::from)?;
        let key = ends.unit.key(topic);
        let wire = ends.wire;
        let encoding = wire.with_type(M::TYPE_NAME);
        let publisher = ends
            .session
            .declare_publisher(key.clone())
            .encoding(zenoh::bytes::Encoding::from(encoding.clone()))
            .congestion_control(CongestionControl::Drop)
            .wait()
            .map_err(zenoh_error(&key))?;
        let newest = Arc::new(Mutex::new(None::<M>));
        let queryable = {
            let newest = newest.clone();
            ends.session
                .declare_queryable(key.clone())
                .callback(move |query| {
                    let sample = newest.lock().ok().and_then(|s| *s);
                    if let Some(sample) = sample {
                        let _ = query
                            .reply(query.key_expr().clone(), encode(&sample, wire))
                            .encoding(zenoh::bytes::Encoding::from(encoding.clone()))
                            .wait();
                    }
                })
                .wait()
                .map_err(zenoh_error(&key))?
        };
        Ok(Self {
            service,
            subscriber,
            throttle: Throttle::per_second(rate_hz),
            newest,
            publisher,
            _queryable: queryable,
            wire,
            read: 0,
            sent: 0,
            ended: false,
        })
    }

    /// Takes what arrived; keeps the newest.
    fn take(&mut self) {
        self.subscriber.drain_events();
        let mut newest = None;
        while let Some(sample) = self.subscriber.receive() {
            // The end-of-stream marker carries no data.
            if sample.header().flags & pns_msgs::header_flags::END_OF_STREAM != 0 {
                self.ended = true;
                continue;
            }
            self.read += 1;
            newest = Some(sample);
        }
        if let Some(sample) = newest {
            self.throttle.offer(sample);
            if let Ok(mut slot) = self.newest.lock() {
                *slot = Some(sample);
            }
        }
    }

    /// Sends the waiting sample if its time is up (`now_ns`; `u64::MAX`:
    /// whatever waits, now).
    fn send_due(&mut self, now_ns: u64) {
        if let Some(sample) = self.throttle.take_due(now_ns) {
            // Dropped by Zenoh when the link cannot take it: the next one
            // is newer anyway.
            if self
                .publisher
                .put(encode(&sample, self.wire))
                .wait()
                .is_ok()
            {
                self.sent += 1;
            }
        }
    }

    fn due_at(&self) -> Option<u64> {
        self.throttle.due_at()
    }
}

/// The heartbeats of a supervised bridge.
struct Beats {
    heartbeats: pns_ipc::telemetry::Heartbeats<ipc::Service>,
    stats: pns_ipc::telemetry::ProcessStats,
    _service: TopicService<ipc::Service, pns_msgs::Heartbeat>,
}

impl Beats {
    fn open(
        domain: &Domain,
        node: &Node<ipc::Service>,
        period: Duration,
    ) -> Result<Self, CliError> {
        let service = domain
            .attach::<ipc::Service, pns_msgs::Heartbeat>(node)
            .map_err(CliError::from)?;
        Ok(Self {
            heartbeats: pns_ipc::telemetry::Heartbeats::new(&service, period)
                .map_err(CliError::from)?,
            stats: pns_ipc::telemetry::ProcessStats::new(process::BRIDGE, std::process::id()),
            _service: service,
        })
    }

    /// A beat if one is due, running.
    fn beat(&mut self, sent: u64) {
        self.stats.samples_out = sent;
        self.stats.loop_count += 1;
        self.heartbeats
            .beat_if_due(&mut self.stats, pns_msgs::run_state::RUNNING);
    }

    /// The last beat: finished.
    fn finish(&mut self, sent: u64) {
        self.stats.samples_out = sent;
        self.heartbeats
            .beat(&mut self.stats, pns_msgs::run_state::FINISHED);
    }
}

/// The three topics the bridge carries.
struct Feeds {
    nav: Feed<Nav>,
    health: Feed<Health>,
    heading: Feed<Heading>,
}

impl Feeds {
    fn open(ends: &Ends<'_>, settings: &pns_fleet::BridgeSettings) -> Result<Self, CliError> {
        Ok(Self {
            nav: Feed::open(ends, FleetTopic::Nav, settings.nav_rate_hz)?,
            health: Feed::open(ends, FleetTopic::Health, settings.health_rate_hz)?,
            heading: Feed::open(ends, FleetTopic::Heading, settings.heading_rate_hz)?,
        })
    }

    /// Takes what arrived and sends what is due at `now_ns` (`u64::MAX`:
    /// whatever waits).
    fn pump(&mut self, now_ns: u64) {
        self.nav.take();
        self.health.take();
        self.heading.take();
        self.nav.send_due(now_ns);
        self.health.send_due(now_ns);
        self.heading.send_due(now_ns);
    }

    /// When the next waiting sample may go, ns.
    fn next_due(&self) -> Option<u64> {
        [
            self.nav.due_at(),
            self.health.due_at(),
            self.heading.due_at(),
        ]
        .into_iter()
        .flatten()
        .min()
    }

    fn sent(&self) -> u64 {
        self.nav.sent + self.health.sent + self.heading.sent
    }

    /// The system's end: navigation's stream is over, or the supervisor
    /// shuts down.
    fn system_ended(&self) -> bool {
        let stopping = self
            .health
            .newest
            .lock()
            .ok()
            .and_then(|h| *h)
            .is_some_and(|h| shutting_down(&h));
        self.nav.ended || stopping
    }
}

/// The supervisor shuts the system down.
fn shutting_down(health: &Health) -> bool {
    health.flags & pns_msgs::system_flags::SHUTTING_DOWN != 0
}

/// Runs the bridge until the system ends or a termination request.
pub fn run(args: &BridgeArgs) -> Result<i32, CliError> {
    crate::start_process(args.supervised);
    let system = crate::system(&args.system, pns_ipc::Delivery::Live)?;
    let config = &system.loaded.config;
    let settings = &config.bridge;
    let unit = unit_id(args.unit_id.as_deref(), &settings.unit_id)?;
    let link = args
        .endpoints
        .apply(&settings.link, "bridge.link", LinkSettings::validate)?;
    let wire = args.encoding.map_or(settings.encoding, WireEncoding::from);
    let domain = &system.domain;
    let heartbeat_period = Duration::from_millis(config.ipc.heartbeat_period_ms);
    let (node, mut beats, poll) = if args.supervised {
        let name = format!("{}{}", domain.prefix(), process::name(process::BRIDGE));
        let node = domain.node::<ipc::Service>(&name).map_err(CliError::from)?;
        let beats = Beats::open(domain, &node, heartbeat_period)?;
        (node, Some(beats), POLL.min(heartbeat_period))
    } else {
        (tool_node(domain, "bridge")?, None, POLL)
    };
    let session = link::open(&link)?;
    let alive = session
        .liveliness()
        .declare_token(unit.alive_key())
        .wait()
        .map_err(zenoh_error(&unit.alive_key()))?;
    let ends = Ends {
        domain,
        node: &node,
        session: &session,
        unit: &unit,
        wire,
        wait: Duration::from_secs_f64(args.wait),
    };
    let mut feeds = Feeds::open(&ends, settings)?;
    tracing::info!(unit = unit.as_str(), "bridge: on the link as pns/{unit}/*");
    let waitset = WaitSetBuilder::new()
        .create::<ipc::Service>()
        .map_err(|e| CliError(format!("waitset: {e:?}")))?;
    let start = Instant::now();
    let mut had_system = false;
    // Polled: a tool subscriber keeps the newest samples, and the link
    // wants only the newest; the bridge need not wake at every 100 Hz
    // sample of health and heading.
    loop {
        let now = u64::try_from(start.elapsed().as_nanos()).unwrap_or(u64::MAX);
        feeds.pump(now);
        if let Some(beats) = beats.as_mut() {
            beats.beat(feeds.sent());
        }
        // The supervisor (the health publisher) gone is the end too.
        let publishers = feeds.health.service.publisher_count();
        had_system |= publishers > 0;
        if feeds.system_ended() || (had_system && publishers == 0) {
            break;
        }
        let next = feeds
            .next_due()
            .map_or(poll, |at| Duration::from_nanos(at.saturating_sub(now)));
        if !idle(&waitset, next.clamp(Duration::from_millis(1), poll)) {
            break;
        }
    }
    // The newest state goes out before the unit leaves the link.
    feeds.pump(u64::MAX);
    // Gone from the command post's view at once, not after the lease.
    let _ = alive.undeclare().wait();
    let Feeds {
        nav,
        health,
        heading,
    } = &feeds;
    tracing::info!(
        unit = unit.as_str(),
        "bridge: sent nav {} of {} read, health {} of {}, heading {} of {}",
        nav.sent,
        nav.read,
        health.sent,
        health.read,
        heading.sent,
        heading.read
    );
    if let Some(beats) = beats.as_mut() {
        beats.finish(feeds.sent());
    }
    drop(feeds);
    let _ = session.close().wait();
    Ok(0)
}
