//! One training sample: the projected point map (the network's input) and its targets, made by the project's one
//! label maker, [`velofcn_geom::fill_targets`].
//!
//! Labels (paper, Sec. "Experiments"): points inside a Car box are 1 with the 24-d target of eq. (4), points inside
//! a Van or Truck box are ignored, every other point is 0, empty cells carry no loss.

use velofcn_geom::{
    Box3, CellLabel, ENCODING_LEN, PLANES, PointMapRef, Projector, TargetStats, fill_targets,
};

use nalgebra::Vector3;
use velofcn_geom::Plane;
use velofcn_kitti::Calib;

use crate::augment::RigidTransform;
use crate::error::Result;

/// The ground truth of one frame, in the lidar frame.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct GroundTruth {
    /// Positive boxes (Car).
    pub cars: Vec<Box3>,
    /// Boxes whose points carry no loss (Van, Truck).
    pub ignored: Vec<Box3>,
    /// Where the labels are valid; points outside carry no loss. `None`: everywhere (the simulator labels every
    /// object).
    pub labelled: Option<LabelledView>,
}

/// The part of a KITTI scan that its labels cover: the left colour camera's horizontal field of view (about +-41
/// degrees of azimuth, where the point map spans +-45), less its DontCare boxes. A car outside it is unlabelled, not
/// background. Points above or below the image stay labelled: a car there is labelled, truncated.
#[derive(Debug, Clone, PartialEq)]
pub struct LabelledView {
    /// The frame's calibration (velodyne to image through P2).
    pub calib: Calib,
    /// The image size, pixels.
    pub image_size: (u32, u32),
    /// DontCare boxes `[left, top, right, bottom]`, pixels.
    pub dont_care: Vec<[f64; 4]>,
}

impl LabelledView {
    /// Whether a lidar-frame point lies in front of the camera, within the image's columns, and outside every
    /// DontCare box.
    pub fn covers(&self, p: &Vector3<f64>) -> bool {
        let Some([u, v]) = self.calib.project_to_image(p) else {
            return false;
        };
        let w = f64::from(self.image_size.0);
        let inside = |b: &[f64; 4]| u >= b[0] && u <= b[2] && v >= b[1] && v <= b[3];
        (0.0..w).contains(&u) && !self.dont_care.iter().any(inside)
    }
}

/// A raw training frame: the scan and its ground truth, before augmentation and projection.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct TrainFrame {
    /// Points `(x, y, z, intensity)` in the lidar frame.
    pub points: Vec<[f32; 4]>,
    /// Its boxes.
    pub truth: GroundTruth,
}

/// Background cells whose point (mapped back through `t`, to the frame the calibration describes) lies outside
/// `view` become [`CellLabel::Ignore`].
fn ignore_unlabelled(
    map: &[f32],
    labels: &mut [CellLabel],
    stats: &mut TargetStats,
    view: &LabelledView,
    t: &RigidTransform,
) {
    let n = labels.len();
    let at = |p: Plane, k: usize| f64::from(map[p.index() * n + k]);
    let back = t.rotation.transpose();
    for (k, label) in labels.iter_mut().enumerate() {
        if *label != CellLabel::Background {
            continue;
        }
        let p = Vector3::new(at(Plane::X, k), at(Plane::Y, k), at(Plane::Z, k));
        if !view.covers(&(back * (p - t.translation))) {
            *label = CellLabel::Ignore;
            stats.background -= 1;
            stats.ignored += 1;
        }
    }
}

/// Preallocated buffers of one sample at `rows x cols`; [`Sample::fill`] reuses them.
#[derive(Debug, Clone)]
pub struct Sample {
    rows: usize,
    cols: usize,
    /// The point map, [`PLANES`] planes; its first two planes `(d, z)` are the network input.
    pub map: Vec<f32>,
    /// Per-cell label.
    pub labels: Vec<CellLabel>,
    /// `24 x rows x cols` box targets (eq. 4), 0 outside vehicle cells.
    pub boxes: Vec<f32>,
    /// Per-cell index of the owning car box, `u32::MAX` for none.
    pub owner: Vec<u32>,
    /// Vehicle cells per car box, `n(p)` of the paper for the points of that box.
    pub cells_per_car: Vec<u32>,
    /// Per car box, whether the vehicle faces opposite to the canonical heading that its box target is encoded
    /// with ([`Box3::canonical_for_view`]): the front/rear head's target.
    pub flipped: Vec<bool>,
    /// Counts of the last fill.
    pub stats: TargetStats,
    points: Vec<[f32; 4]>,
    truth: GroundTruth,
}

