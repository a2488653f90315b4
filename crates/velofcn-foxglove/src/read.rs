//! Reading a recording back with the `mcap` crate.

use std::collections::BTreeMap;

use foxglove::Decode;
use foxglove::messages::{FrameTransforms, PointCloud, SceneUpdate};

use crate::encode::{Latency, POINT_STRIDE};
use crate::{
    FoxgloveError, TOPIC_DETECTIONS, TOPIC_LATENCY, TOPIC_POINTS, TOPIC_TRACKS, TOPIC_TRANSFORMS,
};

/// One channel of a recording.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ChannelInfo {
    /// Its topic.
    pub topic: String,
    /// Its schema's name (`foxglove.PointCloud`, ...), empty without a schema.
    pub schema_name: String,
    /// Its schema's encoding (`protobuf`, `jsonschema`).
    pub schema_encoding: String,
    /// Its messages' encoding (`protobuf`, `json`).
    pub message_encoding: String,
    /// Messages on it.
    pub messages: usize,
}

/// A box of a recorded scene update (a cube and its label).
#[derive(Debug, Clone, PartialEq)]
pub struct RecordedBox {
    /// The entity's id (`det-<i>`, `track-<id>`).
    pub id: String,
    /// Its frame of reference.
    pub frame_id: String,
    /// The cube's centre, metres.
    pub center: [f64; 3],
    /// The cube's size along its own x, y, z (length, width, height), metres.
    pub size: [f64; 3],
    /// The rotation about z, radians (from the cube's orientation).
    pub yaw: f64,
    /// The cube's RGBA colour, 0..1.
    pub color: [f64; 4],
    /// The label's text.
    pub label: String,
    /// The entity's timestamp, Unix nanoseconds.
    pub timestamp_ns: u64,
}

/// One recorded frame: the messages of one log time.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct RecordedFrame {
    /// The MCAP log time of the frame's messages, Unix nanoseconds.
    pub log_time_ns: u64,
    /// The point cloud's `timestamp`, Unix nanoseconds.
    pub cloud_stamp_ns: u64,
    /// The point cloud's frame.
    pub cloud_frame: String,
    /// The points: x, y, z (m), intensity.
    pub points: Vec<[f32; 4]>,
    /// The detections' boxes.
    pub detections: Vec<RecordedBox>,
    /// The tracks' boxes.
    pub tracks: Vec<RecordedBox>,
    /// The transforms: (parent, child, translation).
    pub transforms: Vec<(String, String, [f64; 3])>,
    /// The latency message.
    pub latency: Option<Latency>,
}

/// A recording read back.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Recording {
    /// Every channel, in the order of its first message.
    pub channels: Vec<ChannelInfo>,
    /// The frames, by log time.
    pub frames: Vec<RecordedFrame>,
}

impl Recording {
    /// The channel of `topic`.
    pub fn channel(&self, topic: &str) -> Option<&ChannelInfo> {
        self.channels.iter().find(|c| c.topic == topic)
    }
}

fn decode<T: Decode>(topic: &str, index: usize, data: &[u8]) -> Result<T, FoxgloveError> {
    T::decode(data).map_err(|e| FoxgloveError::Decode {
        topic: topic.into(),
        index,
        reason: e.to_string(),
    })
}

fn boxes(scene: SceneUpdate) -> Vec<RecordedBox> {
    scene
        .entities
        .into_iter()
        .map(|e| {
            let cube = e.cubes.first().cloned().unwrap_or_default();
            let pose = cube.pose.unwrap_or_default();
            let p = pose.position.unwrap_or_default();
            let q = pose.orientation.unwrap_or_default();
            let s = cube.size.unwrap_or_default();
            let c = cube.color.unwrap_or_default();
            RecordedBox {
                id: e.id,
                frame_id: e.frame_id,
                center: [p.x, p.y, p.z],
                size: [s.x, s.y, s.z],
                yaw: 2.0 * q.z.atan2(q.w),
                color: [c.r, c.g, c.b, c.a],
                label: e.texts.first().map(|t| t.text.clone()).unwrap_or_default(),
                timestamp_ns: e.timestamp.map_or(0, |t| t.total_nanos()),
            }
        })
        .collect()
}

fn points(cloud: &PointCloud) -> Vec<[f32; 4]> {
    let offset = |name: &str| {
        cloud
            .fields
            .iter()
            .find(|f| f.name == name)
            .map(|f| f.offset as usize)
    };
    let stride = cloud.point_stride as usize;
    let (Some(x), Some(y), Some(z), Some(i)) =
        (offset("x"), offset("y"), offset("z"), offset("intensity"))
    else {
        return Vec::new();
    };
    if stride < POINT_STRIDE as usize || [x, y, z, i].iter().any(|&o| o + 4 > stride) {
        return Vec::new();
    }
    let f = |p: &[u8], o: usize| f32::from_le_bytes([p[o], p[o + 1], p[o + 2], p[o + 3]]);
    cloud
        .data
        .chunks_exact(stride)
        .map(|p| [f(p, x), f(p, y), f(p, z), f(p, i)])
        .collect()
}

/// Reads an MCAP recording (the bytes of the whole file): its channels with their message counts, and the
/// frames, one per log time, with the messages of velofcn's topics decoded. Other topics are counted only.
pub fn read_recording(data: &[u8]) -> Result<Recording, FoxgloveError> {
    let mut channels: Vec<ChannelInfo> = Vec::new();
    let mut frames: BTreeMap<u64, RecordedFrame> = BTreeMap::new();
    for message in mcap::MessageStream::new(data).map_err(FoxgloveError::Mcap)? {
        let m = message.map_err(FoxgloveError::Mcap)?;
        let topic = m.channel.topic.as_str();
        let index = match channels.iter_mut().find(|c| c.topic == topic) {
            Some(c) => {
                c.messages += 1;
                c.messages - 1
            }
            None => {
                let schema = m.channel.schema.as_deref();
                channels.push(ChannelInfo {
                    topic: topic.into(),
                    schema_name: schema.map(|s| s.name.clone()).unwrap_or_default(),
                    schema_encoding: schema.map(|s| s.encoding.clone()).unwrap_or_default(),
                    message_encoding: m.channel.message_encoding.clone(),
                    messages: 1,
                });
                0
            }
        };
        let frame = frames.entry(m.log_time).or_default();
        frame.log_time_ns = m.log_time;
        match topic {
            TOPIC_POINTS => {
                let cloud: PointCloud = decode(topic, index, &m.data)?;
                frame.cloud_stamp_ns = cloud.timestamp.map_or(0, |t| t.total_nanos());
                frame.points = points(&cloud);
                frame.cloud_frame = cloud.frame_id;
            }
            TOPIC_DETECTIONS => frame.detections = boxes(decode(topic, index, &m.data)?),
            TOPIC_TRACKS => frame.tracks = boxes(decode(topic, index, &m.data)?),
            TOPIC_TRANSFORMS => {
                let tf: FrameTransforms = decode(topic, index, &m.data)?;
                frame.transforms = tf
                    .transforms
                    .into_iter()
                    .map(|t| {
                        let v = t.translation.unwrap_or_default();
                        (t.parent_frame_id, t.child_frame_id, [v.x, v.y, v.z])
                    })
                    .collect();
            }
            TOPIC_LATENCY => {
                let l = serde_json::from_slice(&m.data).map_err(|e| FoxgloveError::Decode {
                    topic: topic.into(),
                    index,
                    reason: e.to_string(),
                })?;
                frame.latency = Some(l);
            }
            _ => {}
        }
    }
    Ok(Recording {
        channels,
        frames: frames.into_values().collect(),
    })
}
