//! One drive loop for every pipeline stage, whatever carries its samples.
//!
//! A stage (acquisition, heading, navigation) reads its inputs through
//! [`Inbox`]es and writes its outputs through [`Outbox`]es, one per topic;
//! everything else a running stage does — the start-up handshake, waiting
//! for input, heartbeats, the supervisor's health, the end of stream,
//! lingering for its consumer, shutdown — goes through a [`Link`] and is
//! sequenced by [`drive`]. iceoryx2 ([`crate::IoxLink`], the ports of this
//! crate), the in-process twin (crossbeam channels, [`Direct`]) and the
//! benchmark's socket transport implement the same traits, so the three
//! run the same loop.
//!
//! End of stream: a stage that ends sends one end-of-stream sample
//! ([`FLAG_END_OF_STREAM`]) on every sample topic it publishes (`session`,
//! a description, gets none), whatever the transport.

use crate::telemetry::ProcessStats;
use crate::{IpcError, PublishError, Wake};
use pns_msgs::{FLAG_END_OF_STREAM, Header, Health, Message, run_state};
use std::time::Duration;

/// Where a stage sends one topic.
pub trait Outbox<M: Message> {
    /// Stamps the header (`seq`, `publish_ns`), sends the sample and wakes
    /// the readers; returns the sample as sent.
    fn send(&mut self, sample: M) -> Result<M, PublishError>;
    /// As [`Outbox::send`] without waking the readers (see
    /// [`crate::Publisher::publish_quiet`]).
    fn send_quiet(&mut self, sample: M) -> Result<M, PublishError> {
        self.send(sample)
    }
    /// Wakes the readers.
    fn wake(&mut self) {}
    /// Hands history to readers that connected since the last sample.
    fn update_connections(&mut self) {}
    /// Deliveries that failed or were skipped so far.
    fn undelivered(&self) -> u64 {
        0
    }
}

/// Where a stage receives one topic.
pub trait Inbox<M: Message> {
    /// The oldest pending sample; None when nothing is pending. The inbox
    /// a stage sleeps on may block here instead of in [`Link::wait`].
    fn receive(&mut self) -> Option<M>;
    /// The newest pending sample, dropping the older ones.
    fn newest(&mut self) -> Option<M> {
        let mut newest = None;
        while let Some(sample) = self.receive() {
            newest = Some(sample);
        }
        newest
    }
    /// Consumes pending wake-ups (transports with events).
    fn drain_wakeups(&mut self) {}
    /// Samples lost on the way so far.
    fn lost(&self) -> u64 {
        0
    }
    /// True once the input can bring nothing more (its sender is gone).
    fn closed(&self) -> bool {
        false
    }
}

/// What an outbox without a publisher of its own keeps of its sends (the
/// in-process twin's channels, the benchmark's sockets): the next
/// sequence number, and the sends that failed.
#[derive(Debug, Clone, Copy, Default)]
pub struct SendCount {
    seq: u64,
    undelivered: u64,
}

impl SendCount {
    /// `sample` stamped as a publisher stamps it: the next `seq`, and
    /// `publish_ns` now.
    pub fn stamp<M: Message>(&self, mut sample: M) -> M {
        let header = sample.header_mut();
        header.seq = self.seq;
        header.publish_ns = crate::clock::monotonic_ns();
        sample
    }

    /// The stamped sample went out.
    pub fn sent(&mut self) {
        self.seq += 1;
    }

    /// The stamped sample did not go out: counted, and the error to return.
    pub fn failed(&mut self) -> PublishError {
        self.undelivered += 1;
        PublishError::Send
    }

    /// Sends that failed so far.
    pub fn undelivered(&self) -> u64 {
        self.undelivered
    }
}

/// Sends `sample` and counts it: published (with its latency) or dropped;
/// then wakes the readers, timed.
pub fn send_counted<M: Message>(out: &mut impl Outbox<M>, stats: &mut ProcessStats, sample: M) {
    send_quiet_counted(out, stats, sample);
    wake_timed(out, stats);
}

