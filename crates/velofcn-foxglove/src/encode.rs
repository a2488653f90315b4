//! One pipeline frame turned into Foxglove messages.

use foxglove::bytes::{BufMut, BytesMut};
use foxglove::messages::{
    Color, CubePrimitive, FrameTransform, FrameTransforms, KeyValuePair, PackedElementField,
    PointCloud, Pose, Quaternion, SceneEntity, SceneEntityDeletion, SceneUpdate, TextPrimitive,
    Timestamp, Vector3, packed_element_field::NumericType, scene_entity_deletion,
};
use serde::{Deserialize, Serialize};
use velofcn_msgs::{Detection, Detections, FrameHeader, Plane, PointMapRef, Stage, Tracks};

use crate::{BASE_FRAME, SENSOR_FRAME, SENSOR_HEIGHT_M};

/// Bytes of one point of the point cloud: x, y, z, intensity, float32 little-endian.
pub const POINT_STRIDE: u32 = 16;

/// The colour of every detection box (RGBA, 0..1): blue, half transparent.
pub const DETECTION_COLOR: [f64; 4] = [0.12, 0.27, 0.9, 0.5];

/// One frame of the pipeline, read in place: the point map, the detections and the tracks of one sequence
/// number, with the header of the last topic (tracks), which carries every stage's stamps.
#[derive(Debug, Clone, Copy)]
pub struct FrameView<'a> {
    /// The tracks' header: sequence number, sensor stamp, the stamps and counters of every stage.
    pub header: &'a FrameHeader,
    /// The point map (checked against its own header).
    pub points: PointMapRef<'a>,
    /// The detections after NMS.
    pub detections: &'a Detections,
    /// The tracks.
    pub tracks: &'a Tracks,
}

/// Maps CLOCK_MONOTONIC nanoseconds (the pipeline's stamps) to nanoseconds since the Unix epoch (what Foxglove
/// shows), from one pair of readings of both clocks taken together.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ClockMap {
    offset_ns: i128,
}

impl ClockMap {
    /// The map that takes `monotonic_ns` to `unix_ns`.
    pub fn new(monotonic_ns: u64, unix_ns: u64) -> Self {
        Self {
            offset_ns: unix_ns as i128 - monotonic_ns as i128,
        }
    }

    /// `monotonic_ns` on the Unix clock, nanoseconds (clamped to `0..=u64::MAX`).
    pub fn unix_ns(&self, monotonic_ns: u64) -> u64 {
        (monotonic_ns as i128 + self.offset_ns).clamp(0, u64::MAX as i128) as u64
    }

    /// The Unix time of `header`'s frame, nanoseconds: its sensor stamp, or when that is unset the end of the
    /// latest stage stamped.
    pub fn frame_time_ns(&self, header: &FrameHeader) -> u64 {
        let mono = if header.sensor_stamp_ns != 0 {
            header.sensor_stamp_ns
        } else {
            header.stamps.iter().map(|s| s.end_ns).max().unwrap_or(0)
        };
        self.unix_ns(mono)
    }
}

/// A stage's stamps in [`Latency`], CLOCK_MONOTONIC nanoseconds (0: not stamped).
#[derive(Debug, Default, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct StageStamps {
    /// When the stage took the frame.
    pub start_ns: u64,
    /// When it published its output.
    pub end_ns: u64,
}

/// The latency of one frame, as the JSON of [`crate::TOPIC_LATENCY`]. Milliseconds are `null` where a stamp
/// is missing.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Latency {
    /// The frame's sequence number (given by ingest).
    pub seq: u64,
    /// The sensor stamp, CLOCK_MONOTONIC nanoseconds.
    pub sensor_stamp_ns: u64,
    /// Ingest's work on the frame (projection), ms.
    pub ingest_ms: Option<f64>,
    /// Infer's work (the network), ms.
    pub infer_ms: Option<f64>,
    /// Detect's work (decoding, NMS, tracking), ms.
    pub detect_ms: Option<f64>,
    /// From ingest's publish to infer's start (shared-memory transport and wake-up), ms.
    pub ingest_to_infer_ms: Option<f64>,
    /// From infer's publish to detect's start, ms.
    pub infer_to_detect_ms: Option<f64>,
    /// From the sensor stamp to detect's publish, ms.
    pub end_to_end_ms: Option<f64>,
    /// Filled cells of the point map (points of the cloud).
    pub points: u32,
    /// Detections in the frame.
    pub detections: u32,
    /// Tracks in the frame.
    pub tracks: u32,
    /// The raw stamps of ingest, infer and detect.
    pub stamps: [StageStamps; 3],
}

