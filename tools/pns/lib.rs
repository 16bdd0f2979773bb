//! The `pns` command line: every tool of the system behind one binary.
//!
//! `pns run` is the supervisor of a multi-process system (it starts
//! `pns service acquisition|heading|navigation` as children) or, with
//! `--in-process`, the same stages as threads over crossbeam channels.

pub mod args;
pub mod bench;
pub mod calibrate;
pub mod calibrate_heading;
pub mod cli;
pub mod eval;
pub mod fleet;
pub mod heading_eval;
pub mod heading_stats;
pub mod import;
pub mod inprocess;
mod journal;
mod launch;
pub mod manual;
pub mod nav_eval;
pub mod progress;
pub mod run_dirs;
pub mod tools;

use cli::{
    Cli, Command, ConfigArgs, DeliveryArg, ReplayArgs, RunArgs, ServiceArgs, ServiceName, SimArgs,
    SystemArgs,
};
use pns_acquisition::{SourceSpec, Speed};
use pns_config::LoadedConfig;
use pns_ipc::{Delivery, Domain, ipc, load_iceoryx2_config};
use std::path::{Path, PathBuf};
use std::time::Duration;

/// A command failed; the message names the file, topic or setting.
#[derive(Debug, thiserror::Error)]
#[error("{0}")]
pub struct CliError(pub String);

impl CliError {
    fn from<E: std::fmt::Display>(e: E) -> Self {
        CliError(e.to_string())
    }
}

/// Initialises logging to stderr (`RUST_LOG` overrides the default:
/// information, or with `quiet` warnings only). Into systemd's journal
/// (stderr is the stream `JOURNAL_STREAM` names) a line has no time stamp
/// of its own (the journal's is the one), no colours, and the syslog
/// priority in front (`<4>` for a warning) for `journalctl -p`.
pub fn init_logging(quiet: bool) {
    let default = if quiet { "warn" } else { "info,iceoryx2=warn" };
    let filter = tracing_subscriber::EnvFilter::try_from_default_env()
        .unwrap_or_else(|_| tracing_subscriber::EnvFilter::new(default));
    if journal::stderr_is_journal() {
        let format = tracing_subscriber::fmt::format()
            .without_time()
            .with_target(false)
            .with_ansi(false);
        let _ = tracing_subscriber::fmt()
            .with_env_filter(filter)
            .with_ansi(false)
            .with_writer(std::io::stderr)
            .event_format(journal::WithPriority(format))
            .try_init();
        return;
    }
    use std::io::IsTerminal as _;
    let _ = tracing_subscriber::fmt()
        .with_env_filter(filter)
        .with_ansi(std::io::stderr().is_terminal())
        .with_writer(std::io::stderr)
        .with_target(false)
        .try_init();
}

/// Runs a parsed command line; the process exit code on success.
pub fn execute(cli: Cli) -> Result<i32, CliError> {
    match cli.command {
        Command::Run(args) => run(&args),
        Command::Replay(args) => replay(&args),
        Command::Sim(args) => sim(&args),
        Command::Config(args) => config(&args),
        Command::Service(args) => service(&args),
        Command::Calibrate(args) => calibrate::run(&args),
        Command::Eval(args) => eval::run(&args),
        Command::Import(args) => import::run(&args),
        Command::Echo(args) => tools::echo::run(&args),
        Command::Top(args) => tools::top::run(&args),
        Command::Topic(args) => tools::topic::run(&args),
        Command::Hz(args) => tools::topic::hz(&args),
        Command::Record(args) => tools::record::run(&args),
        Command::Export(args) => tools::record::export(&args),
        Command::Info(args) => tools::info::run(&args),
        Command::Schema(args) => tools::schema::run(&args),
        Command::Plot(args) => tools::plot::run(&args),
        Command::Bench(args) => bench::run(&args),
        Command::Completions(args) => manual::completions(&args),
        Command::Man(args) => manual::man(&args),
        Command::Bridge(args) => fleet::bridge::run(&args),
        Command::Fleet(args) => fleet::command_post::run(&args),
        Command::Router(args) => fleet::router::run(&args),
        Command::BenchWorker(args) => bench::worker(&args),
    }
}

/// The configuration and IPC domain of a system.
pub struct System {
    /// Settings and where they came from.
    pub loaded: LoadedConfig,
    /// The iceoryx2 domain.
    pub domain: Domain,
}

