//! The three pipeline stages as the socket and in-process transports of
//! the benchmark run them: the services' own drivers
//! (`AcquisitionDriver`, `HeadingDriver`, `NavigationDriver`, run by
//! [`pns_ipc::driver::drive`]) over one ordered stream of [`Wire`]
//! messages per stage, split into per-topic inboxes as it is read.
//!
//! Nothing here allocates per sample: messages are `Copy`, queues and
//! histograms are allocated up front.

use super::report::{Latency, StageBreakdown, StageCpu, StageReport};
use super::rt;
use pns_acquisition::{AcquisitionDriver, AcquisitionPorts, AcquisitionStage, Speed};
use pns_heading::{HeadingDriver, HeadingPorts, HeadingStage};
use pns_ipc::PublishError;
use pns_ipc::clock::monotonic_ns;
use pns_ipc::driver::{Direct, Inbox, Outbox, Outcome, SendCount, Stage, drive};
use pns_ipc::telemetry::{LatencyHistogram, ProcessStats};
use pns_msgs::{Baro, Gnss, Heading, Imu, Message, Nav, Session, Step, process};
use pns_navigation::{NavigationDriver, NavigationInputs, NavigationStage, Output};
use std::cell::RefCell;
use std::collections::VecDeque;
use std::rc::Rc;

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

/// A sample type that travels as a [`Wire`] message.
pub trait OnWire: Message {
    /// Wrapped.
    fn wrap(self) -> Wire;
    /// Unwrapped, when it is one of these.
    fn unwrap_from(wire: &Wire) -> Option<Self>;
}

macro_rules! on_wire {
    ($ty:ty, $variant:ident) => {
        impl OnWire for $ty {
            fn wrap(self) -> Wire {
                Wire::$variant(self)
            }
            fn unwrap_from(wire: &Wire) -> Option<Self> {
                match wire {
                    Wire::$variant(m) => Some(*m),
                    _ => None,
                }
            }
        }
    };
}

on_wire!(Session, Session);
on_wire!(Imu, Imu);
on_wire!(Baro, Baro);
on_wire!(Gnss, Gnss);
on_wire!(Heading, Heading);
on_wire!(Step, Step);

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
    /// The stage failed (source, settings, start).
    #[error("{0}")]
    Stage(String),
}

/// Where a stage's stream of messages goes.
pub trait WireOut {
    /// Sends, waiting while the receiver is full (lossless).
    fn send(&mut self, message: &Wire) -> Result<(), StageError>;
}

/// Where a stage's stream of messages comes from.
pub trait WireIn {
    /// The next message, waiting for it.
    fn recv(&mut self) -> Result<Wire, StageError>;
}

/// Messages read from the stream ahead of the topic asked for.
const QUEUED: usize = 4096;

/// CPU time, wake-ups and wall time from a stage's first input to its end.
#[derive(Default)]
struct CpuWindow {
    start: Option<(u64, u64, Option<u64>)>,
}

impl CpuWindow {
    fn begin(&mut self) {
        if self.start.is_none() {
            self.start = Some((
                rt::current_thread_cpu_ns().unwrap_or(0),
                monotonic_ns(),
                rt::current_thread_wakeups(),
            ));
        }
    }

    fn end(&self, process: &str) -> (StageCpu, Option<u64>) {
        let (cpu0, wall0, wakeups0) = self.start.unwrap_or((0, monotonic_ns(), None));
        let cpu = rt::current_thread_cpu_ns().unwrap_or(cpu0);
        let wakeups = wakeups0
            .zip(rt::current_thread_wakeups())
            .map(|(w0, w1)| w1.saturating_sub(w0));
        let cpu = StageCpu::new(
            process,
            cpu.saturating_sub(cpu0),
            monotonic_ns().saturating_sub(wall0),
        );
        (cpu, wakeups)
    }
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

/// One stage's input stream, read on demand and queued by topic.
struct Demux<R> {
    input: R,
    queued: VecDeque<Wire>,
    failed: Option<StageError>,
    cpu: CpuWindow,
    steps: StepTimes,
}

impl<R: WireIn> Demux<R> {
    fn new(input: R) -> Rc<RefCell<Self>> {
        Rc::new(RefCell::new(Self {
            input,
            queued: VecDeque::with_capacity(QUEUED),
            failed: None,
            cpu: CpuWindow::default(),
            steps: StepTimes::new(),
        }))
    }

    fn take_queued<M: OnWire>(&mut self) -> Option<M> {
        let at = self
            .queued
            .iter()
            .position(|w| M::unwrap_from(w).is_some())?;
        self.queued.remove(at).and_then(|w| M::unwrap_from(&w))
    }

