//! `velofcn-ipc`: the only crate of velofcn that drives iceoryx2.
//!
//! - [`Bus`]: the process's node (signal handling disabled, so `ctrlc` owns Ctrl-C), the
//!   service-name prefix, cleanup of nodes left by killed processes.
//! - [`MapPublisher`] / [`MapSubscriber`]: the `[f32]` map topics. A publisher loans a sample,
//!   the stage writes its payload in place ([`MapLoan::payload_mut`]), and every subscriber reads
//!   it in place ([`MapSample::data`]); nothing is copied or serialized. Samples whose header
//!   does not describe the payload are rejected and counted.
//! - [`ObjectPublisher`] / [`ObjectSubscriber`]: fixed-size topics (detections, tracks).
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
mod publisher;
mod qos;
mod subscriber;
mod waiter;

#[cfg(test)]
mod tests;

pub use bus::{Bus, services_with_prefix};
pub use publisher::{MapLoan, MapPublisher, ObjectLoan, ObjectPublisher, PublishStats};
pub use qos::{ICEORYX_HEADER_BYTES, TopicQos};
pub use subscriber::{
    MapSample, MapSubscriber, ObjectSample, ObjectSubscriber, ReceiveStats, Wakeable,
};
pub use waiter::Waiter;

/// Errors of the IPC layer; `detail` holds iceoryx2's own error text.
#[derive(Debug, Clone, thiserror::Error)]
pub enum IpcError {
    /// A node, service or port name is not valid for iceoryx2.
    #[error("invalid name {name:?}: {detail}")]
    Name {
        /// The name.
        name: String,
        /// Why.
        detail: String,
    },
    /// The iceoryx2 node could not be created.
    #[error("cannot create node: {0}")]
    Node(String),
    /// A service could not be opened or created (often: another process created it with
    /// incompatible settings or types).
    #[error("topic {topic}: cannot open service: {detail}")]
    Service {
        /// Topic name (without prefix).
        topic: String,
        /// iceoryx2's error.
        detail: String,
    },
    /// A port (publisher, subscriber, notifier, listener) could not be created.
    #[error("topic {topic}: cannot create port: {detail}")]
    Port {
        /// Topic name.
        topic: String,
        /// iceoryx2's error.
        detail: String,
    },
    /// No sample could be loaned.
    #[error("topic {topic}: loan failed: {detail}")]
    Loan {
        /// Topic name.
        topic: String,
        /// iceoryx2's error.
        detail: String,
    },
    /// A sample could not be sent.
    #[error("topic {topic}: send failed: {detail}")]
    Send {
        /// Topic name.
        topic: String,
        /// iceoryx2's error.
        detail: String,
    },
    /// Receiving failed (a broken connection).
    #[error("topic {topic}: receive failed: {detail}")]
    Receive {
        /// Topic name.
        topic: String,
        /// iceoryx2's error.
        detail: String,
    },
    /// The WaitSet failed.
    #[error("waitset: {0}")]
    WaitSet(String),
}
