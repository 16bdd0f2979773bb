//! The command line.

use clap::{Args, Parser, Subcommand, ValueEnum};
use std::path::PathBuf;

pub use crate::args::{ServiceName, SystemArgs};

/// PNS, a pedestrian navigation system: tilt-compensated compass and
/// gyroscope, step-based dead reckoning, GNSS and barometer aiding, as
/// separate processes over iceoryx2.
#[derive(Debug, Parser)]
#[command(name = "pns", version, about, propagate_version = true)]
pub struct Cli {
    /// What to do.
    #[command(subcommand)]
    pub command: Command,
}

/// The subcommands.
#[derive(Debug, Subcommand)]
pub enum Command {
    /// Run the whole system (supervisor + acquisition + heading fusion + navigation).
    Run(RunArgs),
    /// Replay a recording (CSV v1 or .pnsrec) through the pipeline, lossless, as fast as possible.
    Replay(ReplayArgs),
    /// Simulate a walk: writes input.csv (CSV v1), truth.csv and truth-steps.csv.
    Sim(SimArgs),
    /// Print the effective configuration (every knob with its value).
    Config(ConfigArgs),
    /// Run one pipeline process (the supervisor starts these; also for systemd units).
    Service(ServiceArgs),
    /// Personal calibrations written into the user profile (steps, mag, attitude).
    Calibrate(crate::calibrate::CalibrateArgs),
    /// Score PNS against ground truth (`heading`: every azimuth method on the simulator).
    Eval(crate::eval::EvalArgs),
    /// Turn another tool's log (IPIN logfile, any CSV with a mapping) into CSV v1.
    Import(crate::import::ImportArgs),
    /// Print the samples of a live topic, decoded (text or JSON lines).
    Echo(crate::tools::echo::EchoArgs),
    /// Rates, latencies, losses and process states of a live system, refreshed.
    Top(crate::tools::top::TopArgs),
    /// The topics of a live system: `list` (type, publishers, subscribers, rate), `hz TOPIC`.
    Topic(crate::tools::topic::TopicArgs),
    /// One live topic's rate and interval statistics, every second (as `pns topic hz`).
    Hz(crate::tools::topic::HzArgs),
    /// Record every topic of a live system into one .pnsrec file.
    Record(crate::tools::record::RecordArgs),
    /// Export a .pnsrec recording: its input topics as CSV v1, or every topic as MCAP (--format mcap).
    Export(crate::tools::record::ExportArgs),
    /// What a .pnsrec recording holds: topics, layouts, sample counts, duration, size.
    Info(crate::tools::info::InfoArgs),
    /// The JSON Schema of a topic's decoded JSON (pns echo --json, the MCAP export).
    Schema(crate::tools::schema::SchemaArgs),
    /// Plot a run's output directory (track with sigma ellipses, heading, bias, reliability) to PNG and SVG.
    Plot(crate::tools::plot::PlotArgs),
    /// Put a running system's nav, health and heading on the team's Zenoh link (pns/<unit-id>/...).
    Bridge(crate::fleet::bridge::BridgeArgs),
    /// The command post: every unit on the Zenoh link, live (position, sigma, health; lost, offline).
    Fleet(crate::fleet::command_post::FleetArgs),
    /// The team's Zenoh router, for units and command post in client mode (in place of a zenohd).
    Router(crate::fleet::router::RouterArgs),
    /// Latency benchmark: iceoryx2 against Unix sockets and in-process channels.
    Bench(crate::bench::BenchArgs),
    /// Print a shell completion script (bash, zsh, fish) on stdout.
    Completions(crate::manual::CompletionsArgs),
    /// Write the manual pages: pns.1 and one per subcommand (pns-run.1, ...).
    Man(crate::manual::ManArgs),
    /// A process of the benchmark (`pns bench` starts these).
    #[command(hide = true)]
    BenchWorker(crate::bench::BenchWorkerArgs),
}

/// How samples travel when a reader falls behind.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum DeliveryArg {
    /// Lossless for recordings and `--speed max`, live otherwise.
    Auto,
    /// Never block on a slow reader; count what is overwritten.
    Live,
    /// Publishers wait for readers; nothing is lost.
    Lossless,
}

