//! One tree's statistics: every frame read, projected and measured.

use super::RealismError;
use super::cars::{CarSample, car_sample};
use super::ground::{GroundSample, ground_sample};
use super::map::{MapAccumulator, MapStats};
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};
use velofcn_geom::{Box3, PointMapRef, Projector, ProjectorConfig};
use velofcn_kitti::{Calib, Dataset, ObjectType, read_labels, read_velodyne};

/// The statistics of one KITTI tree, pooled over its frames.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TreeStats {
    /// The tree's root.
    pub root: PathBuf,
    /// Frames read.
    pub frames: usize,
    /// Frames with a label file (the car statistics come from these alone).
    pub labelled_frames: usize,
    /// The point-map statistics.
    pub map: MapStats,
    /// The ground of each frame that has enough points ahead.
    pub ground: Vec<GroundSample>,
    /// Every Car label of the labelled frames.
    pub cars: Vec<CarSample>,
}

/// Builds [`TreeStats`] frame by frame.
#[derive(Debug, Clone)]
pub struct StatsBuilder {
    projector: Projector,
    buf: Vec<f32>,
    acc: MapAccumulator,
    stats: TreeStats,
}

impl StatsBuilder {
    /// For the tree at `root`, with point maps from `projector`.
    pub fn new(root: &Path, projector: Projector) -> Self {
        let acc = MapAccumulator::new(projector.rows(), projector.cols());
        Self {
            buf: vec![0.0; projector.map_len()],
            stats: TreeStats {
                root: root.to_path_buf(),
                frames: 0,
                labelled_frames: 0,
                map: acc.finish(),
                ground: Vec::new(),
                cars: Vec::new(),
            },
            projector,
            acc,
        }
    }

    /// Adds one frame: its scan, and its Car boxes in the lidar frame when it is labelled (`None` skips the
    /// car statistics for it; `Some(&[])` is a labelled frame without cars).
    pub fn add_frame(
        &mut self,
        id: &str,
        points: &[[f32; 4]],
        cars: Option<&[Box3]>,
    ) -> Result<(), RealismError> {
        self.projector.project_into(points, &mut self.buf)?;
        let map = PointMapRef::new(self.projector.rows(), self.projector.cols(), &self.buf)?;
        self.acc.add(&map);
        self.stats.frames += 1;
        self.stats.ground.extend(ground_sample(id, points));
        if let Some(cars) = cars {
            self.stats.labelled_frames += 1;
            for b in cars {
                let s = car_sample(id, &self.projector, &map, points, b);
                self.stats.cars.push(s);
            }
        }
        Ok(())
    }

    /// The statistics of the frames added.
    pub fn finish(mut self) -> TreeStats {
        self.stats.map = self.acc.finish();
        self.stats
    }
}

/// The lidar-frame boxes of a frame's Car labels (Van, Truck, DontCare and the rest are left out).
fn car_boxes(label_path: &Path, calib_path: &Path) -> Result<Vec<Box3>, RealismError> {
    let labels = read_labels(label_path)?;
    if !labels.iter().any(|l| l.kind == ObjectType::Car) {
        return Ok(Vec::new());
    }
    let calib = Calib::read(calib_path)?;
    Ok(labels
        .iter()
        .filter(|l| l.kind == ObjectType::Car)
        .map(|l| calib.label_to_box(l))
        .collect())
}

/// Reads and measures every frame of the KITTI tree at `root` (`velodyne/*.bin`, `calib/`, optionally
/// `label_2/`) with the default projector (64 x 512, eq. 1). A frame is labelled when `label_2/ID.txt` exists;
/// the others only skip the car statistics. `progress(done, total)` is called after each frame.
///
/// Errors name the file: a tree that is not one, a scan that cannot be read, a label or calib file that does
/// not parse, or a tree without scans.
pub fn measure_tree(
    root: &Path,
    mut progress: impl FnMut(usize, usize),
) -> Result<TreeStats, RealismError> {
    let ds = Dataset::open(root)?;
    if ds.is_empty() {
        return Err(RealismError::NoScans {
            path: root.join("velodyne"),
        });
    }
    let mut b = StatsBuilder::new(root, Projector::new(ProjectorConfig::default())?);
    for (i, id) in ds.ids().iter().enumerate() {
        let points = read_velodyne(ds.velodyne_path(id))?;
        let label_path = ds.label_path(id);
        let cars = if ds.has_labels() && label_path.is_file() {
            Some(car_boxes(&label_path, &ds.calib_path(id))?)
        } else {
            None
        };
        b.add_frame(id, &points, cars.as_deref())?;
        progress(i + 1, ds.len());
    }
    Ok(b.finish())
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Vector3;

    #[test]
    fn labelled_and_unlabelled_frames_are_counted_apart() {
        let p = Projector::new(ProjectorConfig::default()).unwrap();
        let mut b = StatsBuilder::new(Path::new("t"), p);
        // A patch of road ahead and one point on a car 20 m ahead.
        let mut pts: Vec<[f32; 4]> = (0..50)
            .map(|k| [5.0 + k as f32 * 0.2, 0.0, -1.7, 0.3])
            .collect();
        pts.push([19.2, 0.0, -1.0, 0.5]);
        let car = Box3::new(Vector3::new(20.0, 0.0, -1.0), 2.0, 2.0, 2.0, 0.0);
        b.add_frame("a", &pts, Some(&[car])).unwrap();
        b.add_frame("b", &pts, None).unwrap();
        b.add_frame("c", &[], Some(&[])).unwrap();
        let s = b.finish();
        assert_eq!((s.frames, s.labelled_frames, s.map.frames), (3, 2, 3));
        assert_eq!(s.ground.len(), 2); // frame c has no ground
        assert_eq!(s.cars.len(), 1);
        assert_eq!((s.cars[0].frame.as_str(), s.cars[0].points), ("a", 1));
        assert_eq!(s.cars[0].cells, 476);
        assert!(s.cars[0].empty_cells < 476);
    }

    #[test]
    fn a_missing_tree_or_an_empty_one_is_an_error_naming_it() {
        let root =
            std::env::temp_dir().join(format!("velofcn-realism-empty-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&root);
        let e = measure_tree(&root, |_, _| {}).unwrap_err().to_string();
        assert!(e.contains("velofcn-realism-empty"), "{e}");
        for d in ["velodyne", "calib"] {
            std::fs::create_dir_all(root.join(d)).unwrap();
        }
        let e = measure_tree(&root, |_, _| {}).unwrap_err().to_string();
        assert!(
            e.contains("velodyne") && e.contains("no velodyne scans"),
            "{e}"
        );
        std::fs::write(root.join("velodyne/000000.bin"), [0u8; 7]).unwrap();
        let e = measure_tree(&root, |_, _| {}).unwrap_err().to_string();
        assert!(e.contains("000000.bin"), "{e}");
        std::fs::remove_dir_all(&root).unwrap();
    }
}
