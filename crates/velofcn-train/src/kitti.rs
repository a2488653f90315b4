//! Training frames from a KITTI object `training/` tree, optionally restricted to a frame-id list (the usual
//! train/val split files, one id per line).

use std::path::Path;

use velofcn_kitti::{Calib, Dataset, Label, ObjectType};

use crate::error::Result;
use crate::sample::{GroundTruth, TrainFrame};
use crate::source::FrameSource;

/// The ground truth of KITTI labels in the lidar frame: Car boxes positive, Van and Truck boxes ignored (paper,
/// "Experiments"); every other class is background like the rest of the scene.
pub fn truth_from_labels(labels: &[Label], calib: &Calib) -> GroundTruth {
    let mut t = GroundTruth::default();
    for l in labels {
        match l.kind {
            ObjectType::Car => t.cars.push(calib.label_to_box(l)),
            ObjectType::Van | ObjectType::Truck => t.ignored.push(calib.label_to_box(l)),
            _ => {}
        }
    }
    t
}

/// A KITTI tree (or the listed part of it) as a [`FrameSource`], read from disk frame by frame.
#[derive(Debug, Clone)]
pub struct KittiSource {
    dataset: Dataset,
}

impl KittiSource {
    /// Opens `training_dir`; with `ids`, keeps only the frames listed in that file.
    pub fn open(training_dir: &Path, ids: Option<&Path>) -> Result<Self> {
        let mut dataset = Dataset::open(training_dir)?;
        if let Some(list) = ids {
            let ids = Dataset::read_id_list(list)?;
            dataset = dataset.select(&ids)?;
        }
        Ok(Self { dataset })
    }

    /// The underlying dataset.
    pub fn dataset(&self) -> &Dataset {
        &self.dataset
    }
}

impl FrameSource for KittiSource {
    fn len(&self) -> usize {
        self.dataset.len()
    }

    fn frame(&mut self, i: usize, out: &mut TrainFrame) -> Result<()> {
        let id = self
            .dataset
            .ids()
            .get(i)
            .ok_or_else(|| {
                crate::TrainError::NoData(format!("frame {i} of {}", self.dataset.len()))
            })?
            .clone();
        let f = self.dataset.frame(&id)?;
        out.truth = truth_from_labels(&f.labels, &f.calib);
        out.points = f.points;
        Ok(())
    }

    fn describe(&self) -> String {
        format!(
            "KITTI {} ({} frames)",
            self.dataset.root().display(),
            self.dataset.len()
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::augment::RigidTransform;
    use crate::sample::Sample;
    use velofcn_geom::{Projector, ProjectorConfig};

    fn fixtures() -> std::path::PathBuf {
        Path::new(env!("CARGO_MANIFEST_DIR")).join("../velofcn-kitti/tests/fixtures/training")
    }

    /// Real KITTI frames give Car positives and Van/Truck ignored boxes, and an id list restricts the set.
    #[test]
    fn kitti_frames_become_training_samples() {
        let mut src = KittiSource::open(&fixtures(), None).unwrap();
        assert!(!src.is_empty());
        let proj = Projector::new(ProjectorConfig::default()).unwrap();
        let mut sample = Sample::new(proj.rows(), proj.cols());
        let mut frame = TrainFrame::default();
        let mut vehicle = 0;
        for i in 0..src.len() {
            src.frame(i, &mut frame).unwrap();
            let id = src.dataset().ids()[i].clone();
            let f = src.dataset().frame(&id).unwrap();
            let cars = f
                .labels
                .iter()
                .filter(|l| l.kind == ObjectType::Car)
                .count();
            let vans = f
                .labels
                .iter()
                .filter(|l| matches!(l.kind, ObjectType::Van | ObjectType::Truck))
                .count();
            assert_eq!(
                (frame.truth.cars.len(), frame.truth.ignored.len()),
                (cars, vans)
            );
            vehicle += sample
                .fill(&proj, &frame, &RigidTransform::identity())
                .unwrap()
                .vehicle;
        }
        assert!(vehicle > 0);
        let list =
            std::env::temp_dir().join(format!("velofcn-train-ids-{}.txt", std::process::id()));
        std::fs::write(&list, format!("{}\n", src.dataset().ids()[0])).unwrap();
        let one = KittiSource::open(&fixtures(), Some(&list)).unwrap();
        assert_eq!(one.len(), 1);
        std::fs::remove_file(&list).ok();
    }
}