impl Sample {
    /// Buffers for maps of `rows x cols`.
    pub fn new(rows: usize, cols: usize) -> Self {
        let n = rows * cols;
        Self {
            rows,
            cols,
            map: vec![0.0; PLANES * n],
            labels: vec![CellLabel::Empty; n],
            boxes: vec![0.0; ENCODING_LEN * n],
            owner: vec![u32::MAX; n],
            cells_per_car: Vec::new(),
            flipped: Vec::new(),
            stats: TargetStats::default(),
            points: Vec::new(),
            truth: GroundTruth::default(),
        }
    }

    /// Rows of the map.
    pub fn rows(&self) -> usize {
        self.rows
    }

    /// Columns of the map.
    pub fn cols(&self) -> usize {
        self.cols
    }

    /// The network input `[2, rows, cols]`: the `d` and `z` planes.
    pub fn input(&self) -> &[f32] {
        &self.map[..2 * self.rows * self.cols]
    }

    /// The point map as a view.
    pub fn view(&self) -> PointMapRef<'_> {
        // The map has exactly PLANES * rows * cols floats (set in `new`), so this cannot fail.
        PointMapRef::new(self.rows, self.cols, &self.map).unwrap_or_else(|_| unreachable!())
    }

    /// Transforms the frame by `t` (points and boxes, before projection), projects it, and fills the targets.
    pub fn fill(
        &mut self,
        projector: &Projector,
        frame: &TrainFrame,
        t: &RigidTransform,
    ) -> Result<TargetStats> {
        self.fill_with(projector, frame, t, |_| {})
    }

    /// [`Sample::fill`], with `edit` applied to the projected map before the targets are made (the ray drop).
    pub fn fill_with(
        &mut self,
        projector: &Projector,
        frame: &TrainFrame,
        t: &RigidTransform,
        edit: impl FnOnce(&mut [f32]),
    ) -> Result<TargetStats> {
        let (points, truth): (&[[f32; 4]], &GroundTruth) = if t.is_identity() {
            (&frame.points, &frame.truth)
        } else {
            t.apply_points(&frame.points, &mut self.points);
            self.truth.cars.clear();
            self.truth
                .cars
                .extend(frame.truth.cars.iter().map(|b| t.apply_box(b)));
            self.truth.ignored.clear();
            self.truth
                .ignored
                .extend(frame.truth.ignored.iter().map(|b| t.apply_box(b)));
            self.truth.labelled.clone_from(&frame.truth.labelled);
            (&self.points, &self.truth)
        };
        projector.project_into(points, &mut self.map)?;
        edit(&mut self.map);
        let view = PointMapRef::new(self.rows, self.cols, &self.map)?;
        self.stats = fill_targets(
            view,
            &truth.cars,
            &truth.ignored,
            &mut self.labels,
            &mut self.boxes,
            &mut self.owner,
        )?;
        if let Some(view) = &truth.labelled {
            ignore_unlabelled(&self.map, &mut self.labels, &mut self.stats, view, t);
        }
        self.flipped.clear();
        self.flipped.extend(truth.cars.iter().map(|b| {
            velofcn_geom::wrap_angle(b.canonical_for_view().yaw - b.yaw).abs()
                > std::f64::consts::FRAC_PI_2
        }));
        self.cells_per_car.clear();
        self.cells_per_car.resize(truth.cars.len(), 0);
        for &o in &self.owner {
            if let Some(c) = self.cells_per_car.get_mut(o as usize) {
                *c += 1;
            }
        }
        Ok(self.stats)
    }
}
