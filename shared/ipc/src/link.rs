//! The iceoryx2 side of [`crate::driver`]: ports as inboxes and outboxes,
//! and [`IoxLink`], a stage's WaitSet, heartbeats and the supervisor's
//! health.

use crate::driver::{HealthNews, Inbox, Link, Outbox, Start};
use crate::ports::Input;
use crate::telemetry::{Heartbeats, ProcessStats};
use crate::wakeup::{Wakeup, Woken};
use crate::{
    DeadlineMisses, HasPublishers, IpcError, Listener, Node, PublishError, Publisher, Service,
    Subscriber, WaitSet, WaitSetGuard, Wake, idle, wait, wait_for_publishers,
};
use pns_msgs::{Health, Message, run_state, system_flags};
use std::time::{Duration, Instant};

impl<S: Service, M: Message> Outbox<M> for Publisher<S, M> {
    fn send(&mut self, sample: M) -> Result<M, PublishError> {
        self.publish(sample)
    }

    fn send_quiet(&mut self, sample: M) -> Result<M, PublishError> {
        self.publish_quiet(sample)
    }

    fn wake(&mut self) {
        self.notify();
    }

    fn update_connections(&mut self) {
        Publisher::update_connections(self);
    }

    fn undelivered(&self) -> u64 {
        Publisher::undelivered(self)
    }
}

impl<S: Service, M: Message> Inbox<M> for &Subscriber<S, M> {
    fn receive(&mut self) -> Option<M> {
        Subscriber::receive(self)
    }

    fn newest(&mut self) -> Option<M> {
        Subscriber::newest(self)
    }

    fn drain_wakeups(&mut self) {
        self.drain_events();
    }

    fn lost(&self) -> u64 {
        Subscriber::lost(self)
    }
}

/// Anything whose connections can be brought up to date.
pub trait Connects {
    /// Connects to the publishers that appeared since the last call.
    fn connect(&self) -> Result<(), IpcError>;
}

impl<S: Service, M: Message> Connects for Subscriber<S, M> {
    fn connect(&self) -> Result<(), IpcError> {
        Subscriber::connect(self)
    }
}

/// How a stage starts.
pub enum Handshake<'a> {
    /// Once every input has a publisher (at most `timeout`), connected to
    /// each subscriber.
    Inputs {
        /// The input services.
        services: Vec<&'a dyn HasPublishers>,
        /// The subscribers to connect.
        subscribers: Vec<&'a dyn Connects>,
        /// How long to wait.
        timeout: Duration,
    },
    /// Once the supervisor's health says `PIPELINE_READY` (a source).
    PipelineReady,
    /// At once (unsupervised source).
    Now,
}

/// How long the input deadline is in a paced run: `periods` sensor
/// periods, plus `extra` ones.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DeadlinePlan {
    /// `supervisor.deadline_periods`.
    pub periods: f64,
    /// Periods the input may be quiet by design (wake-ups in batches).
    pub extra: f64,
}

/// Supervised: after its end of stream a stage waits for its consumer to
/// finish before it exits, at most `limit`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Linger {
    /// The consumer (`pns_msgs::process`).
    pub consumer: u32,
    /// The longest wait.
    pub limit: Duration,
}

/// A stage's iceoryx2 link.
pub struct IoxLink<'a, S: Service>
where
    Listener<S>: crate::SynchronousMultiplexing,
{
    node: &'a Node<S>,
    waitset: &'a WaitSet<S>,
    heartbeats: Heartbeats<S>,
    health: &'a Subscriber<S, Health>,
    input: Option<&'a Listener<S>>,
    notification: Option<WaitSetGuard<'a, 'a, S>>,
    deadline: Option<WaitSetGuard<'a, 'a, S>>,
    deadline_plan: Option<DeadlinePlan>,
    /// Sleeping on the input's semaphore instead of the WaitSet: the
    /// semaphore and its deadline.
    wakeup: Option<SemaphoreSleep>,
    misses: DeadlineMisses,
    handshake: Handshake<'a>,
    /// Supervised: whom to wait for after the end of stream.
    linger: Option<Linger>,
    /// Live delivery: no health for this long means nobody watches.
    silence: Option<Duration>,
    last_health: Instant,
}

