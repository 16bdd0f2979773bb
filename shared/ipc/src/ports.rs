//! Typed ports: a publisher that stamps, sends and notifies; a subscriber
//! that copies samples out and counts sequence gaps.

use crate::IpcError;
use crate::clock::monotonic_ns;
use crate::topics::{EVENT_SAMPLE, ServiceSettings};
use iceoryx2::port::BackpressureAction;
use iceoryx2::port::listener::Listener;
use iceoryx2::port::notifier::Notifier;
use iceoryx2::prelude::EventId;
use iceoryx2::service::Service;
use iceoryx2::service::port_factory::{event, publish_subscribe};
use pns_msgs::Message;
use std::cell::Cell;
use std::sync::Arc;
use std::sync::atomic::{AtomicU64, Ordering};
use std::time::Duration;

/// A topic's publish-subscribe service and its paired event service. Keep
/// it alive as long as ports are created from it; the supervisor holds one
/// of each for the whole run so the services outlive process restarts.
pub struct TopicService<S: Service, M: Message> {
    name: String,
    pubsub: publish_subscribe::PortFactory<S, M, ()>,
    event: event::PortFactory<S>,
    settings: ServiceSettings,
    lossless_budget: Duration,
}

impl<S: Service, M: Message> core::fmt::Debug for TopicService<S, M> {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.debug_struct("TopicService")
            .field("name", &self.name)
            .field("settings", &self.settings)
            .finish()
    }
}

impl<S: Service, M: Message> TopicService<S, M> {
    pub(crate) fn new(
        name: String,
        pubsub: publish_subscribe::PortFactory<S, M, ()>,
        event: event::PortFactory<S>,
        settings: ServiceSettings,
        lossless_budget: Duration,
    ) -> Self {
        Self {
            name,
            pubsub,
            event,
            settings,
            lossless_budget,
        }
    }

    /// Full service name.
    pub fn name(&self) -> &str {
        &self.name
    }

    /// The settings the service was opened with.
    pub fn settings(&self) -> &ServiceSettings {
        &self.settings
    }

    /// The type name iceoryx2 registered for the payload.
    pub fn registered_type_name(&self) -> String {
        use iceoryx2::service::port_factory::PortFactory as _;
        self.pubsub
            .static_config()
            .message_type_details()
            .payload
            .type_name()
            .to_string()
    }

    fn err(&self, op: &'static str, reason: impl core::fmt::Debug) -> IpcError {
        IpcError::Service {
            service: self.name.clone(),
            op,
            reason: format!("{reason:?}"),
        }
    }

    /// A publisher with its notifier. On a lossless service it waits for a
    /// full reader at most the domain's budget, then skips that reader for
    /// this sample and counts it in [`Publisher::undelivered`].
    pub fn publisher(&self) -> Result<Publisher<S, M>, IpcError> {
        let undelivered = Arc::new(AtomicU64::new(0));
        let counter = Arc::clone(&undelivered);
        let budget = self.lossless_budget;
        let publisher = self
            .pubsub
            .publisher_builder()
            .set_backpressure_handler(move |info: &iceoryx2::port::BackpressureInfo| {
                if info.elapsed_time < budget {
                    BackpressureAction::Retry
                } else {
                    counter.fetch_add(1, Ordering::Relaxed);
                    BackpressureAction::DiscardData
                }
            })
            .create()
            .map_err(|e| self.err("create publisher", e))?;
        let notifier = self
            .event
            .notifier_builder()
            .default_event_id(EventId::new(EVENT_SAMPLE))
            .create()
            .map_err(|e| self.err("create notifier", e))?;
        use iceoryx2::port::update_connections::UpdateConnections as _;
        publisher
            .update_connections()
            .map_err(|e| self.err("connect publisher", e))?;
        Ok(Publisher {
            name: self.name.clone(),
            publisher,
            notifier,
            seq: 0,
            undelivered,
            send_failures: 0,
        })
    }

