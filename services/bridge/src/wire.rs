//! The bridge's wire format: one JSON object per Zenoh sample (UTF-8, no byte order to state).
//!
//! JSON is self-describing: every field is named, so a consumer in any language reads it with its
//! standard library (Python's `json`, `JSON.parse`, nlohmann, ...) and no copy of our C layout, and
//! a field added later is ignored by an older reader. A frame's detections are a few hundred bytes
//! to a few kB, so the text costs little next to the network.
//!
//! Every message has `schema` ([`WIRE_SCHEMA`]), `kind` (`"detections"`, `"tracks"`, `"points"`)
//! and `frame` ([`WireFrame`]: the sequence number, the sensor stamp and every stage's stamps).
//! Positions are metres in the lidar frame (x forward, y left, z up), angles radians from +x toward
//! +y, velocities m/s, stamps nanoseconds of the producing host's CLOCK_MONOTONIC (0: not stamped).
//! A field is only added within one schema version; a removed, renamed or retyped field bumps it.
//! Numbers are finite: a non-finite value (never produced by detect) would be written as `null`.

use serde::{Deserialize, Serialize};
use velofcn_msgs::{Detection, FrameHeader, Stage, StageStamp, Track};

/// Version of the wire format; a consumer rejects messages of another version.
pub const WIRE_SCHEMA: u32 = 1;

/// When a stage started and finished a frame (CLOCK_MONOTONIC ns; 0: not stamped).
#[derive(Debug, Default, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct WireStamp {
    /// When the stage took the frame.
    pub start_ns: u64,
    /// When the stage published it.
    pub end_ns: u64,
}

impl From<StageStamp> for WireStamp {
    fn from(s: StageStamp) -> Self {
        Self {
            start_ns: s.start_ns,
            end_ns: s.end_ns,
        }
    }
}

/// The stamps of the three stages.
#[derive(Debug, Default, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct WireStamps {
    /// ingest (scan -> point map).
    pub ingest: WireStamp,
    /// infer (the network).
    pub infer: WireStamp,
    /// detect (boxes, NMS, tracker); `end_ns` is when detect published the frame.
    pub detect: WireStamp,
}

/// The frame a message belongs to: the iceoryx2 [`FrameHeader`]'s identity and timeline.
#[derive(Debug, Default, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct WireFrame {
    /// Frame sequence number given by ingest (from 0; it restarts when ingest restarts).
    pub seq: u64,
    /// CLOCK_MONOTONIC ns when the scan was complete (the last point fired, for a Velodyne).
    pub sensor_stamp_ns: u64,
    /// Per-stage stamps.
    pub stamps: WireStamps,
    /// detect's process id: track ids are unique per detect process.
    pub detect_pid: u32,
    /// detect's restart generation (the launcher's count of restarts).
    pub detect_generation: u32,
    /// CLOCK_MONOTONIC ns when the bridge handed the message to Zenoh.
    pub bridge_ns: u64,
}

impl WireFrame {
    /// The frame of `h`, stamped `bridge_ns`.
    pub fn new(h: &FrameHeader, bridge_ns: u64) -> Self {
        let d = h.stats[Stage::Detect.index()];
        Self {
            seq: h.seq,
            sensor_stamp_ns: h.sensor_stamp_ns,
            stamps: WireStamps {
                ingest: h.stamp(Stage::Ingest).into(),
                infer: h.stamp(Stage::Infer).into(),
                detect: h.stamp(Stage::Detect).into(),
            },
            detect_pid: d.pid,
            detect_generation: d.generation,
            bridge_ns,
        }
    }
}

/// One vehicle box (lidar frame).
#[derive(Debug, Default, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct WireBox {
    /// Centre x, m.
    pub x: f32,
    /// Centre y, m.
    pub y: f32,
    /// Centre z, m.
    pub z: f32,
    /// Extent along the heading, m.
    pub length: f32,
    /// Extent across the heading, m.
    pub width: f32,
    /// Vertical extent, m.
    pub height: f32,
    /// Heading about z, rad, in (-pi, pi].
    pub yaw: f32,
    /// Rank score (unbounded, higher is surer; comparable within one configuration).
    pub score: f32,
    /// Candidates that supported the box in NMS (for a track: its hits).
    pub support: u32,
    /// Probability that the vehicle faces along `yaw` (0.5: known up to a half-turn).
    pub heading_confidence: f32,
    /// Probability in [0, 1] that the box is a true car (BEV IoU >= 0.7 with one), calibrated from
    /// `score`; for a track, its last detection's.
    pub confidence: f32,
}

impl From<&Detection> for WireBox {
    fn from(d: &Detection) -> Self {
        Self {
            x: d.x,
            y: d.y,
            z: d.z,
            length: d.length,
            width: d.width,
            height: d.height,
            yaw: d.yaw,
            score: d.score,
            support: d.support,
            heading_confidence: d.heading_confidence,
            confidence: d.confidence,
        }
    }
}

/// One track.
#[derive(Debug, Default, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct WireTrack {
    /// Identity while the track lives (unique per detect process: see [`WireFrame::detect_pid`]).
    pub id: u64,
    /// The tracked box.
    #[serde(rename = "box")]
    pub bbox: WireBox,
    /// Velocity along x, m/s.
    pub vx: f32,
    /// Velocity along y, m/s.
    pub vy: f32,
    /// Frames since the track was born.
    pub age: u32,
    /// Consecutive frames without a detection.
    pub misses: u32,
}