    /// Reads until a message of `M` comes, queueing the others.
    fn read_until<M: OnWire>(&mut self) -> Option<M> {
        while self.failed.is_none() {
            match self.input.recv() {
                Ok(wire) => {
                    self.cpu.begin();
                    if let Wire::Step(step) = &wire {
                        self.steps.remember(step);
                    }
                    if let Some(m) = M::unwrap_from(&wire) {
                        return Some(m);
                    }
                    self.queued.push_back(wire);
                }
                Err(e) => self.failed = Some(e),
            }
        }
        None
    }
}

/// One topic of a stage's input stream; the input the stage sleeps on
/// (`main`) reads the stream for the first sample of a batch, as a
/// process sleeps until its input wakes it; the rest of the batch, and
/// the other topics, take what was queued.
struct TopicIn<R, M> {
    demux: Rc<RefCell<Demux<R>>>,
    main: bool,
    in_batch: bool,
    _topic: std::marker::PhantomData<M>,
}

fn topic_in<R, M>(demux: &Rc<RefCell<Demux<R>>>, main: bool) -> TopicIn<R, M> {
    TopicIn {
        demux: Rc::clone(demux),
        main,
        in_batch: false,
        _topic: std::marker::PhantomData,
    }
}

impl<R: WireIn, M: OnWire> Inbox<M> for TopicIn<R, M> {
    fn receive(&mut self) -> Option<M> {
        let mut demux = self.demux.borrow_mut();
        let received = match demux.take_queued() {
            Some(m) => Some(m),
            None if self.main && !self.in_batch => demux.read_until(),
            None => None,
        };
        self.in_batch = received.is_some();
        received
    }

    fn closed(&self) -> bool {
        self.demux.borrow().failed.is_some()
    }
}

/// One topic's senders: stamps the header as a publisher does.
struct TopicOut<W> {
    to: Vec<Rc<RefCell<W>>>,
    cpu: Option<Rc<RefCell<CpuWindow>>>,
    failed: Rc<RefCell<Option<StageError>>>,
    count: SendCount,
}

impl<W: WireOut, M: OnWire> Outbox<M> for TopicOut<W> {
    fn send(&mut self, sample: M) -> Result<M, PublishError> {
        if let Some(cpu) = &self.cpu {
            cpu.borrow_mut().begin();
        }
        let sample = self.count.stamp(sample);
        let wire = sample.wrap();
        for to in &self.to {
            if let Err(e) = to.borrow_mut().send(&wire) {
                self.failed.borrow_mut().get_or_insert(e);
                return Err(self.count.failed());
            }
        }
        self.count.sent();
        Ok(sample)
    }

    fn undelivered(&self) -> u64 {
        self.count.undelivered()
    }
}

/// Builds the outboxes of one stage.
struct Senders {
    cpu: Option<Rc<RefCell<CpuWindow>>>,
    failed: Rc<RefCell<Option<StageError>>>,
}

impl Senders {
    fn new(cpu: Option<Rc<RefCell<CpuWindow>>>) -> Self {
        Self {
            cpu,
            failed: Rc::new(RefCell::new(None)),
        }
    }

    fn to<W>(&self, to: &[&Rc<RefCell<W>>]) -> TopicOut<W> {
        TopicOut {
            to: to.iter().map(|w| Rc::clone(w)).collect(),
            cpu: self.cpu.clone(),
            failed: Rc::clone(&self.failed),
            count: SendCount::default(),
        }
    }

