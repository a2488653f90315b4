//! Fixed-capacity detection and track lists.

use iceoryx2::prelude::ZeroCopySend;

/// Capacity of [`Detections`]; more boxes in one frame are counted in `truncated`.
pub const MAX_DETECTIONS: usize = 128;
/// Capacity of [`Tracks`]; more tracks are counted in `truncated`.
pub const MAX_TRACKS: usize = 128;

/// One vehicle box after NMS, lidar frame (x forward, y left, z up, metres; yaw about z,
/// radians, 0 along x).
#[derive(Debug, Default, Clone, Copy, PartialEq, ZeroCopySend)]
#[type_name("velofcn::Detection")]
#[repr(C)]
pub struct Detection {
    /// Box centre x.
    pub x: f32,
    /// Box centre y.
    pub y: f32,
    /// Box centre z.
    pub z: f32,
    /// Extent along the heading.
    pub length: f32,
    /// Extent across the heading.
    pub width: f32,
    /// Vertical extent.
    pub height: f32,
    /// Heading about z, radians from +x toward +y, in (-pi, pi]: the direction the vehicle faces when
    /// `heading_confidence` is above 0.5, otherwise known only up to a half-turn.
    pub yaw: f32,
    /// Confidence that ranks the detections: the paper's NMS count, or the score of the `[detect.rank]` table (see
    /// `velofcn_detector::RankConfig`); higher is surer. Comparable within one configuration only.
    pub score: f32,
    /// Number of candidate boxes that supported this one in NMS.
    pub support: u32,
    /// Probability, from the network's front/rear head, that the vehicle faces along `yaw` and not the opposite
    /// way; 0.5 when the model has no such head (the heading is then known up to a half-turn). For a track, its
    /// votes summed over its detections.
    pub heading_confidence: f32,
    /// Probability, in [0, 1], that this box is a true car: that it overlaps a ground-truth car's box with a
    /// bird's-eye-view IoU of at least 0.7 (KITTI's Car criterion), as Autoware's `existence_probability`. It is
    /// `score` mapped through the monotone calibration table of `[detect.confidence]`
    /// (`velofcn_detector::ConfidenceConfig`, fitted on simulated tuning frames by `velofcn calibrate`), so it
    /// orders detections as `score` does. Without a table it is uncalibrated: the vehicle probability of the
    /// picked cell. For a track, the confidence of the last detection matched to it.
    pub confidence: f32,
}

/// The detections of one frame.
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[type_name("velofcn::Detections")]
#[repr(C)]
pub struct Detections {
    /// Valid entries at the front of `items`.
    pub count: u32,
    /// Detections that did not fit.
    pub truncated: u32,
    /// The boxes; entries at and after `count` are unspecified.
    pub items: [Detection; MAX_DETECTIONS],
}

impl Default for Detections {
    fn default() -> Self {
        Self {
            count: 0,
            truncated: 0,
            items: [Detection::default(); MAX_DETECTIONS],
        }
    }
}

impl Detections {
    /// The valid entries (`count` is clamped to the capacity, so a corrupt count from shared
    /// memory never reads past the array).
    pub fn as_slice(&self) -> &[Detection] {
        &self.items[..(self.count as usize).min(MAX_DETECTIONS)]
    }

    /// Replaces the content with `items`, counting what does not fit.
    pub fn fill<I: IntoIterator<Item = Detection>>(&mut self, items: I) {
        let mut n = 0usize;
        let mut extra = 0u32;
        for d in items {
            if n < MAX_DETECTIONS {
                self.items[n] = d;
                n += 1;
            } else {
                extra = extra.saturating_add(1);
            }
        }
        self.count = n as u32;
        self.truncated = extra;
    }
}

/// One tracked vehicle.
#[derive(Debug, Default, Clone, Copy, PartialEq, ZeroCopySend)]
#[type_name("velofcn::Track")]
#[repr(C)]
pub struct Track {
    /// Stable identity while the track lives.
    pub id: u64,
    /// The tracked box (state estimate), lidar frame.
    pub bbox: Detection,
    /// Velocity along x, m/s.
    pub vx: f32,
    /// Velocity along y, m/s.
    pub vy: f32,
    /// Frames since the track was born.
    pub age: u32,
    /// Consecutive frames without an associated detection.
    pub misses: u32,
}

/// The tracks of one frame.
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[type_name("velofcn::Tracks")]
#[repr(C)]
pub struct Tracks {
    /// Valid entries at the front of `items`.
    pub count: u32,
    /// Tracks that did not fit.
    pub truncated: u32,
    /// The tracks; entries at and after `count` are unspecified.
    pub items: [Track; MAX_TRACKS],
}

impl Default for Tracks {
    fn default() -> Self {
        Self {
            count: 0,
            truncated: 0,
            items: [Track::default(); MAX_TRACKS],
        }
    }
}

impl Tracks {
    /// The valid entries (clamped to the capacity).
    pub fn as_slice(&self) -> &[Track] {
        &self.items[..(self.count as usize).min(MAX_TRACKS)]
    }

    /// Replaces the content with `items`, counting what does not fit.
    pub fn fill<I: IntoIterator<Item = Track>>(&mut self, items: I) {
        let mut n = 0usize;
        let mut extra = 0u32;
        for t in items {
            if n < MAX_TRACKS {
                self.items[n] = t;
                n += 1;
            } else {
                extra = extra.saturating_add(1);
            }
        }
        self.count = n as u32;
        self.truncated = extra;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn fill_counts_overflow_and_slice_clamps() {
        let mut d = Detections::default();
        d.fill((0..MAX_DETECTIONS + 3).map(|i| Detection {
            score: i as f32,
            ..Default::default()
        }));
        assert_eq!(d.count as usize, MAX_DETECTIONS);
        assert_eq!(d.truncated, 3);
        assert_eq!(
            d.as_slice().last().unwrap().score,
            (MAX_DETECTIONS - 1) as f32
        );
        d.count = u32::MAX;
        assert_eq!(d.as_slice().len(), MAX_DETECTIONS);
        d.fill(std::iter::empty());
        assert!(d.as_slice().is_empty());
        assert_eq!(d.truncated, 0);
    }

    #[test]
    fn tracks_fill_round_trips() {
        let mut t = Tracks::default();
        t.fill((0..5).map(|i| Track {
            id: i,
            age: i as u32,
            ..Default::default()
        }));
        assert_eq!(
            t.as_slice().iter().map(|t| t.id).collect::<Vec<_>>(),
            vec![0, 1, 2, 3, 4]
        );
        t.count = 999;
        assert_eq!(t.as_slice().len(), MAX_TRACKS);
    }
}