impl<'a, S: Service> IoxLink<'a, S>
where
    Listener<S>: crate::SynchronousMultiplexing,
{
    /// A link sleeping on `input` (None: polling, a source): on its
    /// semaphore when it has one, otherwise on the WaitSet; heartbeats on
    /// `heartbeats`.
    pub(crate) fn new(
        node: &'a Node<S>,
        waitset: &'a WaitSet<S>,
        heartbeats: Heartbeats<S>,
        health: &'a Subscriber<S, Health>,
        input: Option<Input<'a, S>>,
        handshake: Handshake<'a>,
    ) -> Result<Self, IpcError> {
        let wakeup = match input.as_ref().and_then(|i| i.wake_name.as_deref()) {
            Some(name) => Some(SemaphoreSleep {
                semaphore: Wakeup::reader(name)?,
                deadline: None,
                deadline_from: Instant::now(),
            }),
            None => None,
        };
        let listener = input.map(|i| i.listener);
        let notification = match listener {
            // On the semaphore, the listener is never drained: attached,
            // it would keep the WaitSet awake.
            Some(listener) if wakeup.is_none() => Some(
                waitset
                    .attach_notification(listener)
                    .map_err(|e| IpcError::WaitSet(format!("{e:?}")))?,
            ),
            _ => None,
        };
        Ok(Self {
            node,
            waitset,
            heartbeats,
            health,
            input: listener,
            notification,
            deadline: None,
            deadline_plan: None,
            wakeup,
            misses: DeadlineMisses::default(),
            handshake,
            linger: None,
            silence: None,
            last_health: Instant::now(),
        })
    }

    /// A paced run: the input gets a deadline once its rate is known.
    pub fn with_deadline(mut self, plan: Option<DeadlinePlan>) -> Self {
        self.deadline_plan = plan;
        self
    }

    /// Supervised: linger for `consumer` after the end of stream.
    pub fn with_linger(mut self, linger: Option<Linger>) -> Self {
        self.linger = linger;
        self
    }

    /// Live delivery: report the supervisor silent after `silence`.
    pub fn with_silence(mut self, silence: Option<Duration>) -> Self {
        self.silence = silence;
        self
    }

    fn attach_health(&self) -> Result<WaitSetGuard<'a, 'a, S>, IpcError> {
        self.waitset
            .attach_notification(self.health.listener())
            .map_err(|e| IpcError::WaitSet(format!("{e:?}")))
    }

    fn wait_for_inputs(
        &mut self,
        stats: &mut ProcessStats,
        services: &[&dyn HasPublishers],
        timeout: Duration,
    ) -> Option<bool> {
        let mut stopped = false;
        let (waitset, heartbeats) = (self.waitset, &mut self.heartbeats);
        let connected = wait_for_publishers(services, timeout, || {
            heartbeats.beat_if_due(stats, run_state::STARTING);
            stopped = !idle(waitset, Duration::from_millis(10));
            !stopped
        });
        (!stopped).then_some(connected)
    }

    fn wait_until_ready(&mut self, stats: &mut ProcessStats) -> Result<Start, IpcError> {
        let _guard = self.attach_health()?;
        let period = self.heartbeats.period();
        loop {
            if self
                .health
                .latest()
                .is_some_and(|h| h.flags & system_flags::PIPELINE_READY != 0)
            {
                return Ok(Start::Ready);
            }
            if !idle(self.waitset, period) {
                return Ok(Start::Stopped);
            }
            self.heartbeats.beat_if_due(stats, run_state::RUNNING);
        }
    }
}

