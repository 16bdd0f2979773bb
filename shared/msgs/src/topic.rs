//! The topic registry: every topic's name and payload type, in one place.

use crate::{Baro, Gnss, Header, Heading, Health, Heartbeat, Imu, Nav, Session, Step};
use core::fmt::Debug;
use iceoryx2::prelude::ZeroCopySend;

/// The PNS topics (`../shared/DESIGN.md` §3).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum Topic {
    /// What the source says about itself (declination, reference point, rate).
    Session,
    /// Raw accelerometer, gyroscope and magnetometer samples.
    Imu,
    /// Barometer samples.
    Baro,
    /// GNSS fixes.
    Gnss,
    /// Fused heading, per IMU sample.
    Heading,
    /// Detected steps with their azimuth of walk.
    Steps,
    /// Navigation solution, per step.
    Nav,
    /// Process liveness and counters.
    Heartbeat,
    /// Per-process health from the supervisor.
    Health,
}

impl Topic {
    /// Every topic, in pipeline order.
    pub const ALL: [Topic; 9] = [
        Topic::Session,
        Topic::Imu,
        Topic::Baro,
        Topic::Gnss,
        Topic::Heading,
        Topic::Steps,
        Topic::Nav,
        Topic::Heartbeat,
        Topic::Health,
    ];

    /// Topic name; the service name is the configured prefix followed by it.
    pub fn name(self) -> &'static str {
        match self {
            Topic::Session => "session",
            Topic::Imu => "imu",
            Topic::Baro => "baro",
            Topic::Gnss => "gnss",
            Topic::Heading => "heading",
            Topic::Steps => "steps",
            Topic::Nav => "nav",
            Topic::Heartbeat => "heartbeat",
            Topic::Health => "health",
        }
    }

    /// The topic whose name is `name`.
    pub fn from_name(name: &str) -> Option<Topic> {
        Topic::ALL.into_iter().find(|t| t.name() == name)
    }

    /// Versioned type name of the payload, as given to `#[type_name]`.
    pub fn type_name(self) -> &'static str {
        match self {
            Topic::Session => Session::TYPE_NAME,
            Topic::Imu => Imu::TYPE_NAME,
            Topic::Baro => Baro::TYPE_NAME,
            Topic::Gnss => Gnss::TYPE_NAME,
            Topic::Heading => Heading::TYPE_NAME,
            Topic::Steps => Step::TYPE_NAME,
            Topic::Nav => Nav::TYPE_NAME,
            Topic::Heartbeat => Heartbeat::TYPE_NAME,
            Topic::Health => Health::TYPE_NAME,
        }
    }

    /// Payload size in bytes.
    pub fn payload_size(self) -> usize {
        match self {
            Topic::Session => size_of::<Session>(),
            Topic::Imu => size_of::<Imu>(),
            Topic::Baro => size_of::<Baro>(),
            Topic::Gnss => size_of::<Gnss>(),
            Topic::Heading => size_of::<Heading>(),
            Topic::Steps => size_of::<Step>(),
            Topic::Nav => size_of::<Nav>(),
            Topic::Heartbeat => size_of::<Heartbeat>(),
            Topic::Health => size_of::<Health>(),
        }
    }
}

impl core::fmt::Display for Topic {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.write_str(self.name())
    }
}

/// A sample type that travels on a topic. `Pod`: a sample is exactly its
/// bytes, so tools can record and replay it through a safe byte view.
pub trait Message:
    ZeroCopySend + bytemuck::Pod + Copy + Default + Debug + PartialEq + Send + 'static
{
    /// The topic it travels on.
    const TOPIC: Topic;
    /// Its versioned type name (the same string as its `#[type_name]`;
    /// `pns-ipc` tests that iceoryx2 registers exactly this name).
    const TYPE_NAME: &'static str;
    /// The header.
    fn header(&self) -> &Header;
    /// The header, to stamp.
    fn header_mut(&mut self) -> &mut Header;
}

macro_rules! message {
    ($ty:ty, $topic:expr, $name:literal) => {
        impl Message for $ty {
            const TOPIC: Topic = $topic;
            const TYPE_NAME: &'static str = $name;
            fn header(&self) -> &Header {
                &self.header
            }
            fn header_mut(&mut self) -> &mut Header {
                &mut self.header
            }
        }
    };
}

message!(Session, Topic::Session, "pns::Session/v1");
message!(Imu, Topic::Imu, "pns::Imu/v1");
message!(Baro, Topic::Baro, "pns::Baro/v1");
message!(Gnss, Topic::Gnss, "pns::Gnss/v1");
message!(Heading, Topic::Heading, "pns::Heading/v2");
message!(Step, Topic::Steps, "pns::Step/v2");
message!(Nav, Topic::Nav, "pns::Nav/v3");
message!(Heartbeat, Topic::Heartbeat, "pns::Heartbeat/v4");
message!(Health, Topic::Health, "pns::Health/v2");
