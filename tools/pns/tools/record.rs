//! `pns record --out FILE.pnsrec`: every topic of a live system into one
//! file; `pns export FILE.pnsrec --out input.csv`: its input topics as
//! CSV v1 (`--format mcap`: every topic for Foxglove and PlotJuggler, see
//! [`super::mcap_export`]). `pns replay FILE.pnsrec` and `--source recording:FILE` replay
//! it through the acquisition stage (see `pns_acquisition::recording`).
//!
//! The recorder attaches as a tool (never waited for: on a lossless system
//! it loses what it cannot keep up with, and says so). With `--lossless`
//! it attaches as a pipeline reader instead: lossless publishers then wait
//! for it (up to `[ipc] lossless_budget_ms`), so a recording of a
//! `--speed max` run is complete. Start it before the system (it waits for
//! the services, `--wait`) to get the run from its first sample; it stops
//! when the system has gone, after `--duration`, or on Ctrl-C.
//!
//! A lossless publisher waits only for a reader whose side of the
//! connection is up, and iceoryx2 brings a reader's side up only when the
//! reader looks (receives or connects): one that looks on the first
//! sample's wake-up is too late when the system fills its buffer before
//! the recorder is scheduled, and the rest is dropped unseen. Until every
//! topic has a publisher (for at most `--wait`) the recorder therefore
//! looks every [`CONNECT_POLL`], so it is connected while the pipeline is
//! still getting ready, before the first sample. A process restarted
//! later publishes under a new publisher, which the recorder connects to
//! on its next wake-up (the first sample, or its tick): a restart that
//! fills the buffer before that loses the rest, counted as a gap once
//! the next sample arrives.

use super::{no_system, tool_domain, tool_node};
use crate::CliError;
use crate::args::SystemArgs;
use clap::Args;
use pns_acquisition::{AcquisitionStage, SourceSpec};
use pns_acquisition_core::{GnssFix, RawSample};
use pns_formats::pnsrec::Writer;
use pns_ipc::clock::monotonic_ns;
use pns_ipc::{Domain, Node, Subscriber, TopicService, WaitSet, WaitSetBuilder, idle, ipc};
use pns_msgs::{Baro, Gnss, Imu, Message, Topic};
use std::cell::Cell;
use std::fs::File;
use std::io::BufWriter;
use std::path::PathBuf;
use std::time::{Duration, Instant};

/// How often the recorder looks for publishers while some topic has none.
const CONNECT_POLL: Duration = Duration::from_millis(2);

/// How long the recorder sleeps once every topic has its publisher (it
/// wakes on every sample anyway).
const TICK: Duration = Duration::from_millis(100);

/// `pns record`.
#[derive(Debug, Clone, Args)]
pub struct RecordArgs {
    /// The recording to write (`.pnsrec`).
    #[arg(long, value_name = "FILE")]
    pub out: PathBuf,
    /// Stop after this many seconds.
    #[arg(long, value_name = "S", value_parser = crate::args::seconds)]
    pub duration: Option<f64>,
    /// How long to wait for the system to appear, s.
    #[arg(long, value_name = "S", default_value_t = 30.0, value_parser = crate::args::seconds)]
    pub wait: f64,
    /// Make lossless publishers wait for the recorder (complete recordings
    /// of `--speed max` runs; a slow disk then slows the system).
    #[arg(long)]
    pub lossless: bool,
    /// The system to record.
    #[command(flatten)]
    pub system: SystemArgs,
}

/// One recorded topic.
struct Recorded<M: Message> {
    service: TopicService<ipc::Service, M>,
    subscriber: Subscriber<ipc::Service, M>,
    samples: Cell<u64>,
    first_seq: Cell<Option<u64>>,
}

impl<M: Message> Recorded<M> {
    fn open(
        domain: &Domain,
        node: &Node<ipc::Service>,
        lossless: bool,
    ) -> Result<Option<Self>, CliError> {
        let Ok(service) = domain.attach::<ipc::Service, M>(node) else {
            return Ok(None);
        };
        let subscriber = if lossless {
            service.subscriber()
        } else {
            service.tool_subscriber()
        }
        .map_err(CliError::from)?;
        Ok(Some(Self {
            service,
            subscriber,
            samples: Cell::new(0),
            first_seq: Cell::new(None),
        }))
    }

    /// Writes every pending sample (`&self`: the listener stays attached
    /// to the WaitSet meanwhile).
    fn drain(&self, out: &mut Writer<BufWriter<File>>, path: &str) -> Result<(), CliError> {
        self.subscriber.drain_events();
        while let Some(sample) = self.subscriber.receive() {
            out.write(monotonic_ns(), &sample)
                .map_err(|e| CliError(format!("{path}: {e}")))?;
            self.samples.set(self.samples.get() + 1);
            if self.first_seq.get().is_none() {
                self.first_seq.set(Some(sample.header().seq));
            }
        }
        Ok(())
    }
}