impl<S: Service> Link for IoxLink<'_, S>
where
    Listener<S>: crate::SynchronousMultiplexing,
{
    fn start(&mut self, stats: &mut ProcessStats) -> Result<Start, IpcError> {
        match std::mem::replace(&mut self.handshake, Handshake::Now) {
            Handshake::Now => Ok(Start::Ready),
            Handshake::PipelineReady => self.wait_until_ready(stats),
            Handshake::Inputs {
                services,
                subscribers,
                timeout,
            } => match self.wait_for_inputs(stats, &services, timeout) {
                None => Ok(Start::Stopped),
                Some(false) => Ok(Start::TimedOut(timeout)),
                Some(true) => {
                    for subscriber in subscribers {
                        subscriber.connect()?;
                    }
                    Ok(Start::Ready)
                }
            },
        }
    }

    fn wait(&mut self) -> Wake {
        // No fixed tick: asleep at most until the next heartbeat is
        // overdue, so a stage fed every period wakes once per sample and
        // beats then. A source only looks for a termination request.
        if let Some(sleep) = self.wakeup.as_mut() {
            return sleep.wait(self.heartbeats.until_overdue());
        }
        let timeout = match self.input {
            Some(_) => self.heartbeats.until_overdue(),
            None => Duration::ZERO,
        };
        wait(
            self.waitset,
            timeout,
            self.deadline.as_ref().or(self.notification.as_ref()),
        )
    }

    fn handled(&mut self, wake: Wake, received: bool, stats: &mut ProcessStats) {
        if self.input.is_some() {
            self.misses.update(wake, received);
            stats.deadline_misses = self.misses.count;
        }
    }

    fn beat(&mut self, stats: &mut ProcessStats, state: u32) {
        self.heartbeats.beat(stats, state);
    }

    fn beat_if_due(&mut self, stats: &mut ProcessStats, state: u32) {
        self.heartbeats.beat_if_due(stats, state);
    }

    fn period(&self) -> Duration {
        self.heartbeats.period()
    }

    fn stop_requested(&mut self) -> bool {
        !idle(self.waitset, Duration::ZERO)
    }

    /// Sleeps on the node (a plain nanosleep that also sees termination
    /// requests): the WaitSet's epoll rounds timeouts up to whole
    /// milliseconds and costs more system calls per sample.
    fn sleep_until(&mut self, due_ns: u64, stats: &mut ProcessStats) -> bool {
        let period = self.heartbeats.period();
        loop {
            let now = crate::clock::monotonic_ns();
            if now >= due_ns {
                return true;
            }
            if self
                .node
                .wait(Duration::from_nanos(due_ns - now).min(period))
                .is_err()
            {
                return false;
            }
            self.heartbeats.beat_if_due(stats, run_state::RUNNING);
        }
    }

    fn watch_rate(&mut self, rate_hz: f64) -> Result<(), IpcError> {
        let (Some(plan), Some(listener)) = (self.deadline_plan, self.input) else {
            return Ok(());
        };
        if self.deadline.is_some() || !(rate_hz > 0.0) {
            return Ok(());
        }
        // A rate no sensor has (the session's, from the source) is no deadline.
        let Ok(deadline) = Duration::try_from_secs_f64((plan.periods + plan.extra) / rate_hz)
        else {
            return Ok(());
        };
        if let Some(sleep) = self.wakeup.as_mut() {
            sleep.watch(deadline);
            return Ok(());
        }
        self.notification = None;
        self.deadline = Some(
            self.waitset
                .attach_deadline(listener, deadline)
                .map_err(|e| IpcError::WaitSet(format!("{e:?}")))?,
        );
        Ok(())
    }

    fn health(&mut self) -> HealthNews {
        if let Some(health) = self.health.newest() {
            self.last_health = Instant::now();
            HealthNews::Fresh(health)
        } else if self
            .silence
            .is_some_and(|silence| self.last_health.elapsed() > silence)
        {
            HealthNews::Silent
        } else {
            HealthNews::Nothing
        }
    }

    fn linger(&mut self, stats: &mut ProcessStats) {
        let Some(Linger { consumer, limit }) = self.linger else {
            return;
        };
        self.notification = None;
        self.deadline = None;
        let guard = match self.input {
            None => self.attach_health().ok(),
            Some(_) => None,
        };
        crate::linger(
            self.health,
            consumer,
            self.waitset,
            &mut self.heartbeats,
            stats,
            limit,
        );
        drop(guard);
    }
}

