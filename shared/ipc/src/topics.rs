//! Every service's settings, in one place, so that every process (and every
//! tool) opens identical services. Whoever creates a service fixes these;
//! a later opener with different ones fails to open it.

use pns_msgs::Topic;

/// How samples travel when a reader falls behind.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Delivery {
    /// Live sensors: never block on a slow reader; the oldest samples are
    /// overwritten and the reader counts the sequence gap.
    Live,
    /// Replay and as-fast-as-possible runs: publishers wait for readers, so
    /// nothing is lost and a replay gives the same answer every time. A
    /// reader that does not drain within the budget is skipped, and the
    /// skipped sample is counted.
    Lossless,
}

impl Delivery {
    /// Name used in configuration and summaries.
    pub fn name(self) -> &'static str {
        match self {
            Delivery::Live => "live",
            Delivery::Lossless => "lossless",
        }
    }
}

/// Event id notified after each sample.
pub const EVENT_SAMPLE: usize = 0;
/// Event id emitted to listeners when a dead node's notifier is cleaned up.
pub const EVENT_PUBLISHER_DIED: usize = 1;

/// Settings of a topic's publish-subscribe service and its paired event service.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ServiceSettings {
    /// The topic.
    pub topic: Topic,
    /// Largest buffer a subscriber may ask for, in samples; also the pipeline's subscriber buffer.
    pub subscriber_max_buffer: usize,
    /// Samples a late subscriber receives on connecting.
    pub history: usize,
    /// Publisher ports (a restarted process needs a slot until its dead predecessor is cleaned).
    pub max_publishers: usize,
    /// Subscriber ports: the pipeline's plus tools that attach.
    pub max_subscribers: usize,
    /// Nodes that may open the service.
    pub max_nodes: usize,
    /// Overwrite the oldest sample instead of waiting for a slow reader.
    pub safe_overflow: bool,
}

/// Subscribers budgeted on every topic beyond the pipeline's own: tools
/// (`pns echo`, `pns top`, `pns record`; one port per topic each) and the
/// official `iox2` CLI. A tool attaching never takes a slot the pipeline
/// needs (restarted processes get theirs from `max_publishers` and the
/// pipeline count), and never holds a publisher up: see
/// [`crate::TOOL_PORT_NAME`]. Each tool is one node, within `max_nodes`.
pub const TOOL_SUBSCRIBERS: usize = 6;

/// Connections a subscriber keeps to publishers that went away with
/// samples still unread, until it has read them: a restarted process's dead
/// predecessor. What bounds them is how many publishers die while the
/// reader reads nothing: twice the largest publisher budget (a slot freed
/// and taken again before the reader caught up). Beyond it iceoryx2 drops
/// a gone connection without data first, else that dead publisher's
/// unread samples, with a warning: a paused `pns echo` while a stage
/// crash-loops. iceoryx2 scans all of them, used or not, on every
/// receive: at its default of 128 an empty look at a topic cost
/// navigation about 900 instructions, about ten looks per wake-up. Set on
/// every domain's configuration ([`crate::Domain::new`]).
pub const EXPIRED_CONNECTIONS: usize = 16;

/// The settings of `topic` under `delivery`.
pub fn service_settings(topic: Topic, delivery: Delivery) -> ServiceSettings {
    // (buffer, history, publishers, pipeline subscribers)
    let (subscriber_max_buffer, history, max_publishers, pipeline_subscribers) = match topic {
        // Published once; history 1 so a (re)started process still gets it.
        Topic::Session => (4, 1, 2, 2),
        // 2.5 s at 100 Hz: a reader may be descheduled that long in live mode.
        Topic::Imu => (256, 0, 2, 1),
        Topic::Baro => (128, 0, 2, 2),
        Topic::Gnss => (32, 0, 2, 2),
        Topic::Heading => (256, 0, 2, 1),
        Topic::Steps => (64, 0, 2, 1),
        // A tool that attaches late still sees the latest solution.
        Topic::Nav => (64, 1, 2, 1),
        // Four processes plus restarted ones awaiting dead-node cleanup.
        Topic::Heartbeat => (64, 0, 8, 1),
        Topic::Health => (16, 1, 2, 2),
    };
    let monitoring = matches!(topic, Topic::Heartbeat | Topic::Health);
    ServiceSettings {
        topic,
        subscriber_max_buffer,
        history,
        max_publishers,
        max_subscribers: pipeline_subscribers + TOOL_SUBSCRIBERS,
        max_nodes: 16,
        // Monitoring never blocks anybody; data topics follow the delivery mode.
        safe_overflow: monitoring || delivery == Delivery::Live,
    }
}

/// The topics a pipeline stage sleeps on (heading on `imu`, navigation on
/// `steps`): their writers post the readers' wake-up semaphores
/// ([`crate::wakeup`]).
pub fn wakes_a_stage(topic: Topic) -> bool {
    matches!(topic, Topic::Imu | Topic::Steps)
}

/// Heading wakes navigation through the `steps` event: after the heading
/// sample that completes a step (both are then readable), and otherwise
/// every this many heading samples, so that navigation drains its `heading`
/// buffer long before it fills. Navigation needs a heading sample promptly
/// only when it releases a step; waking it for every sample cost a context
/// switch and a handful of system calls each. Navigation's input deadline
/// allows for this cadence.
pub fn steps_wake_every(delivery: Delivery) -> u32 {
    let buffer = service_settings(Topic::Heading, delivery).subscriber_max_buffer;
    u32::try_from(buffer / 32).unwrap_or(8).max(1)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn live_data_topics_overwrite_and_lossless_ones_wait() {
        for topic in [Topic::Imu, Topic::Heading, Topic::Steps, Topic::Nav] {
            assert!(service_settings(topic, Delivery::Live).safe_overflow);
            assert!(!service_settings(topic, Delivery::Lossless).safe_overflow);
        }
    }

    #[test]
    fn monitoring_topics_never_block() {
        for delivery in [Delivery::Live, Delivery::Lossless] {
            assert!(service_settings(Topic::Heartbeat, delivery).safe_overflow);
            assert!(service_settings(Topic::Health, delivery).safe_overflow);
        }
    }

    #[test]
    fn navigation_is_woken_well_before_its_heading_buffer_fills() {
        for delivery in [Delivery::Live, Delivery::Lossless] {
            let every = steps_wake_every(delivery) as usize;
            let buffer = service_settings(Topic::Heading, delivery).subscriber_max_buffer;
            assert!(every >= 1 && every * 8 <= buffer, "{every} of {buffer}");
        }
    }

    #[test]
    fn a_reader_keeps_every_gone_publisher_of_a_topic() {
        for topic in Topic::ALL {
            let s = service_settings(topic, Delivery::Live);
            assert!(EXPIRED_CONNECTIONS >= 2 * s.max_publishers, "{topic}");
        }
    }

    #[test]
    fn history_fits_in_the_buffer() {
        for topic in Topic::ALL {
            let s = service_settings(topic, Delivery::Lossless);
            assert!(s.history <= s.subscriber_max_buffer, "{topic}");
            assert!(s.max_subscribers > TOOL_SUBSCRIBERS, "{topic}");
        }
    }
}
