//! The three pipeline stages as the socket and in-process transports run
//! them: the same transport-free stages as the iceoryx2 services
//! (`AcquisitionStage`, `HeadingStage`, `NavigationStage`), the same
//! publish order, pacing and time stamps, and the same latency accounting
//! (`ProcessStats`), over any [`Outbox`]/[`Inbox`] pair.
//!
//! Nothing here allocates per sample: messages are `Copy`, histograms are
//! allocated up front.

use super::report::{Latency, StageCpu, StageReport};
use super::rt;
use pns_acquisition::{AcquisitionStage, Speed};
use pns_heading::HeadingStage;
use pns_ipc::clock::monotonic_ns;
use pns_ipc::telemetry::{LatencyHistogram, ProcessStats};
use pns_msgs::{
    Baro, FLAG_END_OF_STREAM, Gnss, Header, Heading, Imu, Message, Nav, Session, Step, process,
};
use pns_navigation::NavigationStage;
use std::time::Duration;

/// A message between stages.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Wire {
    /// `session`.
    Session(Session),
    /// `imu`.
    Imu(Imu),
    /// `baro`.
    Baro(Baro),
    /// `gnss`.
    Gnss(Gnss),
    /// `heading`.
    Heading(Heading),
    /// `steps`.
    Step(Step),
}

/// Why a stage stopped.
#[derive(Debug, thiserror::Error)]
pub enum StageError {
    /// The transport failed.
    #[error("{stage}: {reason}")]
    Transport {
        /// Stage.
        stage: &'static str,
        /// What failed.
        reason: String,
    },
    /// The source failed.
    #[error(transparent)]
    Source(#[from] pns_acquisition::AcquisitionError),
}

/// Where a stage sends.
pub trait Outbox {
    /// Sends, waiting while the receiver is full (lossless).
    fn send(&mut self, message: &Wire) -> Result<(), StageError>;
}

/// Where a stage receives.
pub trait Inbox {
    /// The next message, waiting for it.
    fn recv(&mut self) -> Result<Wire, StageError>;
}

/// Per-topic sequence numbers and publish stamps, as a publisher keeps them.
#[derive(Debug, Default)]
struct Stamper {
    seq: [u64; 9],
}

impl Stamper {
    fn stamp<M: Message>(&mut self, mut m: M, stats: &mut ProcessStats) -> M {
        let index = pns_msgs::Topic::ALL
            .iter()
            .position(|t| *t == M::TOPIC)
            .unwrap_or(0);
        let header = m.header_mut();
        if let Some(seq) = self.seq.get_mut(index) {
            header.seq = *seq;
            *seq += 1;
        }
        header.publish_ns = monotonic_ns();
        stats.published(m.header());
        m
    }
}

/// CPU and wall time from a stage's first input to its end.
struct CpuWindow {
    start: Option<(u64, u64)>,
}

impl CpuWindow {
    fn new() -> Self {
        Self { start: None }
    }

    fn begin(&mut self) {
        if self.start.is_none() {
            self.start = Some((rt::current_thread_cpu_ns().unwrap_or(0), monotonic_ns()));
        }
    }