    /// A subscriber with the full buffer the service allows, and its listener.
    pub fn subscriber(&self) -> Result<Subscriber<S, M>, IpcError> {
        self.subscriber_with_buffer(self.settings.subscriber_max_buffer)
    }

    /// A subscriber with a buffer of `buffer` samples (at most the service's).
    pub fn subscriber_with_buffer(&self, buffer: usize) -> Result<Subscriber<S, M>, IpcError> {
        let subscriber = self
            .pubsub
            .subscriber_builder()
            .buffer_size(buffer.clamp(1, self.settings.subscriber_max_buffer))
            .create()
            .map_err(|e| self.err("create subscriber", e))?;
        let listener = self.listener()?;
        use iceoryx2::port::update_connections::UpdateConnections as _;
        subscriber
            .update_connections()
            .map_err(|e| self.err("connect subscriber", e))?;
        Ok(Subscriber {
            name: self.name.clone(),
            subscriber,
            listener,
            expected_seq: Cell::new(None),
            received: Cell::new(0),
            lost: Cell::new(0),
        })
    }

    /// A bare listener on the topic's event service (deadline watching).
    pub fn listener(&self) -> Result<Listener<S>, IpcError> {
        self.event
            .listener_builder()
            .create()
            .map_err(|e| self.err("create listener", e))
    }

    /// Publishers currently registered on the service (dead ones included until cleaned).
    pub fn publisher_count(&self) -> usize {
        use iceoryx2::service::port_factory::PortFactory as _;
        self.pubsub.dynamic_config().number_of_publishers()
    }

    /// Subscribers currently registered on the service.
    pub fn subscriber_count(&self) -> usize {
        use iceoryx2::service::port_factory::PortFactory as _;
        self.pubsub.dynamic_config().number_of_subscribers()
    }
}

/// Why a sample could not be published.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum PublishError {
    /// No sample memory could be loaned.
    Loan,
    /// The sample could not be delivered.
    Send,
}

/// Typed publisher paired with a notifier; stamps `seq` and `publish_ns`.
pub struct Publisher<S: Service, M: Message> {
    name: String,
    publisher: iceoryx2::port::publisher::Publisher<S, M, ()>,
    notifier: Notifier<S>,
    seq: u64,
    undelivered: Arc<AtomicU64>,
    send_failures: u64,
}

impl<S: Service, M: Message> Publisher<S, M> {
    /// Service name.
    pub fn name(&self) -> &str {
        &self.name
    }

    /// Stamps the header (`seq`, `publish_ns`), sends the sample and wakes
    /// the readers. Returns the stamped sample as sent.
    pub fn publish(&mut self, sample: M) -> Result<M, PublishError> {
        let sent = self.publish_quiet(sample)?;
        self.notify();
        Ok(sent)
    }

    /// Wakes the readers (their listeners).
    pub fn notify(&self) {
        // A failed wake-up is not a lost sample: readers also drain on their
        // next wake-up. Deadline services report MissedDeadline here after
        // delivering, which must not stop the producer.
        let _ = self.notifier.notify();
    }

    /// Like [`Publisher::publish`] but without waking the readers: a wake-up
    /// is a system call for the publisher and a context switch for each
    /// reader, so a producer whose reader needs only some samples promptly
    /// sends the rest quietly and calls [`Publisher::notify`] when it matters.
    pub fn publish_quiet(&mut self, mut sample: M) -> Result<M, PublishError> {
        let header = sample.header_mut();
        header.seq = self.seq;
        header.publish_ns = monotonic_ns();
        let loaned = match self.publisher.loan_uninit() {
            Ok(loaned) => loaned,
            Err(_) => {
                self.send_failures += 1;
                return Err(PublishError::Loan);
            }
        };
        if loaned.write_payload(sample).send().is_err() {
            self.send_failures += 1;
            return Err(PublishError::Send);
        }
        self.seq += 1;
        Ok(sample)
    }