/// Loads the configuration and builds the domain; CLI flags win over the file.
pub fn system(args: &SystemArgs, delivery: Delivery) -> Result<System, CliError> {
    let mut loaded =
        LoadedConfig::load_with_profile(args.config.as_deref(), args.profile.as_deref())
            .map_err(CliError::from)?;
    if let Some(prefix) = &args.prefix {
        loaded.config.ipc.service_prefix = prefix.clone();
    }
    if let Some(domain) = &args.domain {
        loaded.config.ipc.domain = domain.clone();
    }
    apply_output_modes(&loaded.config);
    let ipc_settings = &loaded.config.ipc;
    let iceoryx2 = load_iceoryx2_config(
        loaded.iceoryx2_config_path().as_deref(),
        Some(ipc_settings.domain.as_str()),
    )
    .map_err(CliError::from)?;
    let domain = Domain::new(
        iceoryx2,
        &ipc_settings.service_prefix,
        delivery,
        Duration::from_millis(ipc_settings.lossless_budget_ms),
    )
    .map_err(CliError::from)?
    .with_wakeup(wakeup_mode(ipc_settings.wakeup));
    Ok(System { loaded, domain })
}

/// `[output]`: the modes of every output file and directory this process
/// creates from now on (children load the same configuration and do the same).
pub fn apply_output_modes(config: &pns_config::PnsConfig) {
    pns_formats::output::set_modes(
        config.output.file_mode_bits(),
        config.output.dir_mode_bits(),
    );
}

/// `[ipc] wakeup` as the IPC crate names it.
pub fn wakeup_mode(wakeup: pns_config::Wakeup) -> pns_ipc::wakeup::WakeupMode {
    match wakeup {
        pns_config::Wakeup::Futex => pns_ipc::wakeup::WakeupMode::Futex,
        pns_config::Wakeup::Event => pns_ipc::wakeup::WakeupMode::Event,
    }
}

fn delivery_for(arg: DeliveryArg, source: &SourceSpec, speed: Speed) -> Delivery {
    match arg {
        DeliveryArg::Live => Delivery::Live,
        DeliveryArg::Lossless => Delivery::Lossless,
        DeliveryArg::Auto if source.is_recording() || speed == Speed::Max => Delivery::Lossless,
        DeliveryArg::Auto => Delivery::Live,
    }
}

fn prepare_out(dir: &Path) -> Result<(), CliError> {
    pns_formats::output::create_dir_all(dir)
        .map_err(|e| CliError(format!("{}: {e}", dir.display())))
}

fn default_out(source: &SourceSpec) -> PathBuf {
    let name = match source {
        SourceSpec::Sim { scenario, .. } => scenario.to_string(),
        SourceSpec::Replay { path } | SourceSpec::Recording { path } => path
            .file_stem()
            .map_or_else(|| "replay".to_owned(), |s| s.to_string_lossy().into_owned()),
        SourceSpec::Live => "live".to_owned(),
    };
    PathBuf::from("out").join(name)
}

fn run(args: &RunArgs) -> Result<i32, CliError> {
    let source = SourceSpec::parse(&args.source, args.seed).map_err(CliError::from)?;
    // Before anything starts: a directory or a device is refused here, not
    // in a child process (the acquisition stage checks again, and logs
    // when it waits on a FIFO's writer).
    source.check_input().map_err(CliError::from)?;
    let speed = Speed::parse(&args.speed).map_err(CliError)?;
    let delivery = delivery_for(args.delivery, &source, speed);
    // The configuration first: it says the output directory's mode.
    let system = system(&args.system, delivery)?;
    let out = match &args.out_root {
        // A new folder per run under the root; the oldest beyond keep_runs go.
        Some(root) => run_dirs::new_run(root, system.loaded.config.output.keep_runs)?,
        None => args.out.clone().unwrap_or_else(|| default_out(&source)),
    };
    prepare_out(&out)?;
    tools::plot::remove_earlier_plots(&out)?;
    let progress = pns_ipc::Progress::new();
    let bar = progress::RunBar::start(
        &source,
        speed,
        args.duration,
        system.loaded.config.sim.rate_hz,
        &progress,
    );
    let watched = bar.as_ref().map(|_| progress.clone());
    if args.in_process && system.loaded.config.bridge.enabled {
        tracing::warn!(
            "[bridge] enabled, but an in-process run has no topics to bridge: no bridge"
        );
    }
    let summary = if args.in_process {
        let result = inprocess::run_watched(
            &system.loaded.config,
            &source,
            args.duration,
            &out,
            args.plot,
            watched,
        );
        drop(bar);
        match result {
            Ok(summary) => summary,
            // A bug, not the user's input: the run failed (as a panicking
            // process fails a multi-process run), not a usage error.
            Err(e @ inprocess::InProcessError::Panicked { .. }) => {
                eprintln!("pns: {e}");
                return Ok(1);
            }
            Err(e) => return Err(CliError::from(e)),
        }
    } else {
        apply_rt("supervisor", &system.loaded.config)?;
        pns_ipc::catch_termination();
        let outcome = launch::supervise(&system, args, &source, delivery, &out, watched);
        drop(bar);
        let outcome = outcome?;
        if let Some(failure) = &outcome.failure {
            // A user's stop (Ctrl-C, SIGTERM) is what they asked for, not
            // an error; it still exits 1 (the run did not finish).
            if failure == pns_supervisor::STOPPED_BY_REQUEST {
                tracing::info!("{failure}");
            } else {
                tracing::error!("{failure}");
            }
            report(&outcome.summary, &out, args.json)?;
            // A process that refused its input (exit 2) makes the run a usage error too.
            let bad_input = outcome
                .summary
                .processes
                .values()
                .any(|p| p.exit_code == Some(2));
            return Ok(if bad_input { 2 } else { 1 });
        }
        outcome.summary
    };
    report(&summary, &out, args.json)?;
    nothing_usable(&source, &summary)?;
    if args.plot {
        let written = tools::plot::plot_dir(&out, None)?;
        eprintln!("pns: plots {}", written.join(", "));
    }
    Ok(0)
}

