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

/// Two sets as one: every frame of `primary`, then `extra`'s frames repeated until they make `fraction` of the
/// whole. Self-training uses it to put a few pseudo-labelled real scans among thousands of simulated frames: the
/// trainer's seeded shuffle then spreads them through each epoch.
pub struct MixedSource {
    primary: Box<dyn FrameSource>,
    extra: Box<dyn FrameSource>,
    extra_len: usize,
}

impl MixedSource {
    /// Mixes `extra` into `primary` as `fraction` (in (0, 1)) of the frames. Errors when `fraction` is outside
    /// (0, 1) or either set is empty.
    pub fn new(
        primary: Box<dyn FrameSource>,
        extra: Box<dyn FrameSource>,
        fraction: f64,
    ) -> Result<Self> {
        if !(fraction > 0.0 && fraction < 1.0) {
            return Err(crate::TrainError::Config {
                field: "pseudo.fraction",
                reason: format!("{fraction} is not in (0, 1)"),
            });
        }
        if primary.is_empty() || extra.is_empty() {
            return Err(crate::TrainError::NoData(format!(
                "mixing {} into {}",
                extra.describe(),
                primary.describe()
            )));
        }
        let p = primary.len() as f64;
        let extra_len = ((p * fraction / (1.0 - fraction)).round() as usize).max(1);
        Ok(Self {
            primary,
            extra,
            extra_len,
        })
    }
}

impl FrameSource for MixedSource {
    fn len(&self) -> usize {
        self.primary.len() + self.extra_len
    }

    fn frame(&mut self, i: usize, out: &mut TrainFrame) -> Result<()> {
        let p = self.primary.len();
        if i < p {
            self.primary.frame(i, out)
        } else if i < p + self.extra_len {
            self.extra.frame((i - p) % self.extra.len(), out)
        } else {
            Err(crate::TrainError::NoData(format!(
                "frame {i} of {}",
                self.len()
            )))
        }
    }

    fn describe(&self) -> String {
        format!(
            "{} + {} as {} of {} frames",
            self.primary.describe(),
            self.extra.describe(),
            self.extra_len,
            self.len()
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sample::GroundTruth;

    /// `n` frames whose single point's x is `base + i`: a frame says where it came from.
    fn tagged(n: usize, base: f32) -> Box<dyn FrameSource> {
        let frames = (0..n)
            .map(|i| TrainFrame {
                points: vec![[base + i as f32, 0.0, 0.0, 0.0]],
                truth: GroundTruth::default(),
            })
            .collect();
        Box::new(MemorySource {
            frames,
            label: format!("tagged {base}"),
        })
    }

    #[test]
    fn the_extra_set_repeats_to_its_share_after_every_primary_frame() {
        let mut m = MixedSource::new(tagged(9, 0.0), tagged(2, 100.0), 0.25).unwrap();
        // 9 primary frames and 3 extra ones: 3 / 12 = 0.25.
        assert_eq!(m.len(), 12);
        let mut f = TrainFrame::default();
        let xs: Vec<f32> = (0..m.len())
            .map(|i| {
                m.frame(i, &mut f).unwrap();
                f.points[0][0]
            })
            .collect();
        let want = [0., 1., 2., 3., 4., 5., 6., 7., 8., 100., 101., 100.];
        assert_eq!(xs, want);
        assert!(m.frame(12, &mut f).is_err());
        assert!(m.describe().contains("3 of 12"), "{}", m.describe());
    }

    #[test]
    fn a_bad_fraction_or_an_empty_set_is_an_error() {
        for bad in [0.0, 1.0, -0.1, f64::NAN] {
            let e = MixedSource::new(tagged(3, 0.0), tagged(1, 9.0), bad).err();
            assert!(
                e.is_some_and(|e| e.to_string().contains("pseudo.fraction")),
                "{bad}"
            );
        }
        assert!(MixedSource::new(tagged(3, 0.0), tagged(0, 9.0), 0.5).is_err());
        assert!(MixedSource::new(tagged(0, 0.0), tagged(2, 9.0), 0.5).is_err());
    }
}