    /// Samples published so far.
    pub fn published(&self) -> u64 {
        self.seq
    }

    /// Samples that could not be published, plus deliveries skipped because a
    /// lossless reader stayed full beyond the budget.
    pub fn undelivered(&self) -> u64 {
        self.send_failures + self.undelivered.load(Ordering::Relaxed)
    }
}

/// Typed subscriber with its listener; counts sequence gaps of a single
/// publisher. Receiving takes `&self` (the counters are cells), so the
/// listener can stay attached to a WaitSet while samples are taken.
pub struct Subscriber<S: Service, M: Message> {
    name: String,
    subscriber: iceoryx2::port::subscriber::Subscriber<S, M, ()>,
    listener: Listener<S>,
    expected_seq: Cell<Option<u64>>,
    received: Cell<u64>,
    lost: Cell<u64>,
}

impl<S: Service, M: Message> Subscriber<S, M> {
    /// Service name.
    pub fn name(&self) -> &str {
        &self.name
    }

    /// Counts samples missing before the first one received as lost (a
    /// pipeline stage that exists before its publisher starts); by default
    /// the first sample received sets the baseline (a tool attaching late).
    pub fn expect_from_start(&self) {
        self.expected_seq.set(Some(0));
    }

    /// The listener, to attach to a WaitSet.
    pub fn listener(&self) -> &Listener<S> {
        &self.listener
    }

    /// Consumes pending wake-ups; call it when the WaitSet reports this
    /// listener, or the WaitSet keeps waking (100 % CPU).
    pub fn drain_events(&self) {
        let _ = self.listener.try_wait(|_| {});
    }

    /// Connects to publishers that appeared since the last call. Receiving
    /// does this too; a lossless publisher only waits for a reader that has
    /// connected, so a pipeline stage connects before it reports ready.
    pub fn connect(&self) -> Result<(), IpcError> {
        use iceoryx2::port::update_connections::UpdateConnections as _;
        self.subscriber
            .update_connections()
            .map_err(|e| IpcError::Service {
                service: self.name.clone(),
                op: "connect subscriber",
                reason: format!("{e:?}"),
            })
    }

    /// The oldest pending sample, copied out of shared memory.
    pub fn receive(&self) -> Option<M> {
        let sample = match self.subscriber.receive() {
            Ok(Some(sample)) => *sample.payload(),
            _ => return None,
        };
        self.received.set(self.received.get() + 1);
        let seq = sample.header().seq;
        if let Some(expected) = self.expected_seq.get()
            && seq > expected
        {
            self.lost.set(self.lost.get() + (seq - expected));
        }
        // A lower sequence number means the publisher restarted: not a loss.
        self.expected_seq.set(Some(seq.wrapping_add(1)));
        Some(sample)
    }

    /// True when a sample is pending; reads shared memory only (no system call).
    pub fn has_samples(&self) -> bool {
        self.subscriber.has_samples().unwrap_or(false)
    }

    /// The newest pending sample, draining the others and the wake-ups;
    /// costs no system call when nothing is pending. For a subscriber whose
    /// listener is not attached to a WaitSet (a WaitSet needs its wake-ups
    /// drained even without samples: use [`Subscriber::latest`]).
    pub fn newest(&self) -> Option<M> {
        if self.has_samples() {
            self.latest()
        } else {
            None
        }
    }

    /// Drains every pending sample and wake-up; returns the newest sample.
    pub fn latest(&self) -> Option<M> {
        self.drain_events();
        let mut newest = None;
        while let Some(sample) = self.receive() {
            newest = Some(sample);
        }
        newest
    }

    /// Samples received so far.
    pub fn received(&self) -> u64 {
        self.received.get()
    }

    /// Samples missed (sequence gaps), when the topic has one publisher.
    pub fn lost(&self) -> u64 {
        self.lost.get()
    }
}