/// `pns run`.
#[derive(Debug, Clone, Args)]
pub struct RunArgs {
    /// Shared options.
    #[command(flatten)]
    pub system: SystemArgs,
    /// Sensor source: sim:stadium | sim:urban | sim:indoor | sim:commute | replay:FILE | recording:FILE.pnsrec | live (IIO + GNSS of [live]).
    #[arg(long, default_value = "sim:stadium")]
    pub source: String,
    /// Seed of the simulator.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Stop after this much sensor time, s.
    #[arg(long, value_name = "S", value_parser = crate::args::seconds)]
    pub duration: Option<f64>,
    /// Pacing: realtime, Nx (e.g. 4x) or max (live sensors pace themselves;
    /// max still makes delivery lossless).
    #[arg(long, default_value = "realtime")]
    pub speed: String,
    /// Output directory (track.csv, track.geojson, summary.json).
    #[arg(long, value_name = "DIR")]
    pub out: Option<PathBuf>,
    /// Write each run into a new folder under DIR named by its UTC start
    /// (20261221T153000Z), point DIR/last at it and keep the newest
    /// [output] keep_runs of them.
    #[arg(long, value_name = "DIR", conflicts_with = "out")]
    pub out_root: Option<PathBuf>,
    /// Run the stages as threads of this process over crossbeam channels.
    #[arg(long)]
    pub in_process: bool,
    /// Delivery mode.
    #[arg(long, value_enum, default_value_t = DeliveryArg::Auto)]
    pub delivery: DeliveryArg,
    /// Also write heading.csv and gnss.csv, and plot the run into the output directory.
    #[arg(long)]
    pub plot: bool,
    /// Print the run's summary (summary.json's content) on stdout instead of the result line.
    #[arg(long)]
    pub json: bool,
    /// Start `pns bridge` too (as [bridge] enabled does): nav, health and
    /// heading on the team's Zenoh link, supervised as the other processes.
    #[arg(long, conflicts_with = "in_process")]
    pub bridge: bool,
    /// The unit's name on the link (default: [bridge] unit_id, else the host name).
    #[arg(long, value_name = "ID")]
    pub unit_id: Option<String>,
    /// The bridge's Zenoh endpoints (default: [bridge.link]).
    #[command(flatten)]
    pub endpoints: crate::fleet::EndpointArgs,
}

/// `pns replay`.
#[derive(Debug, Clone, Args)]
pub struct ReplayArgs {
    /// The recording: CSV v1, or .pnsrec of `pns record` (told apart by its magic).
    pub file: PathBuf,
    /// Output directory.
    #[arg(long, value_name = "DIR")]
    pub out: PathBuf,
    /// Shared options.
    #[command(flatten)]
    pub system: SystemArgs,
    /// Run the stages as threads of this process.
    #[arg(long)]
    pub in_process: bool,
    /// Pacing: max (default), realtime (the recorded speed of a live system) or Nx.
    #[arg(long, default_value = "max")]
    pub speed: String,
    /// Also write heading.csv and gnss.csv, and plot the run.
    #[arg(long)]
    pub plot: bool,
    /// Print the run's summary (summary.json's content) on stdout instead of the result line.
    #[arg(long)]
    pub json: bool,
}

/// `pns sim`.
#[derive(Debug, Clone, Args)]
pub struct SimArgs {
    /// stadium, urban, indoor or commute (urban without a calibration turn,
    /// GNSS positions only).
    #[arg(long)]
    pub scenario: String,
    /// Output directory.
    #[arg(long, value_name = "DIR")]
    pub out: PathBuf,
    /// Seed.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Stop after this much sensor time, s.
    #[arg(long, value_name = "S", value_parser = crate::args::seconds)]
    pub duration: Option<f64>,
    /// Configuration file ([sim] section).
    #[arg(long, value_name = "FILE")]
    pub config: Option<PathBuf>,
}

/// `pns config`.
#[derive(Debug, Clone, Args)]
pub struct ConfigArgs {
    /// Configuration file (default: the built-in one).
    #[arg(long, value_name = "FILE")]
    pub config: Option<PathBuf>,
}

/// `pns service`.
#[derive(Debug, Clone, Args)]
pub struct ServiceArgs {
    /// Which process.
    #[arg(value_enum)]
    pub name: ServiceName,
    /// Shared options.
    #[command(flatten)]
    pub system: SystemArgs,
    /// Delivery mode the supervisor chose.
    #[arg(long, value_enum, default_value_t = DeliveryArg::Live)]
    pub delivery: DeliveryArg,
    /// Acquisition: sensor source.
    #[arg(long, default_value = "sim:stadium")]
    pub source: String,
    /// Acquisition: simulator seed.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Acquisition: stop after this much sensor time, s.
    #[arg(long, value_name = "S", value_parser = crate::args::seconds)]
    pub duration: Option<f64>,
    /// Acquisition: pacing.
    #[arg(long, default_value = "realtime")]
    pub speed: String,
    /// Output directory (navigation: the track; acquisition: rejected rows).
    #[arg(long, value_name = "DIR")]
    pub out: Option<PathBuf>,
    /// Started by a supervisor: wait for it at start and at the end.
    #[arg(long)]
    pub supervised: bool,
    /// The run follows a clock (the supervisor says so): inputs have deadlines.
    #[arg(long)]
    pub paced: bool,
    /// A restart: carry on from this resume file (the supervisor writes it).
    #[arg(long, value_name = "FILE")]
    pub resume: Option<PathBuf>,
    /// Navigation: also write heading.csv and gnss.csv into --out.
    #[arg(long)]
    pub extras: bool,
}