    fn end(&self, process: &str) -> StageCpu {
        let (cpu0, wall0) = self.start.unwrap_or((0, monotonic_ns()));
        let cpu = rt::current_thread_cpu_ns().unwrap_or(cpu0);
        StageCpu::new(
            process,
            cpu.saturating_sub(cpu0),
            monotonic_ns().saturating_sub(wall0),
        )
    }
}

fn report(stats: &ProcessStats, cpu: StageCpu, hop: Latency) -> StageReport {
    StageReport {
        process: cpu.process.clone(),
        samples_in: stats.samples_in,
        samples_out: stats.samples_out,
        latency: stats.latency().into(),
        hop,
        cpu,
        refused: Vec::new(),
    }
}

/// Streams the source at `speed`, as the acquisition service does: the
/// session first, then per row baro → navigation, gnss → heading and
/// navigation, imu → heading, all stamped with the row's origin time.
pub fn acquisition(
    stage: &mut AcquisitionStage,
    speed: Speed,
    to_heading: &mut impl Outbox,
    to_nav: &mut impl Outbox,
) -> Result<StageReport, StageError> {
    let mut stats = ProcessStats::new(process::ACQUISITION, std::process::id());
    let mut stamper = Stamper::default();
    let mut cpu = CpuWindow::new();
    let start_ns = monotonic_ns();
    let mut first_t: Option<u64> = None;
    let mut last_t = 0;
    while let Some(row) = stage.next_row()? {
        cpu.begin();
        let t0 = match first_t {
            Some(t0) => t0,
            None => {
                let mut session = stage.session();
                session.header.sensor_time_ns = row.t_ns;
                session.header.origin_ns = monotonic_ns();
                let session = stamper.stamp(session, &mut stats);
                to_heading.send(&Wire::Session(session))?;
                to_nav.send(&Wire::Session(session))?;
                first_t = Some(row.t_ns);
                row.t_ns
            }
        };
        if let Speed::Factor(factor) = speed {
            let due = start_ns + ((row.t_ns - t0) as f64 / factor) as u64;
            let now = monotonic_ns();
            if due > now {
                std::thread::sleep(Duration::from_nanos(due - now));
            }
        }
        let origin = monotonic_ns();
        let with_origin = |h: Header| Header {
            origin_ns: origin,
            ..h
        };
        if let Some(mut baro) = row.baro {
            baro.header = with_origin(baro.header);
            to_nav.send(&Wire::Baro(stamper.stamp(baro, &mut stats)))?;
        }
        if let Some(mut gnss) = row.gnss {
            gnss.header = with_origin(gnss.header);
            let gnss = stamper.stamp(gnss, &mut stats);
            to_heading.send(&Wire::Gnss(gnss))?;
            to_nav.send(&Wire::Gnss(gnss))?;
        }
        let mut imu = row.imu;
        imu.header = with_origin(imu.header);
        to_heading.send(&Wire::Imu(stamper.stamp(imu, &mut stats)))?;
        stats.samples_in += 1;
        last_t = row.t_ns;
    }
    let eos = Header {
        sensor_time_ns: last_t,
        origin_ns: monotonic_ns(),
        flags: FLAG_END_OF_STREAM,
        ..Header::default()
    };
    let eos_imu = Imu {
        header: eos,
        ..Imu::default()
    };
    to_heading.send(&Wire::Imu(stamper.stamp(eos_imu, &mut stats)))?;
    Ok(report(
        &stats,
        cpu.end(process::name(process::ACQUISITION)),
        Latency::default(),
    ))
}

/// Heading fusion, as the heading service does it: a step goes out before
/// the heading of the same sample.
pub fn heading(
    stage: &mut HeadingStage,
    input: &mut impl Inbox,
    to_nav: &mut impl Outbox,
) -> Result<StageReport, StageError> {
    let mut stats = ProcessStats::new(process::HEADING, std::process::id());
    let mut stamper = Stamper::default();
    let mut cpu = CpuWindow::new();
    loop {
        match input.recv()? {
            Wire::Session(s) => stage.on_session(&s),
            Wire::Gnss(g) if !g.header.is_end_of_stream() => stage.on_gnss(&g),
            Wire::Imu(imu) => {
                cpu.begin();
                stats.samples_in += 1;
                if imu.header.is_end_of_stream() {
                    let header = Header {
                        flags: FLAG_END_OF_STREAM,
                        ..imu.header
                    };
                    let end = Heading {
                        header,
                        ..Heading::default()
                    };
                    to_nav.send(&Wire::Heading(stamper.stamp(end, &mut stats)))?;
                    break;
                }
                let out = stage.on_imu(&imu);
                if let Some(step) = out.step {
                    to_nav.send(&Wire::Step(stamper.stamp(step, &mut stats)))?;
                }
                to_nav.send(&Wire::Heading(stamper.stamp(out.heading, &mut stats)))?;
            }
            _ => {}
        }
    }
    Ok(report(
        &stats,
        cpu.end(process::name(process::HEADING)),
        Latency::default(),
    ))
}

/// Publish times of the most recent steps, by origin, so that navigation
/// can time the step → solution hop.
struct StepTimes {
    ring: [(u64, u64); 64],
    next: usize,
}

impl StepTimes {
    fn new() -> Self {
        Self {
            ring: [(0, 0); 64],
            next: 0,
        }
    }

    fn remember(&mut self, step: &Step) {
        if let Some(slot) = self.ring.get_mut(self.next % 64) {
            *slot = (step.header.origin_ns, step.header.publish_ns);
        }
        self.next = self.next.wrapping_add(1);
    }

    fn published(&self, origin_ns: u64) -> Option<u64> {
        self.ring
            .iter()
            .find(|(o, p)| *o == origin_ns && *p != 0)
            .map(|(_, p)| *p)
    }
}

/// What navigation does with a solution: stamp, time and keep it.
struct NavSink {
    stats: ProcessStats,
    stamper: Stamper,
    hop: LatencyHistogram,
    steps: StepTimes,
    last: Option<Nav>,
}

impl NavSink {
    fn emit(&mut self, nav: Nav) {
        let nav = self.stamper.stamp(nav, &mut self.stats);
        if let Some(step_ns) = self.steps.published(nav.header.origin_ns) {
            self.hop
                .record(nav.header.publish_ns.saturating_sub(step_ns));
        }
        self.last = Some(nav);
    }
}

/// Navigation, as the navigation service does it: events held until the
/// heading watermark passes them; returns the last solution too.
pub fn navigation(
    stage: &mut NavigationStage,
    input: &mut impl Inbox,
) -> Result<(StageReport, Option<Nav>), StageError> {
    let mut sink = NavSink {
        stats: ProcessStats::new(process::NAVIGATION, std::process::id()),
        stamper: Stamper::default(),
        hop: LatencyHistogram::new(),
        steps: StepTimes::new(),
        last: None,
    };
    let mut cpu = CpuWindow::new();
    loop {
        match input.recv()? {
            Wire::Session(s) => stage.on_session(&s),
            Wire::Gnss(g) if !g.header.is_end_of_stream() => stage.on_gnss(&g),
            Wire::Baro(b) if !b.header.is_end_of_stream() => stage.on_baro(&b),
            Wire::Step(s) if !s.header.is_end_of_stream() => {
                sink.steps.remember(&s);
                stage.on_step(&s, &mut |n| sink.emit(n));
            }
            Wire::Heading(h) => {
                cpu.begin();
                sink.stats.samples_in += 1;
                if h.header.is_end_of_stream() {
                    stage.finish(&mut |n| sink.emit(n));
                    break;
                }
                stage.advance(h.steps_complete_ns, &mut |n| sink.emit(n));
            }
            _ => {}
        }
    }
    let hop = (&sink.hop).into();
    Ok((
        report(
            &sink.stats,
            cpu.end(process::name(process::NAVIGATION)),
            hop,
        ),
        sink.last,
    ))
}