super::per_topic!(
    /// Every topic, each when it exists.
    All<Recorded>
);

/// Applies `$body` to every attached topic as `$r` (with the topic), in
/// the order of `Topic::ALL`.
macro_rules! each_topic {
    (@each $all:expr, $r:ident, $topic:ident, $body:expr, $($field:ident $variant:ident),*) => {{
        $(if let Some($r) = $all.$field.as_ref() {
            let $topic = Topic::$variant;
            $body;
        })*
    }};
    ($all:expr, |$r:ident, $topic:ident| $body:expr) => {
        each_topic!(
            @each $all, $r, $topic, $body,
            session Session, imu Imu, baro Baro, gnss Gnss, heading Heading, steps Steps,
            nav Nav, heartbeat Heartbeat, health Health
        )
    };
}

impl All {
    fn open_missing(
        &mut self,
        domain: &Domain,
        node: &Node<ipc::Service>,
        lossless: bool,
    ) -> Result<(), CliError> {
        macro_rules! again {
            ($($field:ident),*) => {
                $(if self.$field.is_none() {
                    self.$field = Recorded::open(domain, node, lossless)?;
                })*
            };
        }
        again!(
            session, imu, baro, gnss, heading, steps, nav, heartbeat, health
        );
        Ok(())
    }

    fn count(&self) -> usize {
        let mut n = 0;
        each_topic!(self, |_r, _t| n += 1);
        n
    }

    fn publishers(&self) -> usize {
        let mut n = 0;
        each_topic!(self, |r, _t| n += r.service.publisher_count());
        n
    }

    /// Whether every attached topic has a publisher.
    fn all_published(&self) -> bool {
        let mut all = true;
        each_topic!(self, |r, _t| all &= r.service.publisher_count() > 0);
        all
    }

    fn attach_to<'w>(
        &'w self,
        waitset: &'w WaitSet<ipc::Service>,
    ) -> Result<Vec<pns_ipc::WaitSetGuard<'w, 'w, ipc::Service>>, CliError> {
        let mut guards = Vec::new();
        let err = |e| CliError(format!("waitset: {e:?}"));
        macro_rules! attach {
            ($($field:ident),*) => {
                $(if let Some(r) = self.$field.as_ref() {
                    guards.push(waitset.attach_notification(r.subscriber.listener()).map_err(err)?);
                })*
            };
        }
        attach!(
            session, imu, baro, gnss, heading, steps, nav, heartbeat, health
        );
        Ok(guards)
    }
}

/// Runs `pns record`.
pub fn run(args: &RecordArgs) -> Result<i32, CliError> {
    let domain = tool_domain(&args.system)?;
    let node = tool_node(&domain, "record")?;
    let path = args.out.display().to_string();
    let mut all = All::default();
    // The supervisor creates every service at once: wait for all of them,
    // and settle for those that exist when the wait is over.
    let wait = Duration::from_secs_f64(args.wait.max(0.0));
    let start = Instant::now();
    loop {
        all.open_missing(&domain, &node, args.lossless)?;
        let n = all.count();
        if n == Topic::ALL.len() || (n > 0 && start.elapsed() >= wait) {
            break;
        }
        if start.elapsed() >= wait {
            return Err(no_system(&domain, wait));
        }
        std::thread::sleep(Duration::from_millis(5));
    }
    if all.imu.is_none() {
        tracing::warn!("no imu topic: the recording cannot be replayed");
    }
    let file = pns_formats::output::create_file(&args.out)
        .map_err(|e| CliError(format!("{path}: {e}")))?;
    let mut out =
        Writer::new(BufWriter::new(file)).map_err(|e| CliError(format!("{path}: {e}")))?;
    let waitset = WaitSetBuilder::new()
        .create::<ipc::Service>()
        .map_err(|e| CliError(format!("waitset: {e:?}")))?;
    let _tick = waitset
        .attach_interval(TICK)
        .map_err(|e| CliError(format!("waitset: {e:?}")))?;
    let guards = all.attach_to(&waitset)?;
    let recording_start = Instant::now();
    let duration = args.duration.map(|d| Duration::from_secs_f64(d.max(0.0)));
    let mut had_publishers = false;
    let mut gone_since: Option<Instant> = None;
    let mut connecting = true;
    let stop_reason = loop {
        let stopped = !idle(&waitset, if connecting { CONNECT_POLL } else { TICK });
        // Looked at before draining: draining connects to every publisher
        // seen here.
        let published = connecting && all.all_published();
        // Inputs first, in the order acquisition publishes a row.
        each_topic!(all, |r, _t| r.drain(&mut out, &path)?);
        connecting &= !published && recording_start.elapsed() < wait;
        if stopped {
            break "stopped by a termination request";
        }
        if duration.is_some_and(|d| recording_start.elapsed() >= d) {
            break "duration reached";
        }
        let publishers = all.publishers();
        had_publishers |= publishers > 0;
        if had_publishers && publishers == 0 {
            // Drain once more after the last publisher went.
            if gone_since.is_some_and(|t| t.elapsed() > Duration::from_millis(200)) {
                break "the system has ended";
            }
            gone_since.get_or_insert_with(Instant::now);
        } else {
            gone_since = None;
        }
    };
    drop(guards);
    let records = out.records();
    out.finish().map_err(|e| CliError(format!("{path}: {e}")))?;
    let mut counts = Vec::new();
    let mut missed = Vec::new();
    each_topic!(all, |r, topic| {
        counts.push(format!("{} {}", r.samples.get(), topic.name()));
        let lost = r.subscriber.lost();
        let late = r.first_seq.get().unwrap_or(0);
        if lost > 0 {
            missed.push(format!("{} {lost} (gaps)", topic.name()));
        }
        if late > 0 && matches!(topic, Topic::Imu | Topic::Baro | Topic::Gnss) {
            missed.push(format!(
                "{} {late} before the recorder attached",
                topic.name()
            ));
        }
    });
    eprintln!(
        "pns record: {records} records ({}) in {path}; {stop_reason}; missed: {}",
        counts.join(", "),
        if missed.is_empty() {
            "none".to_owned()
        } else {
            missed.join(", ")
        }
    );
    Ok(0)
}

