//! Where training frames come from: anything that can produce frame `i` of a fixed-size set.

use crate::error::Result;
use crate::sample::TrainFrame;

/// A set of training frames, read by index. Implementations must be deterministic: frame `i` is always the same.
pub trait FrameSource: Send {
    /// Number of frames.
    fn len(&self) -> usize;
    /// Whether the set is empty.
    fn is_empty(&self) -> bool {
        self.len() == 0
    }
    /// Writes frame `i` (`i < len()`) into `out`, reusing its storage.
    fn frame(&mut self, i: usize, out: &mut TrainFrame) -> Result<()>;
    /// A short description for logs and checkpoints.
    fn describe(&self) -> String;
}

/// Frames held in memory (e.g. pregenerated simulator frames).
#[derive(Debug, Clone, Default)]
pub struct MemorySource {
    /// The frames.
    pub frames: Vec<TrainFrame>,
    /// What they are.
    pub label: String,
}

impl FrameSource for MemorySource {
    fn len(&self) -> usize {
        self.frames.len()
    }

    fn frame(&mut self, i: usize, out: &mut TrainFrame) -> Result<()> {
        let f = self.frames.get(i).ok_or_else(|| {
            crate::TrainError::NoData(format!("frame {i} of {}", self.frames.len()))
        })?;
        out.points.clear();
        out.points.extend_from_slice(&f.points);
        out.truth.clone_from(&f.truth);
        Ok(())
    }

    fn describe(&self) -> String {
        format!("{} ({} frames in memory)", self.label, self.frames.len())
    }
}

/// Keeps only the points whose azimuth is within `half_fov_deg` of straight ahead (+x): the front view the
/// projector uses plus a margin for the augmentation's yaw. Saves memory when frames are cached.
pub fn crop_to_front(points: &mut Vec<[f32; 4]>, half_fov_deg: f32) {
    let t = half_fov_deg.to_radians().tan();
    if half_fov_deg >= 90.0 {
        return;
    }
    points.retain(|p| p[0] > 0.0 && p[1].abs() <= t * p[0]);
}
