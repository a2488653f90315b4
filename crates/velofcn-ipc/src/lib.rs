//! `velofcn-ipc`: the only crate of velofcn that drives iceoryx2.
//!
//! - [`Bus`]: the process's node (signal handling disabled, so `ctrlc` owns Ctrl-C), the
//!   service-name prefix, cleanup of nodes left by killed processes.
//! - [`Publisher`] / [`Subscriber`], generic over the [`Payload`]: `[f32]` for the map topics
//!   ([`MapPublisher`], [`MapSubscriber`]), a fixed-size message for the others
//!   ([`ObjectPublisher`], [`ObjectSubscriber`]: detections, tracks). A publisher loans a sample,
//!   the stage writes its payload in place ([`Loan::payload_mut`]), and every subscriber reads
//!   it in place ([`Received::payload`]); nothing is copied or serialized. Samples whose header
//!   does not describe the payload are rejected and counted.
//! - [`Waiter`]: sleeps on a WaitSet until a subscriber's topic is notified.
//! - [`TopicQos`]: the sizing of each topic's shared memory, with the byte count it implies.
//!
//! Every topic uses safe overflow: a full subscriber queue loses its oldest sample, the
//! producer never blocks. Publishers count what reached no subscriber, subscribers count the
//! gaps in the sequence numbers they see ([`ReceiveStats`]).
//!
//! ```no_run
//! # fn main() -> Result<(), velofcn_ipc::IpcError> {
//! use velofcn_ipc::{Bus, MapPublisher, MapSubscriber, TopicQos, Waiter};
//! use velofcn_msgs::{FrameHeader, topics};
//! let qos = TopicQos::default();
//! // process A
//! let bus = Bus::new("ingest", "")?;
//! let mut publisher = MapPublisher::new(&bus, topics::POINT_MAP, 6 * 4 * 8, &qos)?;
//! let mut loan = publisher.loan()?;
//! loan.payload_mut()[0] = 1.0;
//! *loan.header_mut() = FrameHeader::new(0, 1, 4, 8, 6);
//! publisher.send(loan)?;
//! // process B
//! let bus = Bus::new("infer", "")?;
//! let mut subscriber = MapSubscriber::new(&bus, topics::POINT_MAP, 6, &qos)?;
//! let waiter = Waiter::new()?;
//! waiter.wait(&[&subscriber], std::time::Duration::from_millis(100))?;
//! while let Some(sample) = subscriber.receive()? {
//!     println!("seq {} first cell {}", sample.header().seq, sample.data()[0]);
//! }
//! # Ok(()) }
//! ```
#![warn(missing_docs)]

mod bus;
mod payload;
mod publisher;
mod qos;
mod subscriber;
mod waiter;

#[cfg(test)]
mod tests;

pub use bus::{Bus, services_with_prefix};
pub use payload::Payload;
pub use publisher::{
    Loan, MapLoan, MapPublisher, ObjectLoan, ObjectPublisher, PublishStats, Publisher,
};
pub use qos::{ICEORYX_HEADER_BYTES, TopicQos};
pub use subscriber::{
    MapSample, MapSubscriber, ObjectSample, ObjectSubscriber, ReceiveStats, Received, Subscriber,
    Wakeable,
};
pub use waiter::{MAX_SOURCES, Waiter};

use iceoryx2::service::builder::event::EventOpenOrCreateError;
use iceoryx2::service::builder::publish_subscribe::PublishSubscribeOpenOrCreateError;
use iceoryx2_bb_container::semantic_string::SemanticStringError;