impl Latency {
    /// The JSON Schema of the message (draft 2020-12), as the channel advertises it.
    pub const SCHEMA: &'static str = r#"{
  "$schema": "https://json-schema.org/draft/2020-12/schema",
  "title": "velofcn.Latency",
  "description": "Per-stage latency of one velofcn frame; stamps are CLOCK_MONOTONIC nanoseconds, durations milliseconds (null where a stamp is missing).",
  "type": "object",
  "properties": {
    "seq": {"type": "integer", "description": "frame sequence number"},
    "sensor_stamp_ns": {"type": "integer"},
    "ingest_ms": {"type": ["number", "null"]},
    "infer_ms": {"type": ["number", "null"]},
    "detect_ms": {"type": ["number", "null"]},
    "ingest_to_infer_ms": {"type": ["number", "null"]},
    "infer_to_detect_ms": {"type": ["number", "null"]},
    "end_to_end_ms": {"type": ["number", "null"]},
    "points": {"type": "integer"},
    "detections": {"type": "integer"},
    "tracks": {"type": "integer"},
    "stamps": {
      "type": "array",
      "description": "ingest, infer, detect",
      "items": {
        "type": "object",
        "properties": {"start_ns": {"type": "integer"}, "end_ns": {"type": "integer"}}
      }
    }
  }
}"#;

    /// The latency of `frame`.
    pub fn of(frame: &FrameView<'_>) -> Self {
        let h = frame.header;
        let ms = |ns: u64| ns as f64 * 1e-6;
        let stage = |s: Stage| {
            let t = h.stamp(s);
            t.is_valid().then(|| ms(t.duration_ns()))
        };
        let stamps = Stage::ALL.map(|s| StageStamps {
            start_ns: h.stamp(s).start_ns,
            end_ns: h.stamp(s).end_ns,
        });
        Self {
            seq: h.seq,
            sensor_stamp_ns: h.sensor_stamp_ns,
            ingest_ms: stage(Stage::Ingest),
            infer_ms: stage(Stage::Infer),
            detect_ms: stage(Stage::Detect),
            ingest_to_infer_ms: h.gap_ns(Stage::Ingest, Stage::Infer).map(ms),
            infer_to_detect_ms: h.gap_ns(Stage::Infer, Stage::Detect).map(ms),
            end_to_end_ms: h.latency_to_ns(Stage::Detect).map(ms),
            points: frame.points.filled() as u32,
            detections: frame.detections.as_slice().len() as u32,
            tracks: frame.tracks.as_slice().len() as u32,
            stamps,
        }
    }
}

/// The colour of track `id` (RGBA, 0..1): hues spread by the golden ratio, so that neighbouring ids differ,
/// full saturation, half transparent. The same id always gets the same colour.
pub fn track_color(id: u64) -> [f64; 4] {
    let h = (id as f64 * 0.618_033_988_749_895).fract() * 6.0;
    let x = 1.0 - (h % 2.0 - 1.0).abs();
    let (r, g, b) = match h as u32 {
        0 => (1.0, x, 0.0),
        1 => (x, 1.0, 0.0),
        2 => (0.0, 1.0, x),
        3 => (0.0, x, 1.0),
        4 => (x, 0.0, 1.0),
        _ => (1.0, 0.0, x),
    };
    [r, g, b, 0.5]
}

fn timestamp(unix_ns: u64) -> Timestamp {
    let sec = (unix_ns / 1_000_000_000).min(u32::MAX as u64) as u32;
    Timestamp::new(sec, (unix_ns % 1_000_000_000) as u32)
}

fn vec3(x: f64, y: f64, z: f64) -> Option<Vector3> {
    Some(Vector3 { x, y, z })
}

fn yaw_quaternion(yaw: f64) -> Option<Quaternion> {
    let (s, c) = (yaw / 2.0).sin_cos();
    Some(Quaternion {
        x: 0.0,
        y: 0.0,
        z: s,
        w: c,
    })
}

fn color(c: [f64; 4]) -> Option<Color> {
    Some(Color {
        r: c[0],
        g: c[1],
        b: c[2],
        a: c[3],
    })
}

/// One box as a scene entity: a cube (centre, size `length x width x height` along the box's own x, y, z,
/// yaw about z) and a label above it that faces the camera.
fn box_entity(
    id: String,
    t: Timestamp,
    b: &Detection,
    rgba: [f64; 4],
    label: String,
) -> SceneEntity {
    let (x, y, z) = (b.x as f64, b.y as f64, b.z as f64);
    let cube = CubePrimitive {
        pose: Some(Pose {
            position: vec3(x, y, z),
            orientation: yaw_quaternion(b.yaw as f64),
        }),
        size: vec3(b.length as f64, b.width as f64, b.height as f64),
        color: color(rgba),
    };
    let text = TextPrimitive {
        pose: Some(Pose {
            position: vec3(x, y, z + b.height as f64 / 2.0 + 0.5),
            orientation: yaw_quaternion(0.0),
        }),
        billboard: true,
        font_size: 14.0,
        scale_invariant: true,
        color: color([1.0, 1.0, 1.0, 1.0]),
        text: label,
    };
    SceneEntity {
        timestamp: Some(t),
        frame_id: SENSOR_FRAME.into(),
        id,
        cubes: vec![cube],
        texts: vec![text],
        ..SceneEntity::default()
    }
}