/// Wakes the readers of `out`, and times the wake-up calls.
pub fn wake_timed<M: Message>(out: &mut impl Outbox<M>, stats: &mut ProcessStats) {
    let started = crate::clock::monotonic_ns();
    out.wake();
    stats.notified(started);
}

/// [`send_counted`] without waking the readers.
pub fn send_quiet_counted<M: Message>(
    out: &mut impl Outbox<M>,
    stats: &mut ProcessStats,
    sample: M,
) {
    match out.send_quiet(sample) {
        Ok(sent) => stats.published(sent.header()),
        Err(_) => stats.samples_dropped += 1,
    }
}

/// Takes each sample of one input once: a source's sensor times only
/// increase, and a restarted acquisition resumes from its predecessor's
/// last heartbeat, so the few samples published after it come again.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Fresh {
    last_ns: Option<u64>,
    /// Samples not later than the one before them, skipped.
    pub resent: u64,
}

impl Fresh {
    /// True for a sample later than every one before it.
    pub fn admit(&mut self, sensor_time_ns: u64) -> bool {
        if self.last_ns.is_some_and(|last| sensor_time_ns <= last) {
            self.resent += 1;
            return false;
        }
        self.last_ns = Some(sensor_time_ns);
        true
    }
}

/// An empty sample of `M` flagged as the end of the stream, at `header`'s times.
pub fn end_of_stream<M: Message>(header: Header) -> M {
    let mut sample = M::default();
    *sample.header_mut() = Header {
        flags: FLAG_END_OF_STREAM,
        ..header
    };
    sample
}

/// How the start-up handshake ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Start {
    /// Inputs are connected (or the go signal came): run.
    Ready,
    /// A termination request arrived meanwhile.
    Stopped,
    /// The inputs did not appear within this long.
    TimedOut(Duration),
}

/// What the supervisor's health topic brought since the last look.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum HealthNews {
    /// A new health sample.
    Fresh(Health),
    /// None for too long: nobody is watching.
    Silent,
    /// Nothing new.
    Nothing,
}

/// The transport's side of a running stage: everything but its samples.
pub trait Link {
    /// The start-up handshake (heartbeats meanwhile).
    fn start(&mut self, stats: &mut ProcessStats) -> Result<Start, IpcError>;
    /// Sleeps until input may be pending, at most until the next heartbeat.
    fn wait(&mut self) -> Wake;
    /// After a wake-up was handled: `received` tells whether input came.
    fn handled(&mut self, _wake: Wake, _received: bool, _stats: &mut ProcessStats) {}
    /// Beats now.
    fn beat(&mut self, stats: &mut ProcessStats, state: u32);
    /// Beats when a heartbeat is due.
    fn beat_if_due(&mut self, stats: &mut ProcessStats, state: u32);
    /// The heartbeat period: the longest a stage may block on anything.
    fn period(&self) -> Duration {
        Duration::from_millis(100)
    }
    /// True when a termination request is pending (a look, no wait).
    fn stop_requested(&mut self) -> bool {
        false
    }
    /// Sleeps until the monotonic clock reaches `due_ns`, beating
    /// meanwhile; false on a termination request.
    fn sleep_until(&mut self, _due_ns: u64, _stats: &mut ProcessStats) -> bool {
        true
    }
    /// The input rate became known (`session`): a paced run now watches
    /// the input with a deadline.
    fn watch_rate(&mut self, _rate_hz: f64) -> Result<(), IpcError> {
        Ok(())
    }
    /// The supervisor's health, when there is a supervisor.
    fn health(&mut self) -> HealthNews {
        HealthNews::Nothing
    }
    /// After the end of stream: keeps the outputs alive until the consumer
    /// is done (supervised runs), beating `FINISHED`.
    fn linger(&mut self, _stats: &mut ProcessStats) {}
}

/// What one look at a stage's inputs led to.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Flow {
    /// Go on.
    Continue,
    /// The input ended: send the end of stream and finish.
    EndOfStream,
    /// Stop now (termination request, or the input broke off).
    Stop,
}

/// How a stage's run ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Outcome {
    /// The input ended and the end of stream went out.
    Finished,
    /// Stopped before the end (a termination request, or the input broke off).
    Stopped,
}

