//! A PNS domain: the iceoryx2 configuration, the service-name prefix and
//! the delivery mode that every process of one running system shares.

use crate::IpcError;
use crate::ports::TopicService;
use crate::topics::{Delivery, EVENT_PUBLISHER_DIED, service_settings, wakes_a_stage};
use crate::wakeup::{WakeupMode, semaphore_name};
use iceoryx2::config::Config;
use iceoryx2::node::{Node, NodeBuilder};
use iceoryx2::prelude::{EventId, FileName, NodeName, SemanticString, ServiceName};
use iceoryx2::service::Service;
use pns_msgs::Message;
use std::path::Path;
use std::time::Duration;

/// The project's iceoryx2 configuration, compiled in; used when no file is given.
pub const EMBEDDED_ICEORYX2_CONFIG: &str = include_str!("../../../config/iceoryx2.toml");

/// Loads an iceoryx2 configuration from `path` (or the embedded project file)
/// and, with `domain`, replaces its file prefix so that the running system
/// is a separate domain (its own shared-memory files and node registry).
pub fn load_iceoryx2_config(path: Option<&Path>, domain: Option<&str>) -> Result<Config, IpcError> {
    let (text, origin) = match path {
        Some(path) => (
            std::fs::read_to_string(path).map_err(|e| IpcError::Config {
                origin: path.display().to_string(),
                reason: e.to_string(),
            })?,
            path.display().to_string(),
        ),
        None => (
            EMBEDDED_ICEORYX2_CONFIG.to_owned(),
            "embedded config/iceoryx2.toml".to_owned(),
        ),
    };
    let mut config: Config = toml::from_str(&text).map_err(|e| IpcError::Config {
        origin: origin.clone(),
        reason: e.to_string(),
    })?;
    if let Some(domain) = domain.filter(|d| !d.is_empty()) {
        config.global.prefix = FileName::new(domain.as_bytes()).map_err(|e| IpcError::Config {
            origin,
            reason: format!("domain {domain:?} is not a valid file-name prefix ({e:?})"),
        })?;
    }
    Ok(config)
}

/// What every process of one running system agrees on.
#[derive(Debug, Clone)]
pub struct Domain {
    config: Config,
    prefix: String,
    delivery: Delivery,
    lossless_budget: Duration,
    wakeup: WakeupMode,
}

impl Domain {
    /// A domain with service names `prefix` + topic (e.g. `pns/` + `imu`).
    /// `lossless_budget` bounds how long a lossless publisher waits for one
    /// slow reader before it skips it (and counts the skipped sample).
    pub fn new(
        config: Config,
        prefix: &str,
        delivery: Delivery,
        lossless_budget: Duration,
    ) -> Result<Self, IpcError> {
        let probe = format!("{prefix}heartbeat");
        ServiceName::new(&probe).map_err(|e| IpcError::Config {
            origin: "service prefix".to_owned(),
            reason: format!("{prefix:?} does not make valid service names ({e:?})"),
        })?;
        Ok(Self {
            config,
            prefix: prefix.to_owned(),
            delivery,
            lossless_budget,
            wakeup: WakeupMode::default(),
        })
    }

    /// How the stages of this domain sleep on their inputs.
    pub fn with_wakeup(mut self, wakeup: WakeupMode) -> Self {
        self.wakeup = wakeup;
        self
    }

    /// How the stages sleep on their inputs.
    pub fn wakeup(&self) -> WakeupMode {
        self.wakeup
    }

    /// The wake-up semaphore of a topic a stage sleeps on, when the stages
    /// sleep on semaphores (None for the other topics, and for every topic
    /// when they sleep on iceoryx2's events): its reader sleeps on it, its
    /// writers post it.
    pub fn wakeup_name(&self, topic: pns_msgs::Topic) -> Option<String> {
        (self.wakeup == WakeupMode::Futex && wakes_a_stage(topic))
            .then(|| semaphore_name(&self.file_prefix(), &self.service_name(topic)))
    }

    /// The iceoryx2 configuration.
    pub fn config(&self) -> &Config {
        &self.config
    }

    /// The service-name prefix.
    pub fn prefix(&self) -> &str {
        &self.prefix
    }

    /// The delivery mode.
    pub fn delivery(&self) -> Delivery {
        self.delivery
    }

