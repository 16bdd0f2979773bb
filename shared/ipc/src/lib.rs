//! The one place in PNS that knows iceoryx2 patterns: the domain (config,
//! service prefix, delivery mode), every topic's service settings, typed
//! ports paired with events, heartbeat telemetry and the shared clock.
//!
//! Everything is generic over the iceoryx2 service variant: processes use
//! [`ipc::Service`], tests can run the same wiring in one process with
//! [`local::Service`].

pub mod clock;
mod domain;
mod ports;
pub mod telemetry;
pub mod topics;

pub use domain::{Domain, EMBEDDED_ICEORYX2_CONFIG, load_iceoryx2_config};
pub use ports::{PublishError, Publisher, Subscriber, TopicService};
pub use topics::{Delivery, ServiceSettings, service_settings};

/// The iceoryx2 items services need next to this crate's, so that apps
/// depend on one IPC crate.
pub use iceoryx2::node::{Node, NodeState, NodeView};
pub use iceoryx2::port::listener::Listener;
pub use iceoryx2::prelude::{
    CallbackProgression, WaitSet, WaitSetAttachmentId, WaitSetBuilder, WaitSetGuard, ipc, local,
};
pub use iceoryx2::service::Service;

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
}