/// The inputs did not appear within this long.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
#[error("{0:?}")]
pub struct StartTimedOut(pub Duration);

/// A transport-free stage as [`drive`] runs it.
pub trait Stage<L: Link> {
    /// Why it fails.
    type Error: From<IpcError> + From<StartTimedOut>;
    /// The heartbeat state while starting up.
    const START_STATE: u32 = run_state::STARTING;
    /// Handles the input pending after a wake-up.
    fn poll(
        &mut self,
        wake: Wake,
        link: &mut L,
        stats: &mut ProcessStats,
    ) -> Result<Flow, Self::Error>;
    /// Sends the end of stream on every topic it publishes, and closes its
    /// outputs.
    fn end_of_stream(&mut self, link: &mut L, stats: &mut ProcessStats) -> Result<(), Self::Error>;
    /// Closes its outputs on a stop.
    fn stop(&mut self, _stats: &mut ProcessStats) -> Result<(), Self::Error> {
        Ok(())
    }
}

/// Runs `stage` over `link` from the start-up handshake to the end of
/// stream (or a stop): `START_STATE`, then `RUNNING` heartbeats while it
/// polls its inputs, then `FINISHED` (after the end of stream, then it
/// lingers) or `STOPPING`.
pub fn drive<L: Link, St: Stage<L>>(
    stage: &mut St,
    link: &mut L,
    stats: &mut ProcessStats,
) -> Result<Outcome, St::Error> {
    link.beat(stats, St::START_STATE);
    match link.start(stats)? {
        Start::Ready => {}
        Start::Stopped => return Ok(Outcome::Stopped),
        Start::TimedOut(timeout) => return Err(StartTimedOut(timeout).into()),
    }
    if St::START_STATE != run_state::RUNNING {
        link.beat(stats, run_state::RUNNING);
    }
    loop {
        let wake = link.wait();
        stats.woke();
        stats.loop_count += 1;
        let before = stats.samples_in;
        let flow = if wake.stop {
            Flow::Stop
        } else {
            stage.poll(wake, link, stats)?
        };
        match flow {
            Flow::Continue => {
                link.handled(wake, stats.samples_in > before, stats);
                link.beat_if_due(stats, run_state::RUNNING);
            }
            Flow::EndOfStream => {
                link.handled(wake, stats.samples_in > before, stats);
                break;
            }
            Flow::Stop => {
                stage.stop(stats)?;
                link.beat(stats, run_state::STOPPING);
                return Ok(Outcome::Stopped);
            }
        }
    }
    stage.end_of_stream(link, stats)?;
    link.beat(stats, run_state::FINISHED);
    link.linger(stats);
    Ok(Outcome::Finished)
}

/// The link of a stage whose transport blocks in its inbox and has no
/// supervisor (the in-process twin, the benchmark): no heartbeats, no
/// handshake, never a stop request; a paced source sleeps.
#[derive(Debug, Clone, Copy, Default)]
pub struct Direct;

impl Link for Direct {
    fn start(&mut self, _stats: &mut ProcessStats) -> Result<Start, IpcError> {
        Ok(Start::Ready)
    }

    fn wait(&mut self) -> Wake {
        Wake::default()
    }

    fn beat(&mut self, _stats: &mut ProcessStats, _state: u32) {}

    fn beat_if_due(&mut self, _stats: &mut ProcessStats, _state: u32) {}

    fn sleep_until(&mut self, due_ns: u64, _stats: &mut ProcessStats) -> bool {
        let now = crate::clock::monotonic_ns();
        if due_ns > now {
            std::thread::sleep(Duration::from_nanos(due_ns - now));
        }
        true
    }
}

#[cfg(test)]
mod tests {
    use super::Fresh;

    #[test]
    fn a_sample_not_later_than_the_last_is_taken_once() {
        let mut fresh = Fresh::default();
        let taken: Vec<u64> = [10, 20, 30, 20, 30, 40]
            .into_iter()
            .filter(|t| fresh.admit(*t))
            .collect();
        assert_eq!(taken, [10, 20, 30, 40]);
        assert_eq!(fresh.resent, 2);
    }
}