    /// How long a lossless publisher waits for a slow reader.
    pub fn lossless_budget(&self) -> Duration {
        self.lossless_budget
    }

    /// The iceoryx2 file prefix (the domain name).
    pub fn file_prefix(&self) -> String {
        self.config.global.prefix.to_string()
    }

    /// Full service name of a topic.
    pub fn service_name(&self, topic: pns_msgs::Topic) -> String {
        format!("{}{}", self.prefix, topic.name())
    }

    /// Creates a node named `name` in this domain.
    pub fn node<S: Service>(&self, name: &str) -> Result<Node<S>, IpcError> {
        let node_name = NodeName::new(name).map_err(|e| IpcError::Node {
            name: name.to_owned(),
            reason: format!("invalid node name ({e:?})"),
        })?;
        NodeBuilder::new()
            .name(&node_name)
            .config(&self.config)
            .create::<S>()
            .map_err(|e| IpcError::Node {
                name: name.to_owned(),
                reason: format!("{e:?}"),
            })
    }

    fn names<M: Message>(&self) -> Result<(String, ServiceName), IpcError> {
        let name = self.service_name(M::TOPIC);
        let service_name = ServiceName::new(&name).map_err(|e| IpcError::Service {
            service: name.clone(),
            op: "name",
            reason: format!("{e:?}"),
        })?;
        Ok((name, service_name))
    }

    /// Opens (or creates) the topic's services with the project's settings:
    /// what the pipeline processes and the supervisor do.
    pub fn open<S: Service, M: Message>(
        &self,
        node: &Node<S>,
    ) -> Result<TopicService<S, M>, IpcError> {
        let (name, service_name) = self.names::<M>()?;
        let settings = service_settings(M::TOPIC, self.delivery);
        let err = |op: &'static str, reason: String| IpcError::Service {
            service: name.clone(),
            op,
            reason,
        };
        let pubsub = node
            .service_builder(&service_name)
            .publish_subscribe::<M>()
            .subscriber_max_buffer_size(settings.subscriber_max_buffer)
            .history_size(settings.history)
            .max_publishers(settings.max_publishers)
            .max_subscribers(settings.max_subscribers)
            .max_nodes(settings.max_nodes)
            .enable_safe_overflow(settings.safe_overflow)
            .open_or_create()
            .map_err(|e| err("open publish-subscribe", format!("{e:?}")))?;
        let event = node
            .service_builder(&service_name)
            .event()
            .max_notifiers(settings.max_publishers)
            .max_listeners(settings.max_subscribers + 2)
            .max_nodes(settings.max_nodes)
            .notifier_dead_event(EventId::new(EVENT_PUBLISHER_DIED))
            .open_or_create()
            .map_err(|e| err("open event", format!("{e:?}")))?;
        Ok(
            TopicService::new(name, pubsub, event, settings, self.lossless_budget)
                .with_wakeup(self.wakeup_name(M::TOPIC)),
        )
    }

    /// Opens an existing topic without imposing settings: what tools do to
    /// attach to a running system of either delivery mode. Fails with
    /// `IpcError::Service` when nothing runs there.
    pub fn attach<S: Service, M: Message>(
        &self,
        node: &Node<S>,
    ) -> Result<TopicService<S, M>, IpcError> {
        let (name, service_name) = self.names::<M>()?;
        let err = |op: &'static str, reason: String| IpcError::Service {
            service: name.clone(),
            op,
            reason,
        };
        let pubsub = node
            .service_builder(&service_name)
            .publish_subscribe::<M>()
            .open()
            .map_err(|e| err("attach to publish-subscribe", format!("{e:?}")))?;
        let event = node
            .service_builder(&service_name)
            .event()
            .open()
            .map_err(|e| err("attach to event", format!("{e:?}")))?;
        let mut settings = service_settings(M::TOPIC, self.delivery);
        {
            use iceoryx2::service::port_factory::PortFactory as _;
            let existing = pubsub.static_config();
            settings.subscriber_max_buffer = existing.subscriber_max_buffer_size();
            settings.safe_overflow = existing.has_safe_overflow();
            settings.history = existing.history_size();
        }
        Ok(
            TopicService::new(name, pubsub, event, settings, self.lossless_budget)
                .with_wakeup(self.wakeup_name(M::TOPIC)),
        )
    }
}
