//! `velofcn detect --pseudo-labels DIR`: the model's own detections on unlabelled real scans, written as a KITTI
//! `training/` tree that `velofcn train --pseudo DIR` mixes among the simulated frames (self-training).
//!
//! Confident detections become `Car` labels. Doubtful ones become `Van` labels, which the loss ignores (the
//! trainer treats Van and Truck as neither car nor background, after the paper), so a car the model is unsure of is
//! not taught as background. Every other cell of the camera's view is taught as background; the trainer ignores
//! the map outside that view, as for any KITTI frame.

use std::path::{Path, PathBuf};

use anyhow::{Context, bail};
use velofcn_detector::Detection;
use velofcn_kitti::{Calib, Label, ObjectType};

/// Where and how pseudo-labels are written.
#[derive(Debug, Clone)]
pub struct PseudoLabels {
    root: PathBuf,
    keep: f32,
    ignore: f32,
}

/// What one frame's pseudo-labels hold.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct PseudoCounts {
    /// Detections written as `Car`.
    pub cars: usize,
    /// Detections written as `Van` (ignored by the loss).
    pub ignored: usize,
}

impl PseudoLabels {
    /// Creates `root/{velodyne,calib,label_2}`. A detection whose `confidence` is at least `keep` becomes a car;
    /// one at least `ignore` (and below `keep`) an ignored box. Errors unless `0 <= ignore <= keep <= 1`.
    pub fn create(root: &Path, keep: f32, ignore: f32) -> anyhow::Result<Self> {
        if !(0.0..=1.0).contains(&keep) || !(0.0..=keep).contains(&ignore) {
            bail!(
                "--keep-confidence {keep} and --ignore-confidence {ignore}: need 0 <= ignore <= keep <= 1"
            );
        }
        for sub in ["velodyne", "calib", "label_2"] {
            let d = root.join(sub);
            std::fs::create_dir_all(&d).with_context(|| format!("creating {}", d.display()))?;
        }
        Ok(Self {
            root: root.to_path_buf(),
            keep,
            ignore,
        })
    }

    /// Writes frame `id`: its scan and calibration (hard links where the file system allows, else copies) and
    /// its label file.
    pub fn write(
        &self,
        id: &str,
        scan: &Path,
        calib_file: &Path,
        calib: &Calib,
        dets: &[Detection],
    ) -> anyhow::Result<PseudoCounts> {
        link_or_copy(scan, &self.root.join("velodyne").join(format!("{id}.bin")))?;
        link_or_copy(
            calib_file,
            &self.root.join("calib").join(format!("{id}.txt")),
        )?;
        let (text, counts) = self.label_text(calib, dets);
        let path = self.root.join("label_2").join(format!("{id}.txt"));
        std::fs::write(&path, text).with_context(|| format!("writing {}", path.display()))?;
        Ok(counts)
    }

    /// The label file of `dets`: one line per detection at or above `ignore`, in KITTI's camera frame.
    fn label_text(&self, calib: &Calib, dets: &[Detection]) -> (String, PseudoCounts) {
        let mut text = String::new();
        let mut counts = PseudoCounts::default();
        for d in dets {
            let kind = if d.confidence >= self.keep {
                counts.cars += 1;
                ObjectType::Car
            } else if d.confidence >= self.ignore {
                counts.ignored += 1;
                ObjectType::Van
            } else {
                continue;
            };
            let label = label_of(calib, d, kind);
            text.push_str(&label.to_line());
            text.push('\n');
        }
        (text, counts)
    }
}

/// A label line (no score) for detection `d` as `kind`; the 2D box is `-1 -1 -1 -1` when it misses the image.
fn label_of(calib: &Calib, d: &Detection, kind: ObjectType) -> Label {
    Label {
        kind,
        score: None,
        ..crate::detect::camera_label(calib, &d.bbox, 1.0)
    }
}

fn link_or_copy(from: &Path, to: &Path) -> anyhow::Result<()> {
    if to.exists() {
        std::fs::remove_file(to).with_context(|| format!("replacing {}", to.display()))?;
    }
    if std::fs::hard_link(from, to).is_err() {
        std::fs::copy(from, to)
            .with_context(|| format!("copying {} to {}", from.display(), to.display()))?;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use velofcn_detector::DetectionClass;
    use velofcn_geom::Box3;
    use velofcn_kitti::parse_label_line;

    fn det(x: f64, confidence: f32) -> Detection {
        Detection {
            bbox: Box3::new(nalgebra::Vector3::new(x, 0.5, -0.9), 4.0, 1.7, 1.5, 0.2),
            score: 1.0,
            count: 1,
            objectness: 0.9,
            num_points: 10,
            heading_confidence: 0.5,
            confidence,
            class: DetectionClass::Vehicle,
        }
    }

    fn calib() -> Calib {
        let p = Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("../velofcn-kitti/tests/fixtures/training/calib/000008.txt");
        Calib::read(&p).unwrap()
    }

    /// Confident detections become cars, doubtful ones ignored vans, the rest nothing; each line reads back as
    /// the box it came from.
    #[test]
    fn confidence_sorts_detections_into_cars_ignored_boxes_and_nothing() {
        let dir = std::env::temp_dir().join(format!("velofcn-pseudo-{}", std::process::id()));
        let p = PseudoLabels::create(&dir, 0.5, 0.1).unwrap();
        let c = calib();
        let dets = [
            det(10.0, 0.9),
            det(20.0, 0.5),
            det(30.0, 0.3),
            det(40.0, 0.05),
        ];
        let (text, counts) = p.label_text(&c, &dets);
        assert_eq!(
            counts,
            PseudoCounts {
                cars: 2,
                ignored: 1
            }
        );
        let labels: Vec<Label> = (text.lines().enumerate())
            .map(|(i, l)| parse_label_line(l, Path::new("pseudo.txt"), i + 1).unwrap())
            .collect();
        let kinds: Vec<ObjectType> = labels.iter().map(|l| l.kind).collect();
        assert_eq!(kinds, [ObjectType::Car, ObjectType::Car, ObjectType::Van]);
        for (l, d) in labels.iter().zip(&dets) {
            assert!(l.score.is_none());
            let back = c.label_to_box(l);
            assert!((back.center - d.bbox.center).norm() < 0.02, "{back:?}");
            assert!((back.length - d.bbox.length).abs() < 0.01);
        }
        std::fs::remove_dir_all(&dir).ok();
    }

    #[test]
    fn thresholds_out_of_order_are_an_error() {
        let dir = std::env::temp_dir().join(format!("velofcn-pseudo-bad-{}", std::process::id()));
        assert!(PseudoLabels::create(&dir, 0.3, 0.5).is_err());
        assert!(PseudoLabels::create(&dir, 1.5, 0.5).is_err());
        assert!(PseudoLabels::create(&dir, 0.5, -0.1).is_err());
    }
}