fn delete_all(t: Timestamp) -> Vec<SceneEntityDeletion> {
    vec![SceneEntityDeletion {
        timestamp: Some(t),
        r#type: scene_entity_deletion::Type::All as i32,
        id: String::new(),
    }]
}

/// Builds the messages of a frame. It keeps the point cloud's byte buffer between frames, so that after the
/// first frame the cloud's bytes are written into memory already held (the scene messages are small).
#[derive(Debug, Default)]
pub struct FrameEncoder {
    cloud: BytesMut,
}

impl FrameEncoder {
    /// A new encoder.
    pub fn new() -> Self {
        Self::default()
    }

    /// The filled cells of the point map (mask not 0) as a `foxglove.PointCloud` in [`SENSOR_FRAME`], at Unix
    /// time `unix_ns`: fields `x`, `y`, `z` (m), `intensity` (0..1), float32 at offsets 0, 4, 8, 12, stride
    /// [`POINT_STRIDE`], in row-major cell order.
    pub fn point_cloud(&mut self, points: &PointMapRef<'_>, unix_ns: u64) -> PointCloud {
        let planes = [Plane::X, Plane::Y, Plane::Z, Plane::Intensity].map(|p| points.plane(p));
        let mask = points.plane(Plane::Mask);
        self.cloud.clear();
        self.cloud.reserve(points.filled() * POINT_STRIDE as usize);
        for k in (0..mask.len()).filter(|&k| mask[k] != 0.0) {
            for plane in &planes {
                self.cloud.put_f32_le(plane[k]);
            }
        }
        let field = |name: &str, offset: u32| PackedElementField {
            name: name.into(),
            offset,
            r#type: NumericType::Float32 as i32,
        };
        PointCloud {
            timestamp: Some(timestamp(unix_ns)),
            frame_id: SENSOR_FRAME.into(),
            pose: Some(Pose {
                position: vec3(0.0, 0.0, 0.0),
                orientation: yaw_quaternion(0.0),
            }),
            point_stride: POINT_STRIDE,
            fields: vec![
                field("x", 0),
                field("y", 4),
                field("z", 8),
                field("intensity", 12),
            ],
            data: self.cloud.split().freeze(),
        }
    }

    /// The detections as a `foxglove.SceneUpdate`: delete every earlier entity, then one entity `det-<i>` per
    /// detection (a [`DETECTION_COLOR`] cube, label `det <i> <score>`), with the frame's `seq` in the
    /// entity's metadata.
    pub fn detection_scene(&self, frame: &FrameView<'_>, unix_ns: u64) -> SceneUpdate {
        let t = timestamp(unix_ns);
        let seq = frame.header.seq.to_string();
        let entities = frame
            .detections
            .as_slice()
            .iter()
            .enumerate()
            .map(|(i, d)| {
                let label = format!("det {i} {:.1}", d.score);
                let mut e = box_entity(format!("det-{i}"), t, d, DETECTION_COLOR, label);
                e.metadata = meta(&seq, &d.score.to_string());
                e
            });
        SceneUpdate {
            deletions: delete_all(t),
            entities: entities.collect(),
        }
    }

    /// The tracks as a `foxglove.SceneUpdate`: delete every earlier entity, then one entity `track-<id>` per
    /// track (a [`track_color`] cube, label `#<id> <speed> m/s`), with `seq` and `age` in its metadata.
    pub fn track_scene(&self, frame: &FrameView<'_>, unix_ns: u64) -> SceneUpdate {
        let t = timestamp(unix_ns);
        let seq = frame.header.seq.to_string();
        let entities = frame.tracks.as_slice().iter().map(|tr| {
            let speed = (tr.vx as f64).hypot(tr.vy as f64);
            let label = format!("#{} {speed:.1} m/s", tr.id);
            let mut e = box_entity(
                format!("track-{}", tr.id),
                t,
                &tr.bbox,
                track_color(tr.id),
                label,
            );
            e.metadata = meta(&seq, &tr.bbox.score.to_string());
            e.metadata.push(KeyValuePair {
                key: "age".into(),
                value: tr.age.to_string(),
            });
            e
        });
        SceneUpdate {
            deletions: delete_all(t),
            entities: entities.collect(),
        }
    }

    /// The transform from [`BASE_FRAME`] to [`SENSOR_FRAME`]: [`SENSOR_HEIGHT_M`] up, no rotation.
    pub fn transforms(&self, unix_ns: u64) -> FrameTransforms {
        FrameTransforms {
            transforms: vec![FrameTransform {
                timestamp: Some(timestamp(unix_ns)),
                parent_frame_id: BASE_FRAME.into(),
                child_frame_id: SENSOR_FRAME.into(),
                translation: vec3(0.0, 0.0, SENSOR_HEIGHT_M),
                rotation: yaw_quaternion(0.0),
            }],
        }
    }
}

fn meta(seq: &str, score: &str) -> Vec<KeyValuePair> {
    vec![
        KeyValuePair {
            key: "seq".into(),
            value: seq.into(),
        },
        KeyValuePair {
            key: "score".into(),
            value: score.into(),
        },
    ]
}