/// A stage asleep on its input's semaphore.
struct SemaphoreSleep {
    semaphore: Wakeup,
    /// The input's deadline (paced runs, once the rate is known).
    deadline: Option<Duration>,
    /// Where the deadline counts from: the last post, or the last miss
    /// (it re-arms, as a WaitSet deadline does).
    deadline_from: Instant,
}

impl SemaphoreSleep {
    fn watch(&mut self, deadline: Duration) {
        self.deadline = Some(deadline);
        self.deadline_from = Instant::now();
    }

    /// Sleeps until a post, at most `timeout` (and no later than the
    /// deadline, to report its miss). The link consumed the wake-up itself:
    /// `input_notified` stays false, nothing wants draining.
    fn wait(&mut self, timeout: Duration) -> Wake {
        let timeout = match self.deadline {
            Some(deadline) => timeout.min(deadline.saturating_sub(self.deadline_from.elapsed())),
            None => timeout,
        };
        match self.semaphore.wait(timeout) {
            Woken::Posted => {
                self.deadline_from = Instant::now();
                Wake::default()
            }
            Woken::TimedOut => {
                let missed = self
                    .deadline
                    .is_some_and(|d| self.deadline_from.elapsed() >= d);
                if missed {
                    self.deadline_from = Instant::now();
                }
                Wake {
                    missed_deadline: missed,
                    ..Wake::default()
                }
            }
            Woken::Terminated => Wake {
                stop: true,
                ..Wake::default()
            },
        }
    }
}

/// What every stage process opens besides its topics: its node, the
/// heartbeat and health services, a health subscriber and a WaitSet.
pub struct StageBase<S: Service> {
    /// The process's node.
    pub node: Node<S>,
    /// Where its heartbeats go.
    pub heartbeat: crate::TopicService<S, pns_msgs::Heartbeat>,
    /// The supervisor's health.
    pub health: Subscriber<S, Health>,
    /// The WaitSet the stage sleeps on.
    pub waitset: WaitSet<S>,
    /// The heartbeat period.
    pub period: Duration,
    _health_service: crate::TopicService<S, Health>,
}

impl<S: Service> StageBase<S> {
    /// Opens the node `<prefix><name>` and the services every stage uses.
    pub fn open(domain: &crate::Domain, name: &str, period: Duration) -> Result<Self, IpcError> {
        let node = domain.node::<S>(&format!("{}{name}", domain.prefix()))?;
        let heartbeat = domain.open::<S, pns_msgs::Heartbeat>(&node)?;
        let health_service = domain.open::<S, Health>(&node)?;
        let health = health_service.subscriber()?;
        let waitset = crate::WaitSetBuilder::new()
            .create::<S>()
            .map_err(|e| IpcError::WaitSet(format!("{e:?}")))?;
        Ok(Self {
            node,
            heartbeat,
            health,
            waitset,
            period,
            _health_service: health_service,
        })
    }

    /// A heartbeat publisher at the period.
    pub(crate) fn heartbeats(&self) -> Result<Heartbeats<S>, IpcError> {
        Heartbeats::new(&self.heartbeat, self.period)
    }

    /// The stage's link, sleeping on `input` (None: a source, polling).
    pub fn link<'a>(
        &'a self,
        input: Option<Input<'a, S>>,
        handshake: Handshake<'a>,
    ) -> Result<IoxLink<'a, S>, IpcError>
    where
        Listener<S>: crate::SynchronousMultiplexing,
    {
        IoxLink::new(
            &self.node,
            &self.waitset,
            self.heartbeats()?,
            &self.health,
            input,
            handshake,
        )
    }

    /// Opens one of the stage's topics.
    pub fn open_topic<M: Message>(
        &self,
        domain: &crate::Domain,
    ) -> Result<crate::TopicService<S, M>, IpcError> {
        domain.open::<S, M>(&self.node)
    }
}

/// How long a stage waits for its inputs: supervised, as long as it
/// takes (the supervisor decides how long is too long).
pub fn start_timeout(supervised: bool, start_timeout: Duration) -> Duration {
    if supervised {
        Duration::MAX
    } else {
        start_timeout
    }
}