    fn failed(&self) -> Option<StageError> {
        self.failed.borrow_mut().take()
    }
}

fn report(
    stats: &ProcessStats,
    (cpu, wakeups): (StageCpu, Option<u64>),
    hop: Latency,
) -> StageReport {
    StageReport {
        process: cpu.process.clone(),
        samples_in: stats.samples_in,
        samples_out: stats.samples_out,
        latency: stats.latency().into(),
        hop,
        breakdown: StageBreakdown::new(&cpu.process, &stats.breakdown()),
        cpu,
        wakeups,
        refused: Vec::new(),
    }
}

/// Drives `stage`; a stop before the end of stream is the transport's failure.
fn run<St: Stage<Direct>>(
    stage: &mut St,
    process: u32,
    failed: impl Fn() -> Option<StageError>,
) -> Result<ProcessStats, StageError>
where
    St::Error: std::fmt::Display,
{
    let mut stats = ProcessStats::new(process, std::process::id());
    let outcome =
        drive(stage, &mut Direct, &mut stats).map_err(|e| StageError::Stage(e.to_string()))?;
    if let Some(e) = failed() {
        return Err(e);
    }
    match outcome {
        Outcome::Finished => Ok(stats),
        Outcome::Stopped => Err(StageError::Transport {
            stage: process::name(process),
            reason: "input ended without end of stream".to_owned(),
        }),
    }
}

/// Streams the source at `speed`, as the acquisition service does: the
/// session first, then per row baro → navigation, gnss → heading and
/// navigation, imu → heading, all stamped with the row's origin time.
pub fn acquisition<W: WireOut>(
    stage: AcquisitionStage,
    speed: Speed,
    to_heading: W,
    to_nav: W,
) -> Result<StageReport, StageError> {
    let (heading, nav) = (
        Rc::new(RefCell::new(to_heading)),
        Rc::new(RefCell::new(to_nav)),
    );
    let cpu = Rc::new(RefCell::new(CpuWindow::default()));
    let senders = Senders::new(Some(Rc::clone(&cpu)));
    let ports = AcquisitionPorts {
        session: senders.to(&[&heading, &nav]),
        imu: senders.to(&[&heading]),
        baro: senders.to(&[&nav]),
        gnss: senders.to(&[&heading, &nav]),
    };
    let mut driver = AcquisitionDriver::new(stage, ports, speed, None);
    let stats = run(&mut driver, process::ACQUISITION, || senders.failed())?;
    let cpu = cpu.borrow().end(process::name(process::ACQUISITION));
    Ok(report(&stats, cpu, Latency::default()))
}

/// Heading fusion, as the heading service does it: a step goes out before
/// the heading of the same sample.
pub fn heading<R: WireIn, W: WireOut>(
    stage: HeadingStage,
    input: R,
    to_nav: W,
) -> Result<StageReport, StageError> {
    let demux = Demux::new(input);
    let nav = Rc::new(RefCell::new(to_nav));
    let senders = Senders::new(None);
    let ports = HeadingPorts {
        session: topic_in(&demux, false),
        imu: topic_in(&demux, true),
        gnss: topic_in(&demux, false),
        heading: senders.to(&[&nav]),
        steps: senders.to(&[&nav]),
    };
    // Nobody sleeps on the stream's wake-ups: any cadence will do.
    let mut driver = HeadingDriver::new(stage, ports, 1);
    let stats = run(&mut driver, process::HEADING, || {
        senders
            .failed()
            .or_else(|| demux.borrow_mut().failed.take())
    })?;
    let cpu = demux.borrow().cpu.end(process::name(process::HEADING));
    Ok(report(&stats, cpu, Latency::default()))
}

/// What navigation does with a solution: time the step → solution hop
/// and keep the last one.
struct NavSink<R> {
    demux: Rc<RefCell<Demux<R>>>,
    seq: u64,
    hop: LatencyHistogram,
    last: Option<Nav>,
}

impl<R> Outbox<Nav> for NavSink<R> {
    fn send(&mut self, mut nav: Nav) -> Result<Nav, PublishError> {
        nav.header.seq = self.seq;
        nav.header.publish_ns = monotonic_ns();
        self.seq += 1;
        if nav.header.is_end_of_stream() {
            return Ok(nav);
        }
        if let Some(step_ns) = self.demux.borrow().steps.published(nav.header.origin_ns) {
            self.hop
                .record(nav.header.publish_ns.saturating_sub(step_ns));
        }
        self.last = Some(nav);
        Ok(nav)
    }
}

/// Navigation, as the navigation service does it: events held until the
/// heading watermark passes them; returns the last solution too.
pub fn navigation<R: WireIn>(
    stage: NavigationStage,
    input: R,
) -> Result<(StageReport, Option<Nav>), StageError> {
    let demux = Demux::new(input);
    let inputs = NavigationInputs {
        session: Box::new(topic_in::<R, Session>(&demux, false)),
        heading: Box::new(topic_in::<R, Heading>(&demux, true)),
        steps: Box::new(topic_in::<R, Step>(&demux, false)),
        gnss: Box::new(topic_in::<R, Gnss>(&demux, false)),
        baro: Box::new(topic_in::<R, Baro>(&demux, false)),
    };
    let sink = NavSink {
        demux: Rc::clone(&demux),
        seq: 0,
        hop: LatencyHistogram::new(),
        last: None,
    };
    let output =
        Output::new(sink, None, false, false).map_err(|e| StageError::Stage(e.to_string()))?;
    let mut driver = NavigationDriver::new(stage, inputs, output);
    let stats = run(&mut driver, process::NAVIGATION, || {
        demux.borrow_mut().failed.take()
    })?;
    let cpu = demux.borrow().cpu.end(process::name(process::NAVIGATION));
    let sink = driver.output().publisher();
    Ok((report(&stats, cpu, (&sink.hop).into()), sink.last))
}
