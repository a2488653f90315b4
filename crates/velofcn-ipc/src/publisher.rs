//! Typed publishers: a payload is written once, in place, into a loaned sample.

use std::fmt::Debug;

use iceoryx2::port::notifier::Notifier;
use iceoryx2::prelude::*;
use iceoryx2::sample_mut::SampleMut;
use iceoryx2::service::port_factory::publisher::PortFactoryPublisher;
use velofcn_msgs::FrameHeader;

use crate::{Bus, IpcError, Payload, PortError, TopicQos};

/// What a publisher counted since it was created.
#[derive(Debug, Default, Clone, Copy, PartialEq, Eq)]
pub struct PublishStats {
    /// Samples sent.
    pub published: u64,
    /// Samples sent while no subscriber was connected (delivered to nobody).
    pub undelivered: u64,
    /// Frames dropped because no sample could be loaned or the send failed.
    pub failed: u64,
}

/// A loaned sample in shared memory, to be filled in place and handed back to
/// [`Publisher::send`].
pub struct Loan<P: Payload + ?Sized> {
    sample: SampleMut<ipc::Service, P, FrameHeader>,
}

/// A loaned map sample (`[f32]`).
pub type MapLoan = Loan<[f32]>;
/// A loaned fixed-size sample, default-initialised.
pub type ObjectLoan<T> = Loan<T>;

impl<P: Payload + ?Sized> Loan<P> {
    /// The payload, in shared memory.
    pub fn payload_mut(&mut self) -> &mut P {
        P::payload_mut(&mut self.sample)
    }

    /// The user header, in shared memory.
    pub fn header_mut(&mut self) -> &mut FrameHeader {
        self.sample.user_header_mut()
    }

    /// Both at once (the payload and the header live in the same chunk).
    pub fn parts_mut(&mut self) -> (&mut FrameHeader, &mut P) {
        let header: *mut FrameHeader = self.sample.user_header_mut();
        // SAFETY: the user header and the payload are disjoint regions of the chunk;
        // iceoryx2 only offers them through two `&mut self` methods.
        (unsafe { &mut *header }, P::payload_mut(&mut self.sample))
    }
}

/// Publisher of one topic of payload `P`: the map topics (`velofcn/point_map`,
/// `velofcn/box_map`, [`MapPublisher`]: fixed length `planes * rows * cols`, static allocation
/// sized by [`TopicQos::data_segment_bytes`]) and the fixed-size ones (`velofcn/detections`,
/// `velofcn/tracks`, [`ObjectPublisher`]). It never blocks: a full subscriber queue loses its
/// oldest sample.
pub struct Publisher<P: Payload + ?Sized> {
    topic: String,
    len: usize,
    publisher: iceoryx2::port::publisher::Publisher<ipc::Service, P, FrameHeader>,
    notifier: Notifier<ipc::Service>,
    stats: PublishStats,
}

/// Publisher of a map topic.
pub type MapPublisher = Publisher<[f32]>;
/// Publisher of a fixed-size topic.
pub type ObjectPublisher<T> = Publisher<T>;

impl<P: Payload + ?Sized> Debug for Publisher<P> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Publisher")
            .field("topic", &self.topic)
            .field("len", &self.len)
            .field("stats", &self.stats)
            .finish()
    }
}

type Builder<'a, P> = PortFactoryPublisher<'a, ipc::Service, P, FrameHeader>;