/// A recording of which not one sample could be used is bad input: the
/// run wrote its (empty) outputs, and says so with exit status 2.
fn nothing_usable(source: &SourceSpec, summary: &pns_formats::Summary) -> Result<(), CliError> {
    let (SourceSpec::Replay { path } | SourceSpec::Recording { path }) = source else {
        return Ok(());
    };
    if summary.samples_in > 0 {
        return Ok(());
    }
    let first = summary
        .rejected_rows
        .first()
        .map_or_else(String::new, |row| format!(" (the first: {row})"));
    Err(CliError(format!(
        "{}: nothing usable: no sample read, {} rows rejected{first}",
        path.display(),
        summary.rows_rejected
    )))
}

/// The run's result on stdout: one line, or with `json` the summary
/// (summary.json's content, byte for byte).
fn report(summary: &pns_formats::Summary, out: &Path, json: bool) -> Result<(), CliError> {
    if json {
        let text = serde_json::to_string_pretty(summary).map_err(CliError::from)?;
        println!("{text}");
    } else {
        println!("{}", result_line(summary, out));
    }
    Ok(())
}

/// `x` for a one-decimal display: no "-0.0".
fn tidy(x: f64) -> f64 {
    if x.abs() < 0.05 { 0.0 } else { x }
}

/// `pns: 16 steps (16 on the spot, the calibration turn), 0.0 m, end at …`.
pub fn result_line(summary: &pns_formats::Summary, out: &Path) -> String {
    let steps = match summary.steps_on_spot {
        0 => format!("{} steps", summary.steps),
        n if summary.calibration.source == "turn" => {
            format!(
                "{} steps ({n} on the spot, the calibration turn)",
                summary.steps
            )
        }
        n => format!("{} steps ({n} on the spot)", summary.steps),
    };
    format!(
        "pns: {steps}, {:.1} m, end at E {:.1} m N {:.1} m; {} samples in, {} dropped, {} rows rejected, {} fields ignored; wrote {}",
        tidy(summary.distance_m),
        tidy(summary.end_east_m),
        tidy(summary.end_north_m),
        summary.samples_in,
        summary.samples_dropped,
        summary.rows_rejected,
        summary.fields_ignored,
        out.display()
    )
}

fn replay(args: &ReplayArgs) -> Result<i32, CliError> {
    // A replay reads the recording to its end, a .pnsrec several times
    // over, and tells the two apart by the first bytes: a regular file only.
    pns_acquisition::check_input_file(&args.file, "a CSV v1 or .pnsrec file", false)
        .map_err(CliError::from)?;
    // A .pnsrec goes through the recording source, anything else is CSV v1.
    let kind = if pns_acquisition::is_recording_file(&args.file) {
        "recording"
    } else {
        "replay"
    };
    let run_args = RunArgs {
        system: args.system.clone(),
        source: format!("{kind}:{}", args.file.display()),
        seed: 0,
        duration: None,
        speed: args.speed.clone(),
        out: Some(args.out.clone()),
        out_root: None,
        in_process: args.in_process,
        delivery: DeliveryArg::Lossless,
        plot: args.plot,
        json: args.json,
        bridge: false,
        unit_id: None,
        endpoints: fleet::EndpointArgs::default(),
    };
    run(&run_args)
}

fn sim(args: &SimArgs) -> Result<i32, CliError> {
    let loaded = LoadedConfig::load(args.config.as_deref()).map_err(CliError::from)?;
    apply_output_modes(&loaded.config);
    let scenario: pns_sim::Scenario = args.scenario.parse().map_err(CliError::from)?;
    let rows = write_sim(
        scenario,
        &loaded.config.sim,
        args.seed,
        args.duration,
        &args.out,
    )?;
    eprintln!(
        "pns sim: {rows} samples of {scenario} (seed {}) in {}",
        args.seed,
        args.out.display()
    );
    Ok(0)
}

