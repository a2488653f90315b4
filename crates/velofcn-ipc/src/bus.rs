//! The process's iceoryx2 node: service names, stale-node cleanup, port construction.

use iceoryx2::prelude::*;
use velofcn_msgs::FrameHeader;

use crate::payload::Factory;
use crate::{IpcError, Payload, TopicQos};

/// One process's connection to the pipeline: an iceoryx2 node with signal handling disabled
/// (the process's own `ctrlc` handler is the only owner of SIGINT/SIGTERM) and a service-name
/// prefix (empty in production; unique per test run so that parallel runs never meet).
pub struct Bus {
    node: Node<ipc::Service>,
    prefix: String,
}

impl std::fmt::Debug for Bus {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Bus")
            .field("prefix", &self.prefix)
            .finish_non_exhaustive()
    }
}

/// iceoryx2's own log output goes to stderr; keep it to errors unless `IOX2_LOG_LEVEL` says
/// otherwise.
fn init_iceoryx_log() {
    static ONCE: std::sync::Once = std::sync::Once::new();
    ONCE.call_once(|| set_log_level_from_env_or(LogLevel::Error));
}

impl Bus {
    /// Creates the node `name` and removes the stale resources of dead nodes (a process killed
    /// with `kill -9` leaves its ports in the services' tables until someone does).
    pub fn new(name: &str, prefix: &str) -> Result<Self, IpcError> {
        init_iceoryx_log();
        let node_name = NodeName::new(name).map_err(|source| IpcError::NodeName {
            name: name.into(),
            source,
        })?;
        let node = NodeBuilder::new()
            .name(&node_name)
            .signal_handling_mode(SignalHandlingMode::Disabled)
            .create::<ipc::Service>()
            .map_err(IpcError::Node)?;
        let bus = Self {
            node,
            prefix: prefix.to_string(),
        };
        let cleaned = bus.cleanup_dead_nodes();
        if cleaned > 0 {
            tracing::info!(cleaned, "removed stale resources of dead nodes");
        }
        Ok(bus)
    }

    /// Removes the resources of dead nodes of this host; returns how many were cleaned.
    /// Cheap enough to call once a second from a service loop.
    pub fn cleanup_dead_nodes(&self) -> u64 {
        let state = self.node.try_cleanup_dead_nodes();
        if state.failed_cleanups > 0 {
            tracing::warn!(
                failed = state.failed_cleanups,
                "could not clean some dead nodes"
            );
        }
        state.cleanups
    }

    /// The prefix given at construction.
    pub fn prefix(&self) -> &str {
        &self.prefix
    }

    /// The full service name of `topic`.
    pub fn service_name(&self, topic: &str) -> String {
        format!("{}{}", self.prefix, topic)
    }

    pub(crate) fn name_of(&self, topic: &str) -> Result<ServiceName, IpcError> {
        let full = self.service_name(topic);
        ServiceName::new(&full).map_err(|source| IpcError::ServiceName { name: full, source })
    }

    /// Opens (or creates) the topic `topic` of payload `P` with a [`FrameHeader`] user header,
    /// safe overflow and the sizes of `qos`.
    pub(crate) fn service<P: Payload + ?Sized>(
        &self,
        topic: &str,
        qos: &TopicQos,
    ) -> Result<Factory<P>, IpcError> {
        let name = self.name_of(topic)?;
        let builder = self
            .node
            .service_builder(&name)
            .publish_subscribe::<P>()
            .user_header::<FrameHeader>()
            .enable_safe_overflow(true)
            .max_publishers(qos.max_publishers)
            .max_subscribers(qos.max_subscribers)
            .subscriber_max_buffer_size(qos.buffer_size)
            .history_size(qos.history_size)
            .subscriber_max_borrowed_samples(qos.max_borrowed);
        P::open_or_create(builder).map_err(|source| IpcError::Service {
            topic: topic.into(),
            source,
        })
    }

    /// Opens (or creates) the event service that wakes the subscribers of `topic`.
    pub(crate) fn event_service(
        &self,
        topic: &str,
        qos: &TopicQos,
    ) -> Result<iceoryx2::service::port_factory::event::PortFactory<ipc::Service>, IpcError> {
        let name = self.name_of(topic)?;
        self.node
            .service_builder(&name)
            .event()
            .max_notifiers(qos.max_publishers)
            .max_listeners(qos.max_subscribers)
            .open_or_create()
            .map_err(|source| IpcError::EventService {
                topic: topic.into(),
                source,
            })
    }
}

/// Names of the iceoryx2 services of this host whose name starts with `prefix` (all kinds:
/// publish-subscribe and event). Used to check that a stopped pipeline left nothing behind.
pub fn services_with_prefix(prefix: &str) -> Result<Vec<String>, IpcError> {
    use iceoryx2::service::Service as _;
    let mut names = Vec::new();
    ipc::Service::list(Config::global_config(), |details| {
        let name = details.static_details.name().to_string();
        if name.starts_with(prefix) {
            names.push(name);
        }
        CallbackProgression::Continue
    })
    .map_err(|source| IpcError::List {
        prefix: prefix.into(),
        source,
    })?;
    names.sort();
    Ok(names)
}