impl<P: Payload + ?Sized> Publisher<P> {
    /// Opens `topic`, a publisher on it (configured further by `build`) and its notifier.
    fn open(
        bus: &Bus,
        topic: &str,
        len: usize,
        qos: &TopicQos,
        build: impl FnOnce(Builder<'_, P>) -> Builder<'_, P>,
    ) -> Result<Self, IpcError> {
        let port = |port, source: PortError| IpcError::Port {
            topic: topic.into(),
            port,
            source,
        };
        let service = bus.service::<P>(topic, qos)?;
        let publisher = build(service.publisher_builder())
            .max_loaned_samples(qos.max_loaned)
            .backpressure_strategy(BackpressureStrategy::DiscardData)
            .create()
            .map_err(|e| port("publisher", e.into()))?;
        let notifier = bus
            .event_service(topic, qos)?
            .notifier_builder()
            .create()
            .map_err(|e| port("notifier", e.into()))?;
        Ok(Self {
            topic: topic.into(),
            len,
            publisher,
            notifier,
            stats: PublishStats::default(),
        })
    }

    /// Sends a filled loan and wakes the subscribers; returns how many received it. A failed
    /// send is counted in [`PublishStats::failed`].
    pub fn send(&mut self, loan: Loan<P>) -> Result<usize, IpcError> {
        match loan.sample.send() {
            Ok(n) => {
                self.stats.published += 1;
                if n == 0 {
                    self.stats.undelivered += 1;
                }
                if let Err(e) = self.notifier.notify() {
                    tracing::warn!(topic = %self.topic, error = ?e, "notify failed");
                }
                Ok(n)
            }
            Err(source) => {
                self.stats.failed += 1;
                Err(IpcError::Send {
                    topic: self.topic.clone(),
                    source,
                })
            }
        }
    }

    /// The topic's name (without prefix).
    pub fn topic(&self) -> &str {
        &self.topic
    }

    /// The counters.
    pub fn stats(&self) -> PublishStats {
        self.stats
    }

    /// Counts a failed loan and names the topic in the error.
    fn loan_failed(&mut self, source: iceoryx2::port::LoanError) -> IpcError {
        self.stats.failed += 1;
        IpcError::Loan {
            topic: self.topic.clone(),
            source,
        }
    }
}

impl Publisher<[f32]> {
    /// Opens the map topic `topic` and a publisher for payloads of exactly `len` `f32`.
    pub fn new(bus: &Bus, topic: &str, len: usize, qos: &TopicQos) -> Result<Self, IpcError> {
        Self::open(bus, topic, len, qos, |b| {
            b.initial_max_slice_len(len)
                .allocation_strategy(AllocationStrategy::Static)
        })
    }

    /// Payload length in `f32`.
    pub fn len(&self) -> usize {
        self.len
    }

    /// Whether the payload is empty (never for a real map).
    pub fn is_empty(&self) -> bool {
        self.len == 0
    }

    /// Loans a sample and zeroes it in place. A failure is counted in
    /// [`PublishStats::failed`].
    pub fn loan(&mut self) -> Result<MapLoan, IpcError> {
        match self.publisher.loan_slice_uninit(self.len) {
            Ok(mut s) => {
                for v in s.payload_mut() {
                    v.write(0.0);
                }
                // SAFETY: every element was written just above.
                Ok(Loan {
                    sample: unsafe { s.assume_init() },
                })
            }
            Err(e) => Err(self.loan_failed(e)),
        }
    }

    /// Loans a sample without clearing it, for a writer that overwrites every element (the
    /// projection, the network's output). The elements hold arbitrary finite or non-finite `f32`
    /// values, typically an older frame's: never read them before writing. Saves a pass over the
    /// payload (3.4 MB for a 64 x 512 box map) per frame. A failure is counted in
    /// [`PublishStats::failed`].
    pub fn loan_for_overwrite(&mut self) -> Result<MapLoan, IpcError> {
        match self.publisher.loan_slice_uninit(self.len) {
            // SAFETY: the payload lies in a shared-memory segment mapped from a file descriptor
            // (POSIX shm): the kernel zero-fills its pages when the segment is created, and every
            // later byte was written by a publisher, so the memory is initialised; `f32` has no
            // invalid bit patterns, so every element is a valid `f32`.
            Ok(s) => Ok(Loan {
                sample: unsafe { s.assume_init() },
            }),
            Err(e) => Err(self.loan_failed(e)),
        }
    }
}

impl<T: Debug + Default + ZeroCopySend + 'static> Publisher<T> {
    /// Opens the fixed-size topic `topic` and a publisher on it.
    pub fn new(bus: &Bus, topic: &str, qos: &TopicQos) -> Result<Self, IpcError> {
        Self::open(bus, topic, 1, qos, |b| b)
    }

    /// Loans a default-initialised sample. A failure is counted in [`PublishStats::failed`].
    pub fn loan(&mut self) -> Result<ObjectLoan<T>, IpcError> {
        match self.publisher.loan() {
            Ok(sample) => Ok(Loan { sample }),
            Err(e) => Err(self.loan_failed(e)),
        }
    }
}
