//! Typed subscribers with drop accounting; samples are read in place.

use std::fmt::Debug;

use iceoryx2::port::listener::Listener;
use iceoryx2::prelude::*;
use iceoryx2::sample::Sample;
use velofcn_msgs::FrameHeader;

use crate::{Bus, IpcError, Payload, PortError, TopicQos};

/// What a subscriber counted since it was created.
#[derive(Debug, Default, Clone, Copy, PartialEq, Eq)]
pub struct ReceiveStats {
    /// Valid samples received.
    pub received: u64,
    /// Sequence numbers missing between the first and the last valid sample (discarded by safe
    /// overflow in this subscriber's queue, or never published upstream).
    pub dropped: u64,
    /// Samples rejected as malformed (schema version, dimensions).
    pub rejected: u64,
    /// Times the sequence went backwards (the producer restarted), after which counting
    /// starts again from the new sequence.
    pub resyncs: u64,
    /// The last valid sequence number.
    pub last_seq: Option<u64>,
}

impl ReceiveStats {
    /// Accounts for one valid sample with sequence number `seq`.
    pub fn observe(&mut self, seq: u64) {
        match self.last_seq {
            Some(last) if seq > last => self.dropped += seq - last - 1,
            Some(_) => self.resyncs += 1,
            None => {}
        }
        self.last_seq = Some(seq);
        self.received += 1;
    }
}

/// Something a [`crate::Waiter`] can wait on.
pub trait Wakeable {
    /// The listener of the topic's event service.
    fn listener(&self) -> &Listener<ipc::Service>;
}

/// A received sample, checked against its header, read in place in shared memory.
pub struct Received<P: Payload + ?Sized> {
    sample: Sample<ipc::Service, P, FrameHeader>,
}

/// A received map sample (`planes * rows * cols` f32, checked).
pub type MapSample = Received<[f32]>;
/// A received fixed-size sample.
pub type ObjectSample<T> = Received<T>;

impl<P: Payload + ?Sized> Debug for Received<P> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Received")
            .field("header", self.header())
            .finish_non_exhaustive()
    }
}

impl<P: Payload + ?Sized> Received<P> {
    /// The frame header.
    pub fn header(&self) -> &FrameHeader {
        self.sample.user_header()
    }

    /// The payload, checked against the header.
    pub fn payload(&self) -> &P {
        P::payload(&self.sample)
    }
}

impl Received<[f32]> {
    /// The map's floats (`planes * rows * cols`, checked); the same as [`Received::payload`].
    pub fn data(&self) -> &[f32] {
        self.sample.payload()
    }
}

/// Subscriber of one topic of payload `P`; rejects (and counts) samples whose header does not
/// describe the payload: another schema version, or for a map, other planes or dimensions
/// than the payload holds.
pub struct Subscriber<P: Payload + ?Sized> {
    topic: String,
    expect: P::Expect,
    subscriber: iceoryx2::port::subscriber::Subscriber<ipc::Service, P, FrameHeader>,
    listener: Listener<ipc::Service>,
    stats: ReceiveStats,
}

/// Subscriber of a map topic.
pub type MapSubscriber = Subscriber<[f32]>;
/// Subscriber of a fixed-size topic.
pub type ObjectSubscriber<T> = Subscriber<T>;

impl<P: Payload + ?Sized> Debug for Subscriber<P> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Subscriber")
            .field("topic", &self.topic)
            .field("stats", &self.stats)
            .finish()
    }
}

impl<P: Payload + ?Sized> Subscriber<P> {
    /// Opens `topic` and subscribes with the topic's buffer size; `expect` is what every sample
    /// is checked against (see [`Payload::Expect`]).
    fn open(bus: &Bus, topic: &str, expect: P::Expect, qos: &TopicQos) -> Result<Self, IpcError> {
        let port = |port, source: PortError| IpcError::Port {
            topic: topic.into(),
            port,
            source,
        };
        let subscriber = bus
            .service::<P>(topic, qos)?
            .subscriber_builder()
            .buffer_size(qos.buffer_size)
            .create()
            .map_err(|e| port("subscriber", e.into()))?;
        let listener = bus
            .event_service(topic, qos)?
            .listener_builder()
            .create()
            .map_err(|e| port("listener", e.into()))?;
        Ok(Self {
            topic: topic.into(),
            expect,
            subscriber,
            listener,
            stats: ReceiveStats::default(),
        })
    }

    /// The next valid sample, or `None` when the queue is empty. Malformed samples are counted
    /// in [`ReceiveStats::rejected`], logged and skipped.
    pub fn receive(&mut self) -> Result<Option<Received<P>>, IpcError> {
        loop {
            let sample = P::receive(&self.subscriber).map_err(|source| IpcError::Receive {
                topic: self.topic.clone(),
                source,
            })?;
            let Some(sample) = sample else {
                return Ok(None);
            };
            match P::check(sample.user_header(), P::payload(&sample), self.expect) {
                Ok(()) => {
                    self.stats.observe(sample.user_header().seq);
                    return Ok(Some(Received { sample }));
                }
                Err(e) => {
                    self.stats.rejected += 1;
                    tracing::warn!(topic = %self.topic, error = %e, rejected = self.stats.rejected, "rejected sample");
                }
            }
        }
    }

    /// The topic's name (without prefix).
    pub fn topic(&self) -> &str {
        &self.topic
    }

    /// The counters.
    pub fn stats(&self) -> ReceiveStats {
        self.stats
    }
}

impl Subscriber<[f32]> {
    /// Opens the map topic `topic` (payloads of `planes` planes).
    pub fn new(bus: &Bus, topic: &str, planes: usize, qos: &TopicQos) -> Result<Self, IpcError> {
        Self::open(bus, topic, planes, qos)
    }
}

impl<T: Debug + Default + ZeroCopySend + 'static> Subscriber<T> {
    /// Opens the fixed-size topic `topic`.
    pub fn new(bus: &Bus, topic: &str, qos: &TopicQos) -> Result<Self, IpcError> {
        Self::open(bus, topic, (), qos)
    }
}

impl<P: Payload + ?Sized> Wakeable for Subscriber<P> {
    fn listener(&self) -> &Listener<ipc::Service> {
        &self.listener
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn gaps_are_counted_and_restarts_resync() {
        let mut s = ReceiveStats::default();
        for q in [5, 6, 9, 10] {
            s.observe(q);
        }
        assert_eq!((s.received, s.dropped, s.resyncs), (4, 2, 0));
        s.observe(0);
        s.observe(2);
        assert_eq!((s.received, s.dropped, s.resyncs), (6, 3, 1));
        assert_eq!(s.last_seq, Some(2));
    }
}
