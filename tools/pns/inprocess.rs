//! The same stages as the multi-process system, as threads of one process
//! over bounded crossbeam channels (blocking sends: lossless). Used by
//! tests and as the benchmark baseline; on the same input it writes the
//! same track as the multi-process system.

use crossbeam_channel::{Receiver, Sender, bounded};
use pns_acquisition::{AcquisitionError, AcquisitionStage, SourceSpec};
use pns_config::PnsConfig;
use pns_formats::{LatencySummary, ProcessSummary, StateSpan, Summary, TrackWriter};
use pns_heading::HeadingStage;
use pns_ipc::clock::monotonic_ns;
use pns_ipc::telemetry::ProcessStats;
use pns_msgs::{
    Baro, FLAG_END_OF_STREAM, Gnss, Header, Heading, Imu, Message, Nav, Session, Step, process,
};
use pns_navigation::NavigationStage;
use std::path::Path;

/// Why an in-process run failed.
#[derive(Debug, thiserror::Error)]
pub enum InProcessError {
    /// The source failed.
    #[error(transparent)]
    Source(#[from] AcquisitionError),
    /// A stage's settings are invalid.
    #[error("{0}")]
    Settings(String),
    /// An output file failed.
    #[error("{0}")]
    Io(#[from] std::io::Error),
    /// A stage thread panicked or a channel broke.
    #[error("in-process pipeline: {0}")]
    Pipeline(&'static str),
}

/// Channel capacity between stages, in messages.
const CHANNEL: usize = 1024;

enum HeadingIn {
    Session(Session),
    Gnss(Gnss),
    Imu(Imu),
}

enum NavIn {
    Session(Session),
    Gnss(Gnss),
    Baro(Baro),
    Step(Step),
    Heading(Heading),
}

/// Stamps the publish time and counts the sample, as a publisher would.
fn stamp<M: Message>(mut m: M, stats: &mut ProcessStats) -> M {
    m.header_mut().publish_ns = monotonic_ns();
    stats.published(m.header());
    m
}

fn acquisition(
    mut stage: AcquisitionStage,
    heading: Sender<HeadingIn>,
    nav: Sender<NavIn>,
) -> Result<(ProcessStats, AcquisitionStage), InProcessError> {
    let mut stats = ProcessStats::new(process::ACQUISITION, std::process::id());
    let broken = || InProcessError::Pipeline("acquisition: downstream stopped");
    let mut first = true;
    let mut last_t = 0;
    while let Some(row) = stage.next_row()? {
        let origin = monotonic_ns();
        if first {
            first = false;
            let mut session = stage.session();
            session.header.sensor_time_ns = row.t_ns;
            session.header.origin_ns = origin;
            heading
                .send(HeadingIn::Session(session))
                .map_err(|_| broken())?;
            nav.send(NavIn::Session(session)).map_err(|_| broken())?;
        }
        let origin_of = |h: Header| Header {
            origin_ns: origin,
            ..h
        };
        if let Some(mut b) = row.baro {
            b.header = origin_of(b.header);
            nav.send(NavIn::Baro(stamp(b, &mut stats)))
                .map_err(|_| broken())?;
        }
        if let Some(mut g) = row.gnss {
            g.header = origin_of(g.header);
            let g = stamp(g, &mut stats);
            heading.send(HeadingIn::Gnss(g)).map_err(|_| broken())?;
            nav.send(NavIn::Gnss(g)).map_err(|_| broken())?;
        }
        let mut imu = row.imu;
        imu.header = origin_of(imu.header);
        heading
            .send(HeadingIn::Imu(stamp(imu, &mut stats)))
            .map_err(|_| broken())?;
        stats.samples_in += 1;
        last_t = row.t_ns;
    }
    let eos = Header {
        sensor_time_ns: last_t,
        origin_ns: monotonic_ns(),
        flags: FLAG_END_OF_STREAM,
        ..Header::default()
    };
    heading
        .send(HeadingIn::Imu(Imu {
            header: eos,
            ..Imu::default()
        }))
        .map_err(|_| broken())?;
    stats.rows_rejected = stage.rows_rejected();
    stats.last_sensor_time_ns = last_t;
    Ok((stats, stage))
}

fn heading(
    mut stage: HeadingStage,
    input: Receiver<HeadingIn>,
    nav: Sender<NavIn>,
) -> Result<ProcessStats, InProcessError> {
    let mut stats = ProcessStats::new(process::HEADING, std::process::id());
    let broken = || InProcessError::Pipeline("heading: navigation stopped");
    for message in input {
        match message {
            HeadingIn::Session(s) => stage.on_session(&s),
            HeadingIn::Gnss(g) => stage.on_gnss(&g),
            HeadingIn::Imu(imu) => {
                stats.samples_in += 1;
                if imu.header.is_end_of_stream() {
                    let end = Heading {
                        header: imu.header,
                        ..Heading::default()
                    };
                    nav.send(NavIn::Heading(end)).map_err(|_| broken())?;
                    return Ok(stats);
                }
                let out = stage.on_imu(&imu);
                if let Some(step) = out.step {
                    nav.send(NavIn::Step(stamp(step, &mut stats)))
                        .map_err(|_| broken())?;
                }
                nav.send(NavIn::Heading(stamp(out.heading, &mut stats)))
                    .map_err(|_| broken())?;
            }
        }
    }
    Err(InProcessError::Pipeline(
        "heading: input ended without end of stream",
    ))
}

fn navigation(
    mut stage: NavigationStage,
    input: Receiver<NavIn>,
    out: &Path,
    extras: bool,
) -> Result<(ProcessStats, Option<Nav>), InProcessError> {
    let mut stats = ProcessStats::new(process::NAVIGATION, std::process::id());
    let mut extras = if extras {
        Some(pns_navigation::ExtrasWriter::create(out)?)
    } else {
        None
    };
    let mut track: Option<TrackWriter> = None;
    let mut last: Option<Nav> = None;
    let mut io_error: Option<std::io::Error> = None;
    let mut emit = |nav: Nav,
                    track: &mut Option<TrackWriter>,
                    extras: &mut Option<pns_navigation::ExtrasWriter>,
                    stats: &mut ProcessStats| {
        if track.is_none() {
            match TrackWriter::create(out, false) {
                Ok(w) => *track = Some(w),
                Err(e) => {
                    io_error.get_or_insert(e);
                }
            }
        }
        if let Some(w) = track.as_mut()
            && let Err(e) = w.write(&nav)
        {
            io_error.get_or_insert(e);
        }
        if let Some(x) = extras.as_mut() {
            x.on_nav(&nav);
        }
        last = Some(stamp(nav, stats));
    };
    for message in input {
        match message {
            NavIn::Session(s) => {
                stage.on_session(&s);
                if track.is_none() {
                    let geodetic =
                        s.reference_lat_deg.is_finite() && s.reference_lon_deg.is_finite();
                    track = Some(TrackWriter::create(out, geodetic)?);
                }
            }
            NavIn::Gnss(g) => {
                stage.on_gnss(&g);
                if let Some(x) = extras.as_mut() {
                    x.on_gnss(&g, stage.navigator().reference());
                }
            }
            NavIn::Baro(b) => stage.on_baro(&b),
            NavIn::Step(s) => {
                stage.on_step(&s, &mut |n| emit(n, &mut track, &mut extras, &mut stats))
            }
            NavIn::Heading(h) => {
                stats.samples_in += 1;
                if h.header.is_end_of_stream() {
                    stage.finish(&mut |n| emit(n, &mut track, &mut extras, &mut stats));
                    if track.is_none() {
                        track = Some(TrackWriter::create(out, false)?);
                    }
                    if let Some(w) = track.take() {
                        w.finish()?;
                    }
                    if let Some(e) = io_error {
                        return Err(e.into());
                    }
                    if let Some(x) = extras.take() {
                        x.finish()?;
                    }
                    return Ok((stats, last));
                }
                if let Some(x) = extras.as_mut() {
                    x.on_heading(&h);
                }
                stats.last_sensor_time_ns = h.header.sensor_time_ns;
                stage.advance(h.steps_complete_ns, &mut |n| {
                    emit(n, &mut track, &mut extras, &mut stats)
                });
            }
        }
    }
    Err(InProcessError::Pipeline(
        "navigation: input ended without end of stream",
    ))
}

fn process_summary(stats: &ProcessStats) -> ProcessSummary {
    let p = stats.latency();
    let us = |ns: u64| ns as f64 / 1000.0;
    ProcessSummary {
        pid: std::process::id(),
        pids: vec![std::process::id()],
        final_state: "finished".to_owned(),
        states: vec![StateSpan {
            t_s: 0.0,
            state: "ok".to_owned(),
        }],
        samples_in: stats.samples_in,
        samples_out: stats.samples_out,
        samples_dropped: stats.samples_dropped,
        latency: LatencySummary {
            count: p.count,
            p50_us: us(p.p50_ns),
            p99_us: us(p.p99_ns),
            p999_us: us(p.p999_ns),
            max_us: us(p.max_ns),
        },
        ..ProcessSummary::default()
    }
}

/// Runs the pipeline on `source` and writes `track.csv`, `track.geojson`
/// and `summary.json` into `out`.
pub fn run(
    config: &PnsConfig,
    source: &SourceSpec,
    duration_s: Option<f64>,
    out: &Path,
) -> Result<Summary, InProcessError> {
    run_with_extras(config, source, duration_s, out, false)
}

/// [`run`], also writing `heading.csv` and `gnss.csv` when `extras`
/// (what `pns run --plot` plots).
pub fn run_with_extras(
    config: &PnsConfig,
    source: &SourceSpec,
    duration_s: Option<f64>,
    out: &Path,
    extras: bool,
) -> Result<Summary, InProcessError> {
    let wall = std::time::Instant::now();
    let acquisition_stage = AcquisitionStage::open(source, config, duration_s)?;
    let heading_stage =
        HeadingStage::new(config.heading).map_err(|e| InProcessError::Settings(e.to_string()))?;
    let nav_stage = NavigationStage::new(config.navigation)
        .map_err(|e| InProcessError::Settings(e.to_string()))?;
    let (to_heading, heading_in) = bounded(CHANNEL);
    let (to_nav, nav_in) = bounded(CHANNEL);
    let to_nav_from_acquisition = to_nav.clone();
    let (acq, head, nav) = std::thread::scope(|scope| {
        let acq = scope
            .spawn(move || acquisition(acquisition_stage, to_heading, to_nav_from_acquisition));
        let head = scope.spawn(move || heading(heading_stage, heading_in, to_nav));
        let nav = scope.spawn(move || navigation(nav_stage, nav_in, out, extras));
        (acq.join(), head.join(), nav.join())
    });
    // Upstream first: a source error is the cause of the downstream ones.
    let panicked = |_| InProcessError::Pipeline("a stage thread panicked");
    let (acq_stats, stage) = acq.map_err(panicked)??;
    let head_stats = head.map_err(panicked)??;
    let (nav_stats, last) = nav.map_err(panicked)??;
    stage.write_rejected_rows(out);

    let mut summary = Summary {
        format: Summary::FORMAT.to_owned(),
        source: source.describe(),
        pipeline: "in-process".to_owned(),
        delivery: "lossless".to_owned(),
        samples_in: acq_stats.samples_in,
        rows_rejected: stage.rows_rejected(),
        rejected_rows: stage.rejected_rows(),
        duration_s: stage.span_ns() as f64 * 1e-9,
        wall_time_s: wall.elapsed().as_secs_f64(),
        ..Summary::default()
    };
    if let Some(nav) = last {
        summary.take_last_nav(&nav);
    }
    for (p, stats) in [
        (process::ACQUISITION, &acq_stats),
        (process::HEADING, &head_stats),
        (process::NAVIGATION, &nav_stats),
    ] {
        let entry = process_summary(stats);
        summary
            .latency
            .insert(process::name(p).to_owned(), entry.latency);
        summary.samples_dropped += entry.samples_dropped;
        summary.processes.insert(process::name(p).to_owned(), entry);
    }
    summary.write(out)?;
    Ok(summary)
}