/// Simulates `scenario` (seed `seed`, at most `duration` s) into `out`:
/// `input.csv` (CSV v1) and its truth (`truth.csv`, `truth-steps.csv`);
/// returns the rows written.
pub fn write_sim(
    scenario: pns_sim::Scenario,
    settings: &pns_sim::SimSettings,
    seed: u64,
    duration: Option<f64>,
    out: &Path,
) -> Result<u64, CliError> {
    let sim = pns_sim::Simulator::new(scenario, settings, seed).map_err(CliError::from)?;
    prepare_out(out)?;
    let create = |name: &str| {
        let path = out.join(name);
        pns_formats::output::create_file(&path)
            .map(std::io::BufWriter::new)
            .map_err(|e| CliError(format!("{}: {e}", path.display())))
    };
    let io = |e: std::io::Error| CliError(format!("{}: {e}", out.display()));
    let mut input =
        pns_acquisition_core::csv_v1::Writer::new(create("input.csv")?, &sim.metadata())
            .map_err(io)?;
    let mut truth = sim.truth_writer(create("truth.csv")?, create("truth-steps.csv")?);
    let limit_ns = duration.map(|d| (d.max(0.0) * 1e9) as u64);
    let mut rows = 0u64;
    for output in sim {
        if limit_ns.is_some_and(|l| output.sample.t_ns > l) {
            break;
        }
        input.write(&output.sample).map_err(io)?;
        truth.push(&output).map_err(io)?;
        rows += 1;
    }
    input.finish().map_err(io)?;
    truth.finish().map_err(io)?;
    Ok(rows)
}

fn config(args: &ConfigArgs) -> Result<i32, CliError> {
    let loaded = LoadedConfig::load(args.config.as_deref()).map_err(CliError::from)?;
    print!("{}", loaded.config.to_toml());
    Ok(0)
}

/// Applies `[rt.<process>]` to this process at start-up (before any thread
/// or IPC port exists); with `rt.required` a refused setting is fatal.
fn apply_rt(process: &str, config: &pns_config::PnsConfig) -> Result<(), CliError> {
    let Some(settings) = config.rt.for_process(process) else {
        return Ok(());
    };
    pns_rt::apply_at_start(process, settings, config.rt.required).map_err(CliError::from)
}

/// `pns service`: one pipeline process.
/// First thing in a process the supervisor may start: termination
/// requests become a flag the loops see (iceoryx2's handler), and a
/// supervised one never outlives its supervisor.
pub(crate) fn start_process(supervised: bool) {
    pns_ipc::catch_termination();
    if supervised {
        let _ = nix::sys::prctl::set_pdeathsig(nix::sys::signal::Signal::SIGTERM);
    }
}

pub(crate) fn service(args: &ServiceArgs) -> Result<i32, CliError> {
    start_process(args.supervised);
    let delivery = match args.delivery {
        DeliveryArg::Lossless => Delivery::Lossless,
        _ => Delivery::Live,
    };
    let system = system(&args.system, delivery)?;
    let config = &system.loaded.config;
    let domain = &system.domain;
    apply_rt(args.name.as_str(), config)?;
    let resume = match &args.resume {
        Some(path) => pns_formats::Resume::read(path).map_err(CliError::from)?,
        None => pns_formats::Resume::default(),
    };
    // Fault injection for the supervisor's tests (FAILPOINTS=heading-start=panic).
    fail::fail_point!(args.name.start_failpoint(), |_| Ok(EXIT_INJECTED_FAULT));
    match args.name {
        ServiceName::Acquisition => {
            let options = pns_acquisition::RunOptions {
                source: SourceSpec::parse(&args.source, args.seed).map_err(CliError::from)?,
                speed: Speed::parse(&args.speed).map_err(CliError)?,
                duration_s: args.duration,
                supervised: args.supervised,
                out_dir: args.out.clone(),
                resume_after_ns: resume.after_sensor_ns,
            };
            pns_acquisition::run::<ipc::Service>(domain, config, &options)
                .map_err(CliError::from)?;
        }
        ServiceName::Heading => {
            let options = pns_heading::RunOptions {
                supervised: args.supervised,
                paced: args.paced,
                resume: resume.heading,
                after_input_seq: resume.after_input_seq,
            };
            pns_heading::run::<ipc::Service>(domain, config, &options).map_err(CliError::from)?;
        }
        ServiceName::Navigation => {
            let options = pns_navigation::RunOptions {
                out_dir: args.out.clone(),
                supervised: args.supervised,
                paced: args.paced,
                resume: resume.navigation,
                after_input_seq: resume.after_input_seq,
                extras: args.extras,
            };
            pns_navigation::run::<ipc::Service>(domain, config, &options)
                .map_err(CliError::from)?;
        }
    }
    Ok(0)
}

/// Exit status of a process stopped by an injected fault (a crash).
const EXIT_INJECTED_FAULT: i32 = 3;