/// What `pns export` writes.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum ExportFormat {
    /// CSV v1 of the input topics (session, imu, baro, gnss): replays to the same track.
    Csv,
    /// MCAP of every topic, decoded JSON with its JSON Schema, and the
    /// track as foxglove.LocationFix: opens in Foxglove and PlotJuggler.
    Mcap,
}

/// `pns export`.
#[derive(Debug, Clone, Args)]
pub struct ExportArgs {
    /// The recording (`.pnsrec`).
    pub file: PathBuf,
    /// The file to write (CSV v1, or `.mcap` with `--format mcap`).
    #[arg(long, value_name = "FILE")]
    pub out: PathBuf,
    /// Output format.
    #[arg(long, value_enum, default_value_t = ExportFormat::Csv)]
    pub format: ExportFormat,
    /// Configuration file (default: the built-in one).
    #[arg(long, value_name = "FILE")]
    pub config: Option<PathBuf>,
}

/// The input of a recorded row, back in CSV v1 terms.
fn raw_sample(imu: &Imu, baro: Option<&Baro>, gnss: Option<&Gnss>) -> RawSample {
    RawSample {
        t_ns: imu.header.sensor_time_ns,
        acc_mps2: imu.acc_mps2,
        gyro_radps: imu.gyro_radps,
        mag_ut: imu.mag_ut,
        temperature_c: imu.temperature_c,
        pressure_pa: baro.map(|b| b.pressure_pa),
        gnss: gnss.map(|g| GnssFix {
            lat_deg: g.lat_deg,
            lon_deg: g.lon_deg,
            alt_m: g.alt_m,
            hacc_m: g.hacc_m,
            vacc_m: g.vacc_m,
            speed_mps: g.speed_mps,
            course_deg: g.course_deg,
        }),
    }
}

/// Runs `pns export`: the recording's input topics as CSV v1 (metadata
/// from its session: rate, declination, reference point).
pub fn export(args: &ExportArgs) -> Result<i32, CliError> {
    let loaded = pns_config::LoadedConfig::load(args.config.as_deref()).map_err(CliError::from)?;
    crate::apply_output_modes(&loaded.config);
    if args.format == ExportFormat::Mcap {
        let exported = super::mcap_export::export(&args.file, &args.out)?;
        let counts: Vec<String> = exported
            .messages
            .iter()
            .map(|(channel, n)| format!("{n} {channel}"))
            .collect();
        eprintln!(
            "pns export: {} messages ({}) of {} in {}",
            exported.messages.values().sum::<u64>(),
            counts.join(", "),
            args.file.display(),
            args.out.display()
        );
        return Ok(0);
    }
    let spec = SourceSpec::Recording {
        path: args.file.clone(),
    };
    let mut stage = AcquisitionStage::open(&spec, &loaded.config, None).map_err(CliError::from)?;
    let shown = args.out.display().to_string();
    let io = |e: std::io::Error| CliError(format!("{shown}: {e}"));
    let file = pns_formats::output::create_file(&args.out).map_err(io)?;
    let mut writer =
        pns_acquisition_core::csv_v1::Writer::new(BufWriter::new(file), stage.metadata())
            .map_err(io)?;
    let mut rows = 0u64;
    while let Some(row) = stage.next_row().map_err(CliError::from)? {
        writer
            .write(&raw_sample(&row.imu, row.baro.as_ref(), row.gnss.as_ref()))
            .map_err(io)?;
        rows += 1;
    }
    writer.finish().map_err(io)?;
    eprintln!(
        "pns export: {rows} rows of {} in {shown}",
        args.file.display()
    );
    Ok(0)
}
