//! The supervisor's run in named parts: the ports it reads and
//! publishes, the start of the children, one tick of watching, the
//! shutdown and the close.

use super::{CHILDREN, PIPELINE, RunError, RunOptions, Services, Supervisor, Watched};
use crate::children::ReapedCpu;
use nix::sys::signal::Signal;
use pns_config::PnsConfig;
use pns_ipc::clock::monotonic_ns;
use pns_ipc::{Domain, IpcError, Node, Publisher, Service, Subscriber};
use pns_msgs::{Baro, Gnss, Heading, Health, Heartbeat, Imu, Nav, Session, Step, process};
use pns_supervisor_core::{Beat, State};
use std::time::Instant;

impl<S: Service> Services<S> {
    pub(super) fn open(domain: &Domain, node: &Node<S>) -> Result<Self, IpcError> {
        Ok(Self {
            session: domain.open::<S, Session>(node)?,
            imu: domain.open::<S, Imu>(node)?,
            baro: domain.open::<S, Baro>(node)?,
            gnss: domain.open::<S, Gnss>(node)?,
            heading: domain.open::<S, Heading>(node)?,
            steps: domain.open::<S, Step>(node)?,
            nav: domain.open::<S, Nav>(node)?,
            heartbeat: domain.open::<S, Heartbeat>(node)?,
            health: domain.open::<S, Health>(node)?,
        })
    }
}

/// What the supervisor reads.
pub(super) struct Inputs<S: Service> {
    heartbeat: Subscriber<S, Heartbeat>,
    pub(super) nav: Subscriber<S, Nav>,
    session: Subscriber<S, Session>,
}

impl<S: Service> Inputs<S> {
    pub(super) fn new(services: &Services<S>) -> Result<Self, IpcError> {
        Ok(Self {
            heartbeat: services.heartbeat.subscriber()?,
            nav: services.nav.subscriber()?,
            session: services.session.subscriber()?,
        })
    }

    /// Heartbeats, navigation's solutions and the session since the last
    /// tick. Only navigation's listener is attached to the WaitSet: its
    /// wake-ups are drained when it was notified (`nav_notified`), the
    /// others' never (heartbeats wake nobody; each drain is a system call).
    pub(super) fn read(&self, sup: &mut Supervisor<'_>, now: u64, nav_notified: bool) {
        while let Some(hb) = self.heartbeat.receive() {
            sup.on_heartbeat(hb, now);
        }
        if nav_notified {
            self.nav.drain_events();
        }
        while let Some(nav) = self.nav.receive() {
            if nav.header.is_end_of_stream() {
                sup.nav_finished = true;
            } else {
                sup.last_nav = Some(nav);
            }
        }
        if let Some(session) = self.session.newest() {
            sup.first_sensor_ns
                .get_or_insert(session.header.sensor_time_ns);
            if session.imu_rate_hz.is_finite() && session.imu_rate_hz > 0.0 {
                sup.sensor_period_ns = (1e9 / session.imu_rate_hz) as u64;
            }
        }
    }
}

/// The `health` publisher and what it sent last.
pub(super) struct HealthOut<S: Service> {
    pub(super) health: Publisher<S, Health>,
    pub(super) last_health: Option<Health>,
}

impl<S: Service> HealthOut<S> {
    /// Every tick, for readers that poll; a wake-up only on a change.
    pub(super) fn publish(&mut self, sup: &Supervisor<'_>, now: u64) {
        let health = sup.health_sample(now);
        let changed = self.last_health.is_none_or(|h: Health| {
            h.states != health.states || h.restarts != health.restarts || h.flags != health.flags
        });
        let _ = if changed {
            self.health.publish(health)
        } else {
            self.health.publish_quiet(health)
        };
        self.last_health = Some(health);
    }
}

/// The supervisor's own heartbeat, as it judges the others'.
const SELF_BEAT: Beat = Beat {
    running: true,
    finished: false,
    window_latency_ns: 0,
};

impl<'a> Supervisor<'a> {
    pub(super) fn new(config: &'a PnsConfig, options: &'a RunOptions, domain: &Domain) -> Self {
        let start_ns = monotonic_ns();
        Self {
            config,
            options,
            node_prefix: domain.prefix().to_owned(),
            watched: (0..process::COUNT)
                .map(|_| Watched::new(config, start_ns))
                .collect(),
            start_ns,
            lossless: domain.delivery() == pns_ipc::Delivery::Lossless,
            sensor_period_ns: 10_000_000,
            first_sensor_ns: None,
            last_nav: None,
            nav_finished: false,
            ready: false,
            shutdown_since: None,
            failure: None,
            bug: None,
            reaped_cpu: ReapedCpu::new(),
            // The first read comes at the first tick: a short run has one too.
            memory_read_ns: 0,
        }
    }
}

