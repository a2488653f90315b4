//! Quality of service of a topic and the shared memory it takes.

use serde::Deserialize;
use velofcn_msgs::FrameHeader;

/// Per-topic settings that size the shared memory. The same values must be used by every
/// process that opens a topic (they come from one pipeline config).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct TopicQos {
    /// Subscribers that may connect at once (the pipeline's own plus profile, example
    /// consumers, loggers).
    pub max_subscribers: usize,
    /// Publishers at once (the stage plus room for a foreign or restarted one).
    pub max_publishers: usize,
    /// Samples a subscriber's queue holds before safe overflow discards the oldest.
    pub buffer_size: usize,
    /// Samples a late subscriber receives on connect (0: none).
    pub history_size: usize,
    /// Samples a subscriber may hold at once (received, not yet dropped).
    pub max_borrowed: usize,
    /// Samples a publisher may hold loaned at once.
    pub max_loaned: usize,
}

impl Default for TopicQos {
    fn default() -> Self {
        Self {
            max_subscribers: 6,
            max_publishers: 2,
            buffer_size: 2,
            history_size: 0,
            max_borrowed: 2,
            max_loaned: 1,
        }
    }
}

/// Bytes of the iceoryx2 per-sample header (`iceoryx2::service::header::publish_subscribe::Header`),
/// rounded up; measured against the real segments in the tests.
pub const ICEORYX_HEADER_BYTES: usize = 64;

impl TopicQos {
    /// Samples iceoryx2 preallocates in each publisher's data segment so that a loan never
    /// fails: every subscriber may hold a full queue plus its borrowed samples, the history is
    /// kept, and the publisher holds its loans:
    /// `max_subscribers * (buffer_size + max_borrowed) + history_size + max_loaned`.
    pub fn samples_per_publisher(&self) -> usize {
        self.max_subscribers * (self.buffer_size + self.max_borrowed)
            + self.history_size
            + self.max_loaned
    }

    /// Bytes of one sample carrying `payload_bytes` of payload: iceoryx2 header, the
    /// [`FrameHeader`] user header and the payload, aligned to 8.
    pub fn sample_bytes(payload_bytes: usize) -> usize {
        (ICEORYX_HEADER_BYTES + size_of::<FrameHeader>() + payload_bytes).next_multiple_of(8)
    }

    /// Bytes of one publisher's data segment for `payload_bytes` per sample:
    /// `samples_per_publisher() * sample_bytes(payload_bytes)`. This is the memory a topic
    /// takes in `/dev/shm` per publisher (the management segments add a few KiB).
    pub fn data_segment_bytes(&self, payload_bytes: usize) -> usize {
        self.samples_per_publisher() * Self::sample_bytes(payload_bytes)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn default_sizing_follows_the_formula() {
        let q = TopicQos::default();
        assert_eq!(q.samples_per_publisher(), 6 * (2 + 2) + 1);
        let pm = 6 * 64 * 512 * 4;
        assert_eq!(q.data_segment_bytes(pm), 25 * TopicQos::sample_bytes(pm));
        assert!(TopicQos::sample_bytes(pm) >= pm + size_of::<FrameHeader>());
    }

    #[test]
    fn more_subscribers_take_more_memory() {
        let a = TopicQos::default();
        let b = TopicQos {
            max_subscribers: a.max_subscribers + 1,
            ..a
        };
        assert!(b.data_segment_bytes(1000) > a.data_segment_bytes(1000));
    }
}