impl From<&Track> for WireTrack {
    fn from(t: &Track) -> Self {
        Self {
            id: t.id,
            bbox: (&t.bbox).into(),
            vx: t.vx,
            vy: t.vy,
            age: t.age,
            misses: t.misses,
        }
    }
}

/// `velofcn/<prefix>/detections`: the detections of one frame.
#[derive(Debug, Default, Clone, PartialEq, Serialize, Deserialize)]
pub struct DetectionsMsg {
    /// [`WIRE_SCHEMA`].
    pub schema: u32,
    /// `"detections"`.
    pub kind: String,
    /// The frame.
    pub frame: WireFrame,
    /// Detections detect could not fit in its message (beyond 128).
    pub truncated: u32,
    /// The boxes.
    pub detections: Vec<WireBox>,
}

/// `velofcn/<prefix>/tracks`: the tracks of one frame.
#[derive(Debug, Default, Clone, PartialEq, Serialize, Deserialize)]
pub struct TracksMsg {
    /// [`WIRE_SCHEMA`].
    pub schema: u32,
    /// `"tracks"`.
    pub kind: String,
    /// The frame.
    pub frame: WireFrame,
    /// Tracks detect could not fit in its message (beyond 128).
    pub truncated: u32,
    /// The tracks.
    pub tracks: Vec<WireTrack>,
}

/// `velofcn/<prefix>/points`: every `stride`-th valid cell of one frame's point map, as four
/// arrays of equal length (sensor frame, m; intensity 0..1).
#[derive(Debug, Default, Clone, PartialEq, Serialize, Deserialize)]
pub struct PointsMsg {
    /// [`WIRE_SCHEMA`].
    pub schema: u32,
    /// `"points"`.
    pub kind: String,
    /// The frame.
    pub frame: WireFrame,
    /// The point map's rows and columns.
    pub rows: u32,
    /// Columns.
    pub cols: u32,
    /// One valid cell in `stride` is kept, in row-major order.
    pub stride: u32,
    /// x of each point, m.
    pub x: Vec<f32>,
    /// y, m.
    pub y: Vec<f32>,
    /// z, m.
    pub z: Vec<f32>,
    /// Reflectance, 0..1.
    pub intensity: Vec<f32>,
}

impl DetectionsMsg {
    /// An empty message with room for `capacity` boxes (reused frame after frame).
    pub fn with_capacity(capacity: usize) -> Self {
        Self {
            schema: WIRE_SCHEMA,
            kind: "detections".into(),
            detections: Vec::with_capacity(capacity),
            ..Self::default()
        }
    }

    /// Replaces the content with one frame's; allocates nothing within the capacity.
    pub fn set(&mut self, frame: WireFrame, truncated: u32, items: &[Detection]) {
        self.frame = frame;
        self.truncated = truncated;
        self.detections.clear();
        self.detections.extend(items.iter().map(WireBox::from));
    }
}

impl TracksMsg {
    /// An empty message with room for `capacity` tracks.
    pub fn with_capacity(capacity: usize) -> Self {
        Self {
            schema: WIRE_SCHEMA,
            kind: "tracks".into(),
            tracks: Vec::with_capacity(capacity),
            ..Self::default()
        }
    }

    /// Replaces the content with one frame's; allocates nothing within the capacity.
    pub fn set(&mut self, frame: WireFrame, truncated: u32, items: &[Track]) {
        self.frame = frame;
        self.truncated = truncated;
        self.tracks.clear();
        self.tracks.extend(items.iter().map(WireTrack::from));
    }
}

impl PointsMsg {
    /// An empty message for maps of `cells` cells kept one in `stride`.
    pub fn with_capacity(cells: usize, stride: u32) -> Self {
        let n = cells / stride.max(1) as usize + 1;
        Self {
            schema: WIRE_SCHEMA,
            kind: "points".into(),
            stride: stride.max(1),
            x: Vec::with_capacity(n),
            y: Vec::with_capacity(n),
            z: Vec::with_capacity(n),
            intensity: Vec::with_capacity(n),
            ..Self::default()
        }
    }

    /// Replaces the content with every `stride`-th valid cell of `map`.
    pub fn set(&mut self, frame: WireFrame, map: velofcn_msgs::PointMapRef<'_>) {
        use velofcn_msgs::Plane;
        self.frame = frame;
        (self.rows, self.cols) = (map.rows() as u32, map.cols() as u32);
        for v in [&mut self.x, &mut self.y, &mut self.z, &mut self.intensity] {
            v.clear();
        }
        let (px, py, pz, pi) = (
            map.plane(Plane::X),
            map.plane(Plane::Y),
            map.plane(Plane::Z),
            map.plane(Plane::Intensity),
        );
        let valid = (0..map.rows() * map.cols()).filter(|&k| map.is_valid(k));
        for k in valid.step_by(self.stride.max(1) as usize) {
            self.x.push(px[k]);
            self.y.push(py[k]);
            self.z.push(pz[k]);
            self.intensity.push(pi[k]);
        }
    }
}

/// Writes `msg` as JSON into `buf` (cleared first; its capacity is reused).
pub fn encode<T: Serialize>(msg: &T, buf: &mut Vec<u8>) -> Result<(), serde_json::Error> {
    buf.clear();
    serde_json::to_writer(&mut *buf, msg)
}

#[cfg(test)]
mod tests;
