//! The [`FrameHeader`] that rides in every sample's iceoryx2 user header.

use iceoryx2::prelude::ZeroCopySend;

/// Version of the message layout. Bumped on any change of a `#[repr(C)]` type in this crate; a
/// consumer rejects samples of another version. 3: `Detection::confidence` added (after
/// `heading_confidence`; `Detection` 40 -> 44 bytes, `Track` 64 -> 72).
pub const SCHEMA_VERSION: u32 = 3;

/// Number of stage slots in a [`FrameHeader`] (three are used: ingest, infer, detect).
pub const MAX_STAGES: usize = 4;

/// Human names of the stage slots, indexed by [`Stage`].
pub const STAGE_NAMES: [&str; MAX_STAGES] = ["ingest", "infer", "detect", "spare"];

/// A pipeline stage: the index of its slot in [`FrameHeader::stamps`] and [`FrameHeader::stats`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[repr(u32)]
pub enum Stage {
    /// Projection of a scan into a point map.
    Ingest = 0,
    /// The FCN forward pass.
    Infer = 1,
    /// Decoding, NMS and tracking.
    Detect = 2,
}

impl Stage {
    /// The three stages in pipeline order.
    pub const ALL: [Stage; 3] = [Stage::Ingest, Stage::Infer, Stage::Detect];

    /// Slot index in the header arrays.
    pub const fn index(self) -> usize {
        self as usize
    }

    /// The stage's name (`"ingest"`, `"infer"`, `"detect"`).
    pub const fn name(self) -> &'static str {
        STAGE_NAMES[self as usize]
    }
}

/// When a stage started and finished work on one frame, in nanoseconds of CLOCK_MONOTONIC
/// (the same clock in every process of the host). Zero means "not stamped".
#[derive(Debug, Default, Clone, Copy, PartialEq, Eq, ZeroCopySend)]
#[type_name("velofcn::StageStamp")]
#[repr(C)]
pub struct StageStamp {
    /// CLOCK_MONOTONIC when the stage took the frame (after its input was received).
    pub start_ns: u64,
    /// CLOCK_MONOTONIC just before the stage published its output.
    pub end_ns: u64,
}

impl StageStamp {
    /// Whether both ends are stamped and ordered.
    pub fn is_valid(&self) -> bool {
        self.start_ns != 0 && self.end_ns >= self.start_ns
    }

    /// `end - start` in nanoseconds (0 when not valid).
    pub fn duration_ns(&self) -> u64 {
        if self.is_valid() {
            self.end_ns - self.start_ns
        } else {
            0
        }
    }
}

/// Cumulative counters of one stage's process, written at the moment it publishes a frame, so
/// that a consumer of the last topic accounts for every frame without asking the processes.
#[derive(Debug, Default, Clone, Copy, PartialEq, Eq, ZeroCopySend)]
#[type_name("velofcn::StageStats")]
#[repr(C)]
pub struct StageStats {
    /// Process id of the stage (0: no stage wrote this slot).
    pub pid: u32,
    /// Restart generation of the process (incremented by the launcher on each restart).
    pub generation: u32,
    /// CPU time of the whole process so far (user + system), nanoseconds.
    pub cpu_ns: u64,
    /// Input frames received since the process started.
    pub received: u64,
    /// Input frames missing from the sequence since the first one received (overwritten in a
    /// full buffer by safe overflow, or never produced upstream).
    pub dropped_in: u64,
    /// Input samples rejected as malformed (wrong schema version or dimensions).
    pub rejected: u64,
    /// Frames published since the process started (including this one).
    pub published: u64,
    /// Frames this stage could not publish (no sample to loan, send failure).
    pub dropped_out: u64,
}

/// The user header of every velofcn sample.
#[derive(Debug, Default, Clone, Copy, PartialEq, Eq, ZeroCopySend)]
#[type_name("velofcn::FrameHeader")]
#[repr(C)]
pub struct FrameHeader {
    /// Must equal [`SCHEMA_VERSION`].
    pub schema_version: u32,
    /// Number of elements per plane cell; for map payloads the number of planes.
    pub planes: u32,
    /// Frame sequence number given by ingest, starting at 0, +1 per scan read.
    pub seq: u64,
    /// CLOCK_MONOTONIC nanoseconds when the scan was complete at the sensor side (for files:
    /// when ingest finished reading it).
    pub sensor_stamp_ns: u64,
    /// Rows (elevation) of the map payloads.
    pub rows: u32,
    /// Columns (azimuth) of the map payloads.
    pub cols: u32,
    /// Per-stage timing, indexed by [`Stage`].
    pub stamps: [StageStamp; MAX_STAGES],
    /// Per-stage counters, indexed by [`Stage`].
    pub stats: [StageStats; MAX_STAGES],
}

impl FrameHeader {
    /// A header for a new frame at ingest.
    pub fn new(seq: u64, sensor_stamp_ns: u64, rows: u32, cols: u32, planes: u32) -> Self {
        Self {
            schema_version: SCHEMA_VERSION,
            planes,
            seq,
            sensor_stamp_ns,
            rows,
            cols,
            ..Self::default()
        }
    }

    /// The stamp of `stage`.
    pub fn stamp(&self, stage: Stage) -> StageStamp {
        self.stamps[stage.index()]
    }

    /// End-to-end latency from the sensor stamp to the end of `stage`, nanoseconds.
    pub fn latency_to_ns(&self, stage: Stage) -> Option<u64> {
        let s = self.stamps[stage.index()];
        (s.is_valid() && s.end_ns >= self.sensor_stamp_ns && self.sensor_stamp_ns != 0)
            .then(|| s.end_ns - self.sensor_stamp_ns)
    }

    /// Transport gap between the end of `from` and the start of `to`, nanoseconds.
    pub fn gap_ns(&self, from: Stage, to: Stage) -> Option<u64> {
        let a = self.stamps[from.index()];
        let b = self.stamps[to.index()];
        (a.is_valid() && b.is_valid() && b.start_ns >= a.end_ns).then(|| b.start_ns - a.end_ns)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn latency_and_gaps_follow_stamps() {
        let mut h = FrameHeader::new(7, 1_000, 64, 512, 6);
        h.stamps[0] = StageStamp {
            start_ns: 1_100,
            end_ns: 1_500,
        };
        h.stamps[1] = StageStamp {
            start_ns: 1_600,
            end_ns: 9_600,
        };
        assert_eq!(h.latency_to_ns(Stage::Ingest), Some(500));
        assert_eq!(h.latency_to_ns(Stage::Infer), Some(8_600));
        assert_eq!(h.gap_ns(Stage::Ingest, Stage::Infer), Some(100));
        assert_eq!(h.latency_to_ns(Stage::Detect), None);
        assert_eq!(h.gap_ns(Stage::Infer, Stage::Detect), None);
        assert_eq!(h.stamp(Stage::Infer).duration_ns(), 8_000);
    }

    #[test]
    fn unordered_stamp_is_invalid() {
        let s = StageStamp {
            start_ns: 5,
            end_ns: 4,
        };
        assert!(!s.is_valid());
        assert_eq!(s.duration_ns(), 0);
        assert!(!StageStamp::default().is_valid());
    }

    #[test]
    fn stage_indices_match_names() {
        for s in Stage::ALL {
            assert_eq!(STAGE_NAMES[s.index()], s.name());
        }
    }
}