impl Supervisor<'_> {
    /// Starts every child, then counts itself in.
    pub(super) fn start_children(&mut self) -> Result<(), RunError> {
        for spec in &self.options.children {
            if let Some(w) = self.get_mut(spec.process) {
                w.spec = Some(spec.clone());
            }
            self.spawn(spec.process, None)?;
        }
        let start_ns = self.start_ns;
        if let Some(me) = self.get_mut(process::SUPERVISOR) {
            me.pids.push(std::process::id());
            me.health.on_beat(SELF_BEAT, start_ns);
        }
        Ok(())
    }

    /// One tick of watching: reaps what died, restarts what is due, judges
    /// the timing and whether the pipeline is ready.
    pub(super) fn watch<S: Service>(
        &mut self,
        domain: &Domain,
        node: &Node<S>,
        now: u64,
    ) -> Result<(), RunError> {
        // A dead process's ports hold up lossless publishers and count
        // against the services' port limits until they are cleaned up.
        let died = self.reap(now) | self.kill_dead_nodes::<S>(domain, now);
        if died {
            let cleaned = node.try_cleanup_dead_nodes();
            tracing::debug!(cleanups = cleaned.cleanups, "dead nodes cleaned up");
        }
        self.restart_due(now)?;
        self.judge(now);
        self.measure_lag();
        if let Some(me) = self.get_mut(process::SUPERVISOR) {
            me.health.on_beat(SELF_BEAT, now);
        }
        // Ready once every stage runs, or has been given up on: the rest
        // keeps running without it. The bridge is not waited for (a team
        // link still connecting must not hold up the navigation).
        let children: Vec<u32> = self.children().filter(|p| PIPELINE.contains(p)).collect();
        self.ready |= children.iter().all(|p| {
            self.get(*p).is_some_and(|w| {
                matches!(w.health.state(), State::Ok | State::Late | State::Failed)
            })
        }) && children
            .iter()
            .any(|p| self.get(*p).is_some_and(|w| w.health.is_running()));
        Ok(())
    }

    /// A process that is silent while its node is dead (the file lock says
    /// so) is killed; true when one was.
    pub(super) fn kill_dead_nodes<S: Service>(&mut self, domain: &Domain, now: u64) -> bool {
        let stall_ns = self.thresholds().stall_ns;
        let mut died = false;
        for p in CHILDREN {
            let silent_and_alive = self.get(p).is_some_and(|w| {
                w.alive() && w.health.is_running() && w.health.is_silent(now, stall_ns)
            });
            if silent_and_alive && self.node_is_dead::<S>(domain, p) {
                tracing::warn!(process = process::name(p), "node dead");
                if let Some(w) = self.get_mut(p)
                    && let Some(c) = &w.child
                {
                    c.signal(Signal::SIGKILL);
                }
                died = true;
            }
        }
        died
    }

    /// Starts the shutdown once the run is done, has failed past saving,
    /// or was asked to stop.
    pub(super) fn decide_shutdown(&mut self, wall: Instant, terminated: bool) {
        if !self.ready
            && self.shutdown_since.is_none()
            && wall.elapsed() > self.config.supervisor.start_timeout()
        {
            self.failure
                .get_or_insert_with(|| "the pipeline did not connect in time".to_owned());
        }
        // Navigation's end of stream drained, unless it cannot come.
        let nav_done = self.nav_finished
            || self.orphaned(process::NAVIGATION)
            || self
                .get(process::NAVIGATION)
                .is_none_or(|w| w.spec.is_none() || w.health.state() == State::Failed);
        let done = self.all_done() && nav_done;
        let failed_stop = self.failure.is_some() && self.ready_to_abandon();
        if self.shutdown_since.is_none() && (done || failed_stop || terminated) {
            self.shutdown_since = Some(Instant::now());
            if terminated || failed_stop {
                self.signal_all(Signal::SIGTERM);
            }
        }
    }

    /// Presses a shutdown on (SIGTERM after the grace, SIGKILL after twice
    /// it); true once nothing is left running or about to restart.
    pub(super) fn enforce_shutdown(&mut self) -> bool {
        let alive = self.watched.iter().filter(|w| w.alive()).count();
        let restarting = self.watched.iter().any(|w| w.restart_at_ns.is_some());
        if alive == 0 && !restarting && !self.options.children.is_empty() {
            return true;
        }
        if let Some(since) = self.shutdown_since {
            let grace = self.config.supervisor.shutdown_timeout();
            let elapsed = since.elapsed();
            if elapsed > grace.saturating_mul(2) {
                self.signal_all(Signal::SIGKILL);
            } else if elapsed > grace {
                self.signal_all(Signal::SIGTERM);
            }
            if restarting {
                for w in &mut self.watched {
                    w.restart_at_ns = None;
                }
            }
        }
        false
    }

    /// The run is over: the supervisor finished (when nothing failed) and
    /// every process's state history is closed.
    pub(super) fn close(&mut self) {
        let end_ns = monotonic_ns();
        if self.failure.is_none()
            && self.bug.is_none()
            && let Some(me) = self.get_mut(process::SUPERVISOR)
        {
            me.health.on_beat(
                Beat {
                    finished: true,
                    ..SELF_BEAT
                },
                end_ns,
            );
            me.health.on_exit(true, end_ns);
        }
        for w in &mut self.watched {
            w.health.close(end_ns);
        }
    }
}
