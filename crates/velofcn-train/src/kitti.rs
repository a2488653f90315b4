//! Training frames from a KITTI object `training/` tree, optionally restricted to a frame-id list (the usual
//! train/val split files, one id per line).

use std::path::Path;

use velofcn_kitti::{Calib, Dataset, KITTI_IMAGE_SIZE, Label, ObjectType};

use crate::error::Result;
use crate::sample::{GroundTruth, LabelledView, TrainFrame};
use crate::source::FrameSource;

/// The ground truth of KITTI labels in the lidar frame: Car boxes positive, Van and Truck boxes ignored (paper,
/// "Experiments"); every other class is background like the rest of the scene, but only where labels exist: points
/// outside the camera image or inside a DontCare box carry no loss ([`LabelledView`]).
pub fn truth_from_labels(labels: &[Label], calib: &Calib) -> GroundTruth {
    let mut t = GroundTruth::default();
    let mut dont_care = Vec::new();
    for l in labels {
        match l.kind {
            ObjectType::Car => t.cars.push(calib.label_to_box(l)),
            ObjectType::Van | ObjectType::Truck => t.ignored.push(calib.label_to_box(l)),
            ObjectType::DontCare => dont_care.push(l.bbox),
            _ => {}
        }
    }
    t.labelled = Some(LabelledView {
        calib: *calib,
        image_size: KITTI_IMAGE_SIZE,
        dont_care,
    });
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

    /// Cells outside the camera's view, and in DontCare boxes, carry no loss: only the image's part of the map is
    /// labelled. Checked cell by cell against the calibration, with and without an augmentation.
    #[test]
    fn only_the_labelled_view_is_taught_as_background() {
        let mut src = KittiSource::open(&fixtures(), None).unwrap();
        let proj = Projector::new(ProjectorConfig::default()).unwrap();
        let n = proj.rows() * proj.cols();
        let mut sample = Sample::new(proj.rows(), proj.cols());
        let mut frame = TrainFrame::default();
        let mut saw_dont_care = false;
        for i in 0..src.len() {
            src.frame(i, &mut frame).unwrap();
            let view = frame.truth.labelled.clone().unwrap();
            saw_dont_care |= !view.dont_care.is_empty();
            for t in [
                RigidTransform::identity(),
                RigidTransform::new(0.0, 0.0, 0.1, nalgebra::Vector3::new(1.0, 0.5, 0.0)),
            ] {
                sample.fill(&proj, &frame, &t).unwrap();
                let (mut outside, mut bg) = (0, 0);
                for k in 0..n {
                    let p = |pl: velofcn_geom::Plane| sample.map[pl.index() * n + k] as f64;
                    use velofcn_geom::Plane::{X, Y, Z};
                    let back = t.rotation.transpose()
                        * (nalgebra::Vector3::new(p(X), p(Y), p(Z)) - t.translation);
                    match sample.labels[k] {
                        velofcn_geom::CellLabel::Background => {
                            assert!(
                                view.covers(&back),
                                "cell {k} taught as background outside the view"
                            );
                            bg += 1;
                        }
                        velofcn_geom::CellLabel::Ignore if !view.covers(&back) => outside += 1,
                        _ => {}
                    }
                }
                // The map spans +-45 degrees, the image about +-41: a band at each side is ignored.
                assert!(
                    outside > n / 50 && bg > n / 4,
                    "{outside} ignored outside, {bg} background"
                );
            }
        }
        assert!(saw_dont_care, "the fixtures hold DontCare boxes");
    }
}
