//! The one place in PNS that knows iceoryx2 patterns: the domain (config,
//! service prefix, delivery mode), every topic's service settings, typed
//! ports paired with events, the stages' wake-up semaphores, heartbeat
//! telemetry and the shared clock.
//!
//! Everything is generic over the iceoryx2 service variant: processes use
//! [`ipc::Service`], tests can run the same wiring in one process with
//! [`local::Service`].

pub mod clock;
pub mod details;
mod domain;
pub mod driver;
mod link;
mod ports;
pub mod progress;
pub mod telemetry;
pub mod topics;
pub mod trust;
pub mod wakeup;

pub use domain::{Domain, EMBEDDED_ICEORYX2_CONFIG, load_iceoryx2_config};
pub use link::{Connects, DeadlinePlan, Handshake, IoxLink, Linger, StageBase, start_timeout};
pub use ports::{
    END_OF_STREAM_BUDGET, Input, PublishError, Publisher, Subscriber, TOOL_PORT_NAME, TopicService,
};
pub use progress::Progress;
pub use topics::{Delivery, ServiceSettings, service_settings, steps_wake_every, wakes_a_stage};

/// Waits at most `timeout` until every service in `services` has a
/// publisher: a stage connects to its inputs only once they exist, since a
/// lossless publisher waits only for connected readers. Between checks it
/// calls `idle`, which waits a little (heartbeats, signals) and returns
/// false to give up. Returns false on timeout or when `idle` gave up.
pub(crate) fn wait_for_publishers(
    services: &[&dyn HasPublishers],
    timeout: std::time::Duration,
    mut idle: impl FnMut() -> bool,
) -> bool {
    let start = std::time::Instant::now();
    loop {
        if services.iter().all(|s| s.publishers() > 0) {
            return true;
        }
        if start.elapsed() >= timeout || !idle() {
            return false;
        }
    }
}

/// How often a lingering stage looks at `health`.
const LINGER_POLL: std::time::Duration = std::time::Duration::from_millis(20);

/// After its end of stream a stage keeps its publishers alive until its
/// consumer (`consumer`, a `pns_msgs::process` value) has finished, died,
/// or the supervisor shuts down, at most `limit`; it keeps beating
/// `FINISHED` meanwhile. Returns early on a termination request.
pub(crate) fn linger<S: Service>(
    health: &Subscriber<S, pns_msgs::Health>,
    consumer: u32,
    waitset: &WaitSet<S>,
    heartbeats: &mut telemetry::Heartbeats<S>,
    stats: &mut telemetry::ProcessStats,
    limit: std::time::Duration,
) {
    use pns_msgs::{health_state, run_state, system_flags};
    let start = std::time::Instant::now();
    let period = heartbeats.period();
    loop {
        if let Some(h) = health.latest() {
            let state = h.states.get(consumer as usize).copied();
            if h.flags & system_flags::SHUTTING_DOWN != 0
                || matches!(
                    state,
                    Some(health_state::FINISHED | health_state::DEAD | health_state::FAILED)
                )
            {
                return;
            }
        }
        // Sleep rather than wait on the WaitSet: after the end of stream an
        // input's dead-publisher event stays pending (nobody drains that
        // listener any more) and would make every wait return at once, a
        // spin that starves the core under SCHED_FIFO.
        std::thread::sleep(period.min(LINGER_POLL));
        if !idle(waitset, std::time::Duration::ZERO) || start.elapsed() > limit {
            return;
        }
        heartbeats.beat_if_due(stats, run_state::FINISHED);
    }
}

/// Anything that can tell how many publishers it has.
pub trait HasPublishers {
    /// Publishers registered.
    fn publishers(&self) -> usize;
}

impl<S: Service, M: pns_msgs::Message> HasPublishers for TopicService<S, M> {
    fn publishers(&self) -> usize {
        self.publisher_count()
    }
}

/// The iceoryx2 items services need next to this crate's, so that apps
/// depend on one IPC crate.
pub use iceoryx2::node::{Node, NodeState, NodeView};
pub use iceoryx2::port::listener::Listener;
pub use iceoryx2::prelude::{
    CallbackProgression, SynchronousMultiplexing, WaitSet, WaitSetAttachmentId, WaitSetBuilder,
    WaitSetGuard, ipc, local,
};
pub use iceoryx2::service::Service;
pub use iceoryx2::waitset::WaitSetRunResult;

/// From now on SIGINT and SIGTERM are recorded as termination requests
/// (iceoryx2's handler) instead of ending the process at once. A pipeline
/// process calls it first thing: a stop that comes while it is still
/// creating its node then ends it cleanly at its next wait, instead of
/// leaving a half-made node that nothing removes.
pub fn catch_termination() {
    let _ = iceoryx2_bb_posix::signal::SignalHandler::termination_requested();
}

