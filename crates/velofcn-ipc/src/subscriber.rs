//! Typed subscribers with drop accounting; samples are read in place.

use std::fmt::Debug;

use iceoryx2::port::listener::Listener;
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::prelude::*;
use iceoryx2::sample::Sample;
use velofcn_msgs::{FrameHeader, SCHEMA_VERSION, check_map};

use crate::{Bus, IpcError, TopicQos};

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

/// A received map sample, checked against its header, read in place in shared memory.
pub struct MapSample {
    sample: Sample<ipc::Service, [f32], FrameHeader>,
}

impl MapSample {
    /// The frame header.
    pub fn header(&self) -> &FrameHeader {
        self.sample.user_header()
    }

    /// The payload (`planes * rows * cols` f32, checked).
    pub fn data(&self) -> &[f32] {
        self.sample.payload()
    }
}

/// Subscriber of a slice topic; rejects samples whose header does not describe the payload.
pub struct MapSubscriber {
    topic: String,
    planes: usize,
    subscriber: Subscriber<ipc::Service, [f32], FrameHeader>,
    listener: Listener<ipc::Service>,
    stats: ReceiveStats,
}

impl Debug for MapSubscriber {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("MapSubscriber")
            .field("topic", &self.topic)
            .field("stats", &self.stats)
            .finish()
    }
}

impl MapSubscriber {
    /// Opens `topic` (payloads of `planes` planes) and subscribes with the topic's buffer size.
    pub fn new(bus: &Bus, topic: &str, planes: usize, qos: &TopicQos) -> Result<Self, IpcError> {
        let subscriber = bus
            .slice_service(topic, qos)?
            .subscriber_builder()
            .buffer_size(qos.buffer_size)
            .create()
            .map_err(|e| IpcError::Port {
                topic: topic.into(),
                detail: format!("{e:?}"),
            })?;
        let listener = bus
            .event_service(topic, qos)?
            .listener_builder()
            .create()
            .map_err(|e| IpcError::Port {
                topic: topic.into(),
                detail: format!("listener: {e:?}"),
            })?;
        Ok(Self {
            topic: topic.into(),
            planes,
            subscriber,
            listener,
            stats: ReceiveStats::default(),
        })
    }

    /// The next valid sample, or `None` when the queue is empty. Malformed samples are counted
    /// in [`ReceiveStats::rejected`], logged and skipped.
    pub fn receive(&mut self) -> Result<Option<MapSample>, IpcError> {
        loop {
            let sample = self.subscriber.receive().map_err(|e| IpcError::Receive {
                topic: self.topic.clone(),
                detail: format!("{e:?}"),
            })?;
            let Some(sample) = sample else {
                return Ok(None);
            };
            match check_map(sample.user_header(), sample.payload().len(), self.planes) {
                Ok(_) => {
                    self.stats.observe(sample.user_header().seq);
                    return Ok(Some(MapSample { sample }));
                }
                Err(e) => {
                    self.stats.rejected += 1;
                    tracing::warn!(topic = %self.topic, error = %e, rejected = self.stats.rejected, "rejected sample");
                }
            }
        }
    }

    /// The counters.
    pub fn stats(&self) -> ReceiveStats {
        self.stats
    }
}

impl Wakeable for MapSubscriber {
    fn listener(&self) -> &Listener<ipc::Service> {
        &self.listener
    }
}

/// A received fixed-size sample, read in place.
pub struct ObjectSample<T: Debug + ZeroCopySend + 'static> {
    sample: Sample<ipc::Service, T, FrameHeader>,
}

impl<T: Debug + ZeroCopySend + 'static> ObjectSample<T> {
    /// The frame header.
    pub fn header(&self) -> &FrameHeader {
        self.sample.user_header()
    }

    /// The payload.
    pub fn payload(&self) -> &T {
        self.sample.payload()
    }
}

/// Subscriber of a fixed-size topic.
pub struct ObjectSubscriber<T: Debug + ZeroCopySend + 'static> {
    topic: String,
    subscriber: Subscriber<ipc::Service, T, FrameHeader>,
    listener: Listener<ipc::Service>,
    stats: ReceiveStats,
}

impl<T: Debug + ZeroCopySend + 'static> ObjectSubscriber<T> {
    /// Opens `topic` and subscribes with the topic's buffer size.
    pub fn new(bus: &Bus, topic: &str, qos: &TopicQos) -> Result<Self, IpcError> {
        let subscriber = bus
            .fixed_service::<T>(topic, qos)?
            .subscriber_builder()
            .buffer_size(qos.buffer_size)
            .create()
            .map_err(|e| IpcError::Port {
                topic: topic.into(),
                detail: format!("{e:?}"),
            })?;
        let listener = bus
            .event_service(topic, qos)?
            .listener_builder()
            .create()
            .map_err(|e| IpcError::Port {
                topic: topic.into(),
                detail: format!("listener: {e:?}"),
            })?;
        Ok(Self {
            topic: topic.into(),
            subscriber,
            listener,
            stats: ReceiveStats::default(),
        })
    }

    /// The next sample of the current schema version, or `None` when the queue is empty.
    pub fn receive(&mut self) -> Result<Option<ObjectSample<T>>, IpcError> {
        loop {
            let sample = self.subscriber.receive().map_err(|e| IpcError::Receive {
                topic: self.topic.clone(),
                detail: format!("{e:?}"),
            })?;
            let Some(sample) = sample else {
                return Ok(None);
            };
            if sample.user_header().schema_version == SCHEMA_VERSION {
                self.stats.observe(sample.user_header().seq);
                return Ok(Some(ObjectSample { sample }));
            }
            self.stats.rejected += 1;
            tracing::warn!(topic = %self.topic, version = sample.user_header().schema_version, "rejected sample");
        }
    }

    /// The counters.
    pub fn stats(&self) -> ReceiveStats {
        self.stats
    }
}

impl<T: Debug + ZeroCopySend + 'static> Wakeable for ObjectSubscriber<T> {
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