/// Errors of the IPC layer. Each variant names the topic (or node) it concerns and keeps
/// iceoryx2's own error as its typed [`std::error::Error::source`], so callers can match on it.
#[derive(Debug, Clone, thiserror::Error)]
pub enum IpcError {
    /// A node name is not valid for iceoryx2.
    #[error("invalid node name {name:?}")]
    NodeName {
        /// The name.
        name: String,
        /// iceoryx2's error.
        #[source]
        source: SemanticStringError,
    },
    /// A service name (prefix + topic) is not valid for iceoryx2.
    #[error("invalid service name {name:?}")]
    ServiceName {
        /// The full name.
        name: String,
        /// iceoryx2's error.
        #[source]
        source: iceoryx2::service::service_name::ServiceNameError,
    },
    /// The iceoryx2 node could not be created.
    #[error("cannot create node")]
    Node(#[source] iceoryx2::node::NodeCreationFailure),
    /// A publish-subscribe service could not be opened or created (often: another process
    /// created it with incompatible settings or types).
    #[error("topic {topic}: cannot open service")]
    Service {
        /// Topic name (without prefix).
        topic: String,
        /// iceoryx2's error.
        #[source]
        source: PublishSubscribeOpenOrCreateError,
    },
    /// The event service that wakes a topic's subscribers could not be opened or created.
    #[error("topic {topic}: cannot open its event service")]
    EventService {
        /// Topic name (without prefix).
        topic: String,
        /// iceoryx2's error.
        #[source]
        source: EventOpenOrCreateError,
    },
    /// The services of the host could not be listed.
    #[error("cannot list the services with prefix {prefix:?}")]
    List {
        /// The prefix asked for.
        prefix: String,
        /// iceoryx2's error.
        #[source]
        source: iceoryx2::service::ServiceListError,
    },
    /// A port (publisher, subscriber, notifier, listener) could not be created.
    #[error("topic {topic}: cannot create its {port}")]
    Port {
        /// Topic name.
        topic: String,
        /// Which port.
        port: &'static str,
        /// iceoryx2's error.
        #[source]
        source: PortError,
    },
    /// No sample could be loaned.
    #[error("topic {topic}: loan failed")]
    Loan {
        /// Topic name.
        topic: String,
        /// iceoryx2's error.
        #[source]
        source: iceoryx2::port::LoanError,
    },
    /// A sample could not be sent.
    #[error("topic {topic}: send failed")]
    Send {
        /// Topic name.
        topic: String,
        /// iceoryx2's error.
        #[source]
        source: iceoryx2::port::SendError,
    },
    /// Receiving failed (a broken connection).
    #[error("topic {topic}: receive failed")]
    Receive {
        /// Topic name.
        topic: String,
        /// iceoryx2's error.
        #[source]
        source: iceoryx2::port::ReceiveError,
    },
    /// The WaitSet failed.
    #[error("waitset: {0}")]
    WaitSet(#[source] WaitSetError),
}

/// iceoryx2's error when creating one of a topic's ports.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
pub enum PortError {
    /// The publisher.
    #[error(transparent)]
    Publisher(#[from] iceoryx2::port::publisher::PublisherCreateError),
    /// The subscriber.
    #[error(transparent)]
    Subscriber(#[from] iceoryx2::port::subscriber::SubscriberCreateError),
    /// The notifier that wakes subscribers.
    #[error(transparent)]
    Notifier(#[from] iceoryx2::port::notifier::NotifierCreateError),
    /// The listener a subscriber waits on.
    #[error(transparent)]
    Listener(#[from] iceoryx2::port::listener::ListenerCreateError),
}

/// iceoryx2's error from a WaitSet step.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
pub enum WaitSetError {
    /// Creating the WaitSet.
    #[error("create: {0:?}")]
    Create(#[source] iceoryx2::waitset::WaitSetCreateError),
    /// Attaching a listener.
    #[error("attach: {0:?}")]
    Attach(#[source] iceoryx2::waitset::WaitSetAttachmentError),
    /// Waiting.
    #[error("wait: {0:?}")]
    Run(#[source] iceoryx2::waitset::WaitSetRunError),
    /// Draining a listener's notifications.
    #[error("drain: {0:?}")]
    Drain(#[source] iceoryx2::port::listener::ListenerWaitError),
}
