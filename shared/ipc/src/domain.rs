//! A PNS domain: the iceoryx2 configuration, the service-name prefix and
//! the delivery mode that every process of one running system shares.

use crate::IpcError;
use crate::ports::TopicService;
use crate::topics::{
    Delivery, EVENT_PUBLISHER_DIED, EXPIRED_CONNECTIONS, service_settings, wakes_a_stage,
};
use crate::trust;
use crate::wakeup::{WakeupMode, semaphore_name};
use iceoryx2::config::Config;
use iceoryx2::node::{Node, NodeBuilder};
use iceoryx2::prelude::{EventId, FileName, NodeName, SemanticString, ServiceName};
use iceoryx2::service::Service;
use pns_msgs::Message;
use std::os::unix::ffi::OsStrExt;
use std::os::unix::fs::OpenOptionsExt;
use std::path::{Path, PathBuf};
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

/// Makes `config` iceoryx2's process-wide configuration, once per process.
///
/// iceoryx2 falls back on its global configuration where it has no other:
/// removing a dead node whose details are gone (a process killed while its
/// node was being created) it looks in the default domain, so such a node
/// of any other domain is never removed, and, with no iceoryx2 config file
/// in the working directory (`config/iceoryx2.toml`), the user's or the
/// system's, the lookup warns "No config file was loaded, a config with
/// default values will be used." on any command run outside the
/// repository. iceoryx2 0.10 sets its global configuration only from a
/// file: a private one (in the temporary directory, else in iceoryx2's own
/// root, which [`trust::check_root`] found to be ours), removed at once.
fn adopt_as_global(config: &Config, root: &Path) {
    static ONCE: std::sync::Once = std::sync::Once::new();
    ONCE.call_once(|| {
        let Ok(text) = toml::to_string(config) else {
            tracing::warn!(
                "iceoryx2: this configuration cannot be written as TOML: it is not made the global one"
            );
            return;
        };
        let name = format!(
            "pns-iceoryx2-{}-{}.toml",
            std::process::id(),
            crate::clock::monotonic_ns()
        );
        let adopted = [std::env::temp_dir(), root.to_path_buf()]
            .iter()
            .any(|dir| adopt_through(&dir.join(&name), &text));
        if !adopted {
            tracing::warn!(
                "iceoryx2: neither {} nor {} takes a private file: its configuration is not made the global one",
                std::env::temp_dir().display(),
                root.display()
            );
        }
    });
}

/// Writes `text` to a new private file at `path`, makes it iceoryx2's
/// global configuration and removes it; true when it was taken.
fn adopt_through(path: &Path, text: &str) -> bool {
    let written = std::fs::OpenOptions::new()
        .write(true)
        .create_new(true)
        .mode(0o600)
        .open(path)
        .and_then(|mut f| std::io::Write::write_all(&mut f, text.as_bytes()));
    let taken = written.is_ok()
        && iceoryx2::prelude::FilePath::new(path.as_os_str().as_bytes())
            .is_ok_and(|file| Config::setup_global_config_from_file(&file).is_ok());
    if written.is_ok() {
        let _ = std::fs::remove_file(path);
    }
    taken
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
    /// Its subscribers keep [`EXPIRED_CONNECTIONS`] gone publishers,
    /// whatever `config` says.
    pub fn new(
        mut config: Config,
        prefix: &str,
        delivery: Delivery,
        lossless_budget: Duration,
    ) -> Result<Self, IpcError> {
        let probe = format!("{prefix}heartbeat");
        ServiceName::new(&probe).map_err(|e| IpcError::Config {
            origin: "service prefix".to_owned(),
            reason: format!("{prefix:?} does not make valid service names ({e:?})"),
        })?;
        config
            .defaults
            .publish_subscribe
            .subscriber_expired_connection_buffer = EXPIRED_CONNECTIONS;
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

    /// iceoryx2's root directory (node registry, service descriptions).
    pub fn root(&self) -> PathBuf {
        PathBuf::from(std::ffi::OsStr::from_bytes(
            self.config.global.root_path().as_bytes(),
        ))
    }

    /// Creates a node named `name` in this domain, once the files it
    /// depends on are found trustworthy ([`crate::trust`]).
    pub fn node<S: Service>(&self, name: &str) -> Result<Node<S>, IpcError> {
        let node_name = NodeName::new(name).map_err(|e| IpcError::Node {
            name: name.to_owned(),
            reason: format!("invalid node name ({e:?})"),
        })?;
        let root = self.root();
        trust::check_root(&root)?;
        adopt_as_global(&self.config, &root);
        let file_prefix = self.file_prefix();
        let suffix = self.config.global.node.global_mgmt_suffix.to_string();
        let counters = trust::check_node_counters(&file_prefix, &suffix)?;
        let node = NodeBuilder::new()
            .name(&node_name)
            .config(&self.config)
            .create::<S>()
            .map_err(|e| IpcError::Node {
                name: name.to_owned(),
                reason: match counters.first() {
                    Some(path) => format!(
                        "{e:?} (if no PNS system runs in the domain \"{file_prefix}\", \
                         its node counter {} may have been changed: remove it)",
                        path.display()
                    ),
                    None => format!("{e:?}"),
                },
            })?;
        // The counter this node's creation made, private at once.
        if counters.is_empty() {
            trust::check_node_counters(&file_prefix, &suffix)?;
        }
        Ok(node)
    }

    /// Every node registered in this domain now, to name the ports of
    /// [`TopicService::details`].
    pub fn nodes<S: Service>(&self) -> crate::details::Nodes {
        crate::details::Nodes::list::<S>(&self.config)
    }

    /// Claims this domain's service prefix for one system: `Ok(None)` when
    /// another live process holds it ([`trust::claim`]).
    pub fn claim_prefix(&self) -> Result<Option<trust::PrefixClaim>, IpcError> {
        trust::claim(&self.root(), &self.file_prefix(), &self.prefix)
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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_domain_keeps_few_gone_publishers_whatever_its_file_says() {
        let mut config = load_iceoryx2_config(None, None).unwrap();
        config
            .defaults
            .publish_subscribe
            .subscriber_expired_connection_buffer = 128;
        let domain = Domain::new(config, "pns/", Delivery::Live, Duration::from_secs(1)).unwrap();
        let kept = domain
            .config()
            .defaults
            .publish_subscribe
            .subscriber_expired_connection_buffer;
        assert_eq!(kept, EXPIRED_CONNECTIONS);
    }
}
