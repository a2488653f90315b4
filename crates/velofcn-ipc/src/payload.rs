//! What a topic carries: the `[f32]` maps or a fixed-size message, and how a subscriber checks a
//! received sample against its header before anyone reads it.
//!
//! iceoryx2 offers its typed API separately for a sized payload and for a slice; this trait
//! names the few calls whose form differs, so that [`crate::Publisher`] and
//! [`crate::Subscriber`] are written once for both.

use std::fmt::Debug;

use iceoryx2::port::ReceiveError;
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::prelude::{IceoryxSend, ZeroCopySend, ipc};
use iceoryx2::sample::Sample;
use iceoryx2::sample_mut::SampleMut;
use iceoryx2::service::builder::publish_subscribe::{Builder, PublishSubscribeOpenOrCreateError};
use iceoryx2::service::port_factory::publish_subscribe::PortFactory;
use velofcn_msgs::{FrameHeader, LayoutError, SCHEMA_VERSION, check_map};

/// The port factory of a topic of payload `P`.
pub(crate) type Factory<P> = PortFactory<ipc::Service, P, FrameHeader>;

/// A topic's payload type: `[f32]` for the map topics, or a `#[repr(C)]` message of fixed size
/// (`Detections`, `Tracks`). [`crate::Publisher`] and [`crate::Subscriber`] are generic over it.
pub trait Payload: Debug + IceoryxSend + 'static {
    /// What a subscriber knows of the payload before it receives one: the plane count of a map
    /// topic, nothing for a fixed-size message.
    type Expect: Copy + Debug + Send + Sync + 'static;

    /// Checks a received sample: the schema version always; for a map, the planes, dimensions
    /// and length that the header announces against the payload (see [`check_map`]).
    fn check(header: &FrameHeader, payload: &Self, expect: Self::Expect)
    -> Result<(), LayoutError>;

    #[doc(hidden)]
    fn open_or_create(
        b: Builder<Self, FrameHeader, ipc::Service>,
    ) -> Result<Factory<Self>, PublishSubscribeOpenOrCreateError>;
    #[doc(hidden)]
    fn payload(s: &Sample<ipc::Service, Self, FrameHeader>) -> &Self;
    #[doc(hidden)]
    fn payload_mut(s: &mut SampleMut<ipc::Service, Self, FrameHeader>) -> &mut Self;
    #[doc(hidden)]
    #[allow(clippy::type_complexity)]
    fn receive(
        s: &Subscriber<ipc::Service, Self, FrameHeader>,
    ) -> Result<Option<Sample<ipc::Service, Self, FrameHeader>>, ReceiveError>;
}

/// The calls whose form iceoryx2 gives separately for sized payloads and for slices; the
/// bodies are the same text, resolved to the right impl for each type.
macro_rules! delegate_to_iceoryx2 {
    () => {
        fn open_or_create(
            b: Builder<Self, FrameHeader, ipc::Service>,
        ) -> Result<Factory<Self>, PublishSubscribeOpenOrCreateError> {
            b.open_or_create()
        }

        fn payload(s: &Sample<ipc::Service, Self, FrameHeader>) -> &Self {
            s.payload()
        }

        fn payload_mut(s: &mut SampleMut<ipc::Service, Self, FrameHeader>) -> &mut Self {
            s.payload_mut()
        }

        fn receive(
            s: &Subscriber<ipc::Service, Self, FrameHeader>,
        ) -> Result<Option<Sample<ipc::Service, Self, FrameHeader>>, ReceiveError> {
            s.receive()
        }
    };
}

impl Payload for [f32] {
    type Expect = usize;

    fn check(header: &FrameHeader, payload: &Self, planes: usize) -> Result<(), LayoutError> {
        check_map(header, payload.len(), planes).map(drop)
    }

    delegate_to_iceoryx2!();
}

impl<T: Debug + Default + ZeroCopySend + 'static> Payload for T {
    type Expect = ();

    fn check(header: &FrameHeader, _: &Self, _: ()) -> Result<(), LayoutError> {
        if header.schema_version == SCHEMA_VERSION {
            Ok(())
        } else {
            Err(LayoutError::SchemaVersion {
                found: header.schema_version,
                expected: SCHEMA_VERSION,
            })
        }
    }

    delegate_to_iceoryx2!();
}
