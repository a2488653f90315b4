//! Training frames from the simulator, rendered on demand or pregenerated into memory.

use serde::{Deserialize, Serialize};
use velofcn_kitti::ObjectType;
use velofcn_sim::{SimConfig, SimFrame, Simulator};

use crate::error::{Result, TrainError};
use crate::sample::{GroundTruth, TrainFrame};
use crate::source::{FrameSource, MemorySource, crop_to_front};

/// Which simulated frames: `count` frames of simulator seed `seed`, indices `first .. first + count`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SimDataConfig {
    /// The simulator's seed (scenes are a function of (seed, index)).
    pub seed: u64,
    /// First frame index.
    pub first: u64,
    /// Number of frames.
    pub count: usize,
    /// Keep only points within this many degrees of straight ahead (saves memory and time; must cover the
    /// projector's half field of view plus the augmentation's yaw).
    pub crop_half_fov_deg: f32,
    /// The simulator's own config.
    pub sim: SimConfig,
}

impl Default for SimDataConfig {
    fn default() -> Self {
        Self {
            seed: 1,
            first: 0,
            count: 1000,
            crop_half_fov_deg: 60.0,
            sim: SimConfig::default(),
        }
    }
}

/// The ground truth of a simulated frame: every Car object positive, Van and Truck ignored, in the lidar frame.
/// The simulator's objects are used rather than its KITTI labels, so cars the camera would not label (outside
/// the image, fully hidden) are still not taught as background.
pub fn truth_from_sim(frame: &SimFrame) -> GroundTruth {
    let mut t = GroundTruth::default();
    for o in &frame.objects {
        match o.kind {
            ObjectType::Car => t.cars.push(o.bbox),
            ObjectType::Van | ObjectType::Truck => t.ignored.push(o.bbox),
            _ => {}
        }
    }
    t
}

/// Simulated frames rendered when asked for.
pub struct SimSource {
    cfg: SimDataConfig,
    sim: Simulator,
    scratch: SimFrame,
}

impl SimSource {
    /// A simulator for `cfg`.
    pub fn new(cfg: SimDataConfig) -> Result<Self> {
        let sim = Simulator::new(cfg.sim.clone(), cfg.seed).map_err(|e| TrainError::Config {
            field: "data.sim",
            reason: e.to_string(),
        })?;
        Ok(Self {
            cfg,
            sim,
            scratch: SimFrame::default(),
        })
    }

    /// Renders every frame into memory (cropped), calling `progress(done, total)` after each.
    pub fn pregenerate(mut self, mut progress: impl FnMut(usize, usize)) -> Result<MemorySource> {
        let mut frames = Vec::with_capacity(self.cfg.count);
        for i in 0..self.cfg.count {
            let mut f = TrainFrame::default();
            self.frame(i, &mut f)?;
            f.points.shrink_to_fit();
            frames.push(f);
            progress(i + 1, self.cfg.count);
        }
        Ok(MemorySource {
            frames,
            label: self.describe(),
        })
    }
}

impl FrameSource for SimSource {
    fn len(&self) -> usize {
        self.cfg.count
    }

    fn frame(&mut self, i: usize, out: &mut TrainFrame) -> Result<()> {
        if i >= self.cfg.count {
            return Err(TrainError::NoData(format!(
                "frame {i} of {}",
                self.cfg.count
            )));
        }
        self.sim
            .frame_into(self.cfg.first + i as u64, &mut self.scratch);
        out.truth = truth_from_sim(&self.scratch);
        out.points.clear();
        out.points.extend_from_slice(&self.scratch.points);
        crop_to_front(&mut out.points, self.cfg.crop_half_fov_deg);
        Ok(())
    }

    fn describe(&self) -> String {
        format!(
            "simulator seed {} frames {}..{}",
            self.cfg.seed,
            self.cfg.first,
            self.cfg.first + self.cfg.count as u64
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::augment::RigidTransform;
    use crate::sample::Sample;
    use velofcn_geom::{Box3, CellLabel, Projector, ProjectorConfig, decode_corners};

    /// On a simulated frame, every map cell's label is what the boxes say about its point, and every car's cell
    /// count and box targets are right.
    #[test]
    fn labels_on_a_simulated_frame_match_the_points_inside_the_boxes() {
        let cfg = SimDataConfig {
            count: 2,
            ..SimDataConfig::default()
        };
        let mut src = SimSource::new(cfg).unwrap();
        let proj = Projector::new(ProjectorConfig::default()).unwrap();
        let mut sample = Sample::new(proj.rows(), proj.cols());
        let mut frame = TrainFrame::default();
        let mut seen = (0, 0);
        for i in 0..2 {
            src.frame(i, &mut frame).unwrap();
            let truth = &frame.truth;
            let st = sample
                .fill(&proj, &frame, &RigidTransform::identity())
                .unwrap();
            let view = sample.view();
            let n = proj.rows() * proj.cols();
            let inside =
                |bs: &[Box3], p: &nalgebra::Vector3<f64>| bs.iter().any(|b| b.contains(p, 0.0));
            let mut per_car = vec![0u32; truth.cars.len()];
            for k in 0..n {
                let p = view.point(k);
                match sample.labels[k] {
                    CellLabel::Empty => assert!(!view.is_valid(k)),
                    CellLabel::Ignore => assert!(inside(&truth.ignored, &p)),
                    CellLabel::Background => {
                        assert!(view.is_valid(k));
                        assert!(
                            !inside(&truth.cars, &p) && !inside(&truth.ignored, &p),
                            "cell {k} at {p:?}"
                        );
                    }
                    CellLabel::Vehicle => {
                        let o = sample.owner[k] as usize;
                        assert!(truth.cars[o].contains(&p, 0.0) && !inside(&truth.ignored, &p));
                        per_car[o] += 1;
                        let code: [f64; 24] =
                            std::array::from_fn(|j| sample.boxes[j * n + k] as f64);
                        let fit = Box3::from_corners(&decode_corners(&p, &code));
                        assert!((fit.center - truth.cars[o].center).norm() < 1e-3);
                    }
                }
            }
            assert_eq!(per_car, sample.cells_per_car);
            assert_eq!(st.vehicle as u32, per_car.iter().sum::<u32>());
            seen.0 += st.vehicle;
            seen.1 += st.background;
        }
        assert!(seen.0 > 100 && seen.1 > 1000, "{seen:?}");
    }

    #[test]
    fn frames_are_deterministic_and_cropped() {
        let cfg = SimDataConfig {
            count: 1,
            crop_half_fov_deg: 50.0,
            ..SimDataConfig::default()
        };
        let (mut a, mut b) = (
            SimSource::new(cfg.clone()).unwrap(),
            SimSource::new(cfg).unwrap(),
        );
        let (mut fa, mut fb) = (TrainFrame::default(), TrainFrame::default());
        a.frame(0, &mut fa).unwrap();
        b.frame(0, &mut fb).unwrap();
        assert_eq!(fa, fb);
        assert!(!fa.points.is_empty());
        let t = 50f32.to_radians().tan();
        assert!(
            fa.points
                .iter()
                .all(|p| p[0] > 0.0 && p[1].abs() <= t * p[0])
        );
        assert!(a.frame(1, &mut fa).is_err());
    }
}
