//! `velofcn-foxglove`: pipeline frames as Foxglove messages, for MCAP recordings ([`Recorder`]) and the live
//! WebSocket view ([`LiveView`]), both through the official Foxglove SDK (`foxglove` 0.30).
//!
//! A frame is the point map, the detections and the tracks of one sequence number, joined from their three
//! topics by [`FrameJoiner`] and seen through a [`FrameView`]. [`Channels`] logs it on five channels:
//!
//! | topic | schema (encoding) | content |
//! |---|---|---|
//! | [`TOPIC_POINTS`] | `foxglove.PointCloud` (protobuf) | the filled cells of the point map, in [`SENSOR_FRAME`]: `x`, `y`, `z` (m) and `intensity` (0..1), float32 each, 16 bytes a point |
//! | [`TOPIC_DETECTIONS`] | `foxglove.SceneUpdate` (protobuf) | one cube and one text label per detection, in [`SENSOR_FRAME`], all one colour ([`DETECTION_COLOR`]) |
//! | [`TOPIC_TRACKS`] | `foxglove.SceneUpdate` (protobuf) | one cube and one label per track, entity id `track-<id>`, colour by track id ([`track_color`]) |
//! | [`TOPIC_TRANSFORMS`] | `foxglove.FrameTransforms` (protobuf) | [`BASE_FRAME`] to [`SENSOR_FRAME`]: the sensor [`SENSOR_HEIGHT_M`] above the ground point under it |
//! | [`TOPIC_LATENCY`] | `velofcn.Latency` (JSON, JSON Schema) | [`Latency`]: each stage's milliseconds, the transport gaps, end to end, the counts |
//!
//! Every message of a frame carries one time: the frame's sensor stamp (CLOCK_MONOTONIC, [`FrameHeader`]'s
//! `sensor_stamp_ns`) mapped to the Unix epoch by a [`ClockMap`], as the message's `timestamp` and as its MCAP
//! log time. Each scene update first deletes every entity of its topic, so a box lives one frame.
//!
//! [`read_recording`] reads a recording back (channels, schemas, counts, and the frames decoded), for tests
//! and for pictures drawn from a recording.
//!
//! [`FrameHeader`]: velofcn_msgs::FrameHeader
#![warn(missing_docs)]

mod encode;
mod join;
mod read;
mod sink;

#[cfg(test)]
mod tests;

/// The Foxglove SDK this crate speaks (its message types decode what [`Channels`] writes).
pub use foxglove;

pub use encode::{
    ClockMap, DETECTION_COLOR, FrameEncoder, FrameView, Latency, StageStamps, track_color,
};
pub use join::FrameJoiner;
pub use read::{ChannelInfo, RecordedBox, RecordedFrame, Recording, read_recording};
pub use sink::{Channels, LiveView, Recorder, check_output_path};

/// The point cloud's topic.
pub const TOPIC_POINTS: &str = "/velofcn/points";
/// The detections' topic (boxes after NMS).
pub const TOPIC_DETECTIONS: &str = "/velofcn/detections";
/// The tracks' topic (boxes of the Kalman tracker).
pub const TOPIC_TRACKS: &str = "/velofcn/tracks";
/// The frame transforms' topic (Foxglove's convention).
pub const TOPIC_TRANSFORMS: &str = "/tf";
/// The per-frame latency's topic.
pub const TOPIC_LATENCY: &str = "/velofcn/latency";
/// Every topic, in the order [`Channels::log`] writes a frame.
pub const TOPICS: [&str; 5] = [
    TOPIC_TRANSFORMS,
    TOPIC_POINTS,
    TOPIC_DETECTIONS,
    TOPIC_TRACKS,
    TOPIC_LATENCY,
];

/// The sensor's frame (KITTI's name): x forward, y left, z up, metres, origin at the sensor.
pub const SENSOR_FRAME: &str = "velodyne";
/// The vehicle's frame: the ground point under the sensor, axes as [`SENSOR_FRAME`]'s.
pub const BASE_FRAME: &str = "base_link";
/// Height of [`SENSOR_FRAME`] above [`BASE_FRAME`], metres (KITTI's HDL-64E, and the simulator's).
pub const SENSOR_HEIGHT_M: f64 = 1.73;
/// The latency channel's schema name.
pub const LATENCY_SCHEMA: &str = "velofcn.Latency";

/// Errors of recording, serving and reading back.
#[derive(Debug, thiserror::Error)]
pub enum FoxgloveError {
    /// The output path cannot take a recording (missing folder, a directory, an existing file).
    #[error("{path}: {reason}")]
    OutputPath {
        /// The path asked for.
        path: String,
        /// Why it cannot be written.
        reason: String,
    },
    /// The output file could not be created.
    #[error("{path}: cannot create the recording")]
    Create {
        /// The path asked for.
        path: String,
        /// The operating system's error.
        #[source]
        source: std::io::Error,
    },
    /// The Foxglove SDK failed (starting the MCAP writer, finishing the file, a channel).
    #[error("{what}")]
    Sdk {
        /// What was being done.
        what: String,
        /// The SDK's error.
        #[source]
        source: foxglove::FoxgloveError,
    },
    /// The WebSocket server could not start (often: the address is in use).
    #[error("cannot serve the Foxglove WebSocket protocol on {addr}")]
    Serve {
        /// The address asked for.
        addr: std::net::SocketAddr,
        /// The SDK's error.
        #[source]
        source: foxglove::FoxgloveError,
    },
    /// A recording could not be parsed as MCAP.
    #[error("not a readable MCAP recording")]
    Mcap(#[source] mcap::McapError),
    /// A message of a recording could not be decoded.
    #[error("{topic}: message {index} cannot be decoded: {reason}")]
    Decode {
        /// Its topic.
        topic: String,
        /// Its index on that topic, from 0.
        index: usize,
        /// The decoder's message.
        reason: String,
    },
}