/// True once a termination request (SIGINT, SIGTERM) arrived, after
/// [`catch_termination`]: for a loop that waits on something else than a
/// WaitSet (`pns fleet` on the network).
pub fn termination_requested() -> bool {
    iceoryx2_bb_posix::signal::SignalHandler::termination_requested()
}

/// Waits on `waitset` up to `timeout` (handling nothing: callers drain
/// their ports afterwards); false when a termination request (SIGINT,
/// SIGTERM) arrived or the WaitSet failed.
pub fn idle<S: Service>(waitset: &WaitSet<S>, timeout: std::time::Duration) -> bool {
    !wait(waitset, timeout, None).stop
}

/// What a wait on a stage's WaitSet saw.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Wake {
    /// A termination request (SIGINT, SIGTERM) arrived or the WaitSet failed.
    pub stop: bool,
    /// The input attached with a deadline stayed silent beyond it.
    pub missed_deadline: bool,
    /// The input's listener was notified (its wake-ups want draining); false
    /// when only a tick or another attachment woke the wait, and when the
    /// stage sleeps on its semaphore (the link consumed that wake-up).
    pub input_notified: bool,
}

/// Waits on `waitset` up to `timeout`; `input` is the guard of the input
/// the caller sleeps on, attached with [`WaitSet::attach_notification`] or
/// [`WaitSet::attach_deadline`] (whose misses are reported).
pub fn wait<S: Service>(
    waitset: &WaitSet<S>,
    timeout: std::time::Duration,
    input: Option<&WaitSetGuard<'_, '_, S>>,
) -> Wake {
    if waitset.is_empty() {
        // iceoryx2 refuses to wait on an empty WaitSet (a stage asleep on
        // its semaphore has nothing attached between start-up and linger,
        // a supervisor of a live run nothing at all): a sleep that a
        // termination request cuts short (`clock_nanosleep` returns on a
        // signal, where `std::thread::sleep` would sleep on).
        let _ = iceoryx2_bb_posix::clock::nanosleep(timeout);
        return Wake {
            stop: iceoryx2_bb_posix::signal::SignalHandler::termination_requested(),
            ..Wake::default()
        };
    }
    let mut missed_deadline = false;
    let mut input_notified = false;
    let result = waitset.wait_and_process_once_with_timeout(
        |id| {
            if let Some(g) = input {
                missed_deadline |= id.has_missed_deadline(g);
                input_notified |= id.has_event_from(g);
            }
            CallbackProgression::Continue
        },
        timeout,
    );
    let stop = match result {
        Ok(WaitSetRunResult::TerminationRequest) | Err(_) => true,
        // Any signal interrupts the wait (a SIGSTOP/SIGCONT pair too): only
        // SIGINT and SIGTERM, which iceoryx2 records, mean stop, and the
        // next wait reports them first thing.
        Ok(WaitSetRunResult::Interrupt) => matches!(
            waitset.wait_and_process_once_with_timeout(
                |_| CallbackProgression::Continue,
                std::time::Duration::ZERO
            ),
            Ok(WaitSetRunResult::TerminationRequest) | Err(_)
        ),
        Ok(_) => false,
    };
    Wake {
        stop,
        missed_deadline,
        input_notified,
    }
}

/// Counts an input's deadline misses as episodes: one miss per silence,
/// however many deadline periods it lasts.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub(crate) struct DeadlineMisses {
    armed: bool,
    /// Episodes so far.
    pub count: u64,
}

impl DeadlineMisses {
    /// After a wake-up: `received` is whether input arrived since the last one.
    pub fn update(&mut self, wake: Wake, received: bool) {
        if wake.missed_deadline && self.armed {
            self.count += 1;
            self.armed = false;
        }
        if received {
            self.armed = true;
        }
    }
}

/// Errors naming the service, node or configuration they concern.
#[derive(Debug, thiserror::Error)]
pub enum IpcError {
    /// The iceoryx2 configuration or the prefix is unusable.
    #[error("iceoryx2 configuration ({origin}): {reason}")]
    Config {
        /// File or setting.
        origin: String,
        /// What is wrong.
        reason: String,
    },
    /// A node could not be created.
    #[error("node {name:?}: {reason}")]
    Node {
        /// Node name.
        name: String,
        /// What failed.
        reason: String,
    },
    /// A service or port operation failed.
    #[error("service {service:?}: cannot {op}: {reason}")]
    Service {
        /// Full service name.
        service: String,
        /// What was attempted.
        op: &'static str,
        /// What failed.
        reason: String,
    },
    /// A WaitSet operation failed.
    #[error("waitset: {0}")]
    WaitSet(String),
    /// An iceoryx2 file or folder PNS will not trust ([`trust`]).
    #[error("{}: {reason}", .path.display())]
    Untrusted {
        /// The file or folder.
        path: std::path::PathBuf,
        /// What is wrong with it, and what to do.
        reason: String,
    },
}
