//! `velofcn-msgs`: the shared-memory message types of the velofcn pipeline.
//!
//! Every type here is `#[repr(C)]`, holds no pointer and no heap memory, derives iceoryx2's
//! [`ZeroCopySend`] and carries a fixed `#[type_name]`, so a program in another language that
//! declares the same layout (see `include/velofcn_msgs.h` and `examples/python/`) can open the same
//! services. Nothing is serialized: a producer writes a payload once into a loaned sample and
//! every consumer reads it in place.
//!
//! | topic | payload | user header |
//! |---|---|---|
//! | [`topics::POINT_MAP`] | `[f32]`, [`POINT_MAP_PLANES`] planes of `rows * cols` | [`FrameHeader`] |
//! | [`topics::BOX_MAP`] | `[f32]`, [`BOX_MAP_PLANES`] planes of `rows * cols` | [`FrameHeader`] |
//! | [`topics::DETECTIONS`] | [`Detections`] | [`FrameHeader`] |
//! | [`topics::TRACKS`] | [`Tracks`] | [`FrameHeader`] |
//!
//! A stage copies the [`FrameHeader`] it received, adds its own [`StageStamp`] and
//! [`StageStats`], and sends it on, so the last topic carries the timeline of the whole frame.
#![warn(missing_docs)]

mod header;
mod layout;
mod objects;

pub use header::{
    FrameHeader, MAX_STAGES, SCHEMA_VERSION, STAGE_NAMES, Stage, StageStamp, StageStats,
};
pub use layout::{
    BOX_MAP_PLANES, BoxMapView, LayoutError, MAX_DIM, POINT_MAP_PLANES, box_map_len, check_map,
    point_map, point_map_len,
};
pub use objects::{Detection, Detections, MAX_DETECTIONS, MAX_TRACKS, Track, Tracks};
/// The point map's layout, defined once in `velofcn-geom` and re-exported for consumers.
pub use velofcn_geom::{Plane, PointMapRef};

/// The iceoryx2 derive and trait, re-exported so that users of the types need no direct
/// iceoryx2 dependency to name them.
pub use iceoryx2::prelude::ZeroCopySend;

/// Service names of the pipeline's topics (before any deployment prefix).
pub mod topics {
    /// Front-view point maps, published by ingest.
    pub const POINT_MAP: &str = "velofcn/point_map";
    /// FCN output maps (objectness, 24 box channels, front/rear), published by infer.
    pub const BOX_MAP: &str = "velofcn/box_map";
    /// Detections after NMS, published by detect every frame (possibly empty).
    pub const DETECTIONS: &str = "velofcn/detections";
    /// Tracks, published by detect every frame (possibly empty).
    pub const TRACKS: &str = "velofcn/tracks";
    /// All topics in pipeline order.
    pub const ALL: [&str; 4] = [POINT_MAP, BOX_MAP, DETECTIONS, TRACKS];
}

/// The `#[type_name]` of every message type, in the order the C header declares them.
pub fn type_names() -> [(&'static str, &'static str); 7] {
    // SAFETY: `type_name` is unsafe only because a user could give two types the same name;
    // the names below are distinct by construction (checked in the tests).
    unsafe {
        use iceoryx2::prelude::ZeroCopySend as Z;
        [
            ("StageStamp", <StageStamp as Z>::type_name()),
            ("StageStats", <StageStats as Z>::type_name()),
            ("FrameHeader", <FrameHeader as Z>::type_name()),
            ("Detection", <Detection as Z>::type_name()),
            ("Detections", <Detections as Z>::type_name()),
            ("Track", <Track as Z>::type_name()),
            ("Tracks", <Tracks as Z>::type_name()),
        ]
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn type_names_are_fixed_and_distinct() {
        let names = type_names();
        for (i, (rust, wire)) in names.iter().enumerate() {
            assert!(wire.starts_with("velofcn::"), "{rust}: {wire}");
            assert!(wire.ends_with(rust), "{rust}: {wire}");
            for (other, wire2) in names.iter().skip(i + 1) {
                assert_ne!(wire, wire2, "{rust} vs {other}");
            }
        }
    }

    #[test]
    fn topics_are_valid_and_distinct() {
        for (i, t) in topics::ALL.iter().enumerate() {
            assert!(t.starts_with("velofcn/"));
            assert!(!topics::ALL[i + 1..].contains(t));
        }
    }
}
