//! The stage's output types.

use nalgebra::Vector3;
use velofcn_geom::Box3;

/// The class of a detection. The paper's network has one foreground class: vehicles (trained on KITTI `Car`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default)]
pub enum DetectionClass {
    /// A vehicle (KITTI `Car`).
    #[default]
    Vehicle,
}

/// One box picked by the NMS.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Detection {
    /// The box in the sensor (lidar) frame: geometric centre, length/width/height in metres, yaw about +z in
    /// radians (the heading of the length axis from +x, in (-pi, pi]).
    pub bbox: Box3,
    /// The confidence that ranks detections: the paper's count unless `[detect.rank]` says otherwise (see
    /// [`crate::RankConfig`]).
    pub score: f32,
    /// The paper's NMS score: the number of candidates within delta of the picked one (itself included).
    pub count: u32,
    /// The vehicle probability of the picked candidate's cell.
    pub objectness: f32,
    /// Candidate points inside the box that this pick removed, the picked one included (its support).
    pub num_points: u32,
    /// Probability that the vehicle faces along `bbox.yaw` (not the opposite way): the front/rear head's vote,
    /// averaged over the support. 0.5 when the box map has no front/rear planes; `bbox.yaw` is then the heading
    /// of the network's corners, known up to a half-turn.
    pub heading_confidence: f32,
    /// Probability, in [0, 1], that the box is a true car (BEV IoU with a ground-truth car's box at least the
    /// table's `bev_iou`, 0.7): `score` mapped through the `[detect.confidence]` table ([`crate::ConfidenceConfig`],
    /// fitted on simulated tuning frames). Without a table, uncalibrated: `objectness`.
    pub confidence: f32,
    /// The class.
    pub class: DetectionClass,
}

/// A bounding-box candidate (paper, Fig. 1c): one positive cell and its decoded corners.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Candidate {
    /// Row-major index of the cell in the map.
    pub cell: u32,
    /// The cell's exact 3D point.
    pub point: Vector3<f64>,
    /// Vehicle probability of the cell.
    pub objectness: f32,
    /// Probability, from the front/rear head, that the vehicle faces opposite to the canonical heading of this
    /// cell's box ([`velofcn_geom::Box3::canonical_for_view`]); 0.5 without that head.
    pub flip: f32,
    /// The 8 decoded corners `b_p` (eq. 4 inverted), x, y, z per corner in `velofcn_geom::CORNER_ORDER`.
    pub corners: [f64; 24],
    /// The NMS score (neighbours within delta), filled by the NMS.
    pub score: u32,
}

impl Candidate {
    /// The corners as points.
    pub fn corner_points(&self) -> [Vector3<f64>; 8] {
        std::array::from_fn(|i| {
            Vector3::new(
                self.corners[3 * i],
                self.corners[3 * i + 1],
                self.corners[3 * i + 2],
            )
        })
    }

    /// The oriented box fitted to the corners ([`Box3::from_corners`]: mean centre, 8-edge heading vote, mean
    /// edge lengths).
    pub fn bbox(&self) -> Box3 {
        Box3::from_corners(&self.corner_points())
    }
}

/// What happened to the cells of one frame.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct DetectStats {
    /// Cells in the map.
    pub cells: usize,
    /// Cells holding a point (mask set).
    pub valid: usize,
    /// Valid cells with a NaN or infinite point, probability or box value (skipped).
    pub non_finite: usize,
    /// Candidates whose decoded corners exceed `max_coordinate` (skipped).
    pub out_of_range: usize,
    /// Candidates whose fitted box is thinner than `min_extent` (skipped).
    pub degenerate: usize,
    /// Candidates kept (positive, finite, in range).
    pub candidates: usize,
    /// Candidates with a score below `min_score` that no pick removed (the paper's outliers).
    pub outliers: usize,
    /// Detections output.
    pub detections: usize,
    /// Detections whose box the point fit changed (`fit.enabled` and enough points).
    pub fitted: usize,
    /// Detections dropped by the size gate (`size_gate.enabled`) or whose points span too little of their fitted
    /// box (`fit.min_span`); not in `detections`.
    pub implausible: usize,
    /// Detections whose box overlaps a higher-scored one (`rank.max_bev_iou`): dropped (not in `detections`), or
    /// kept with a lowered score when `rank.overlap_factor` is set.
    pub overlapping: usize,
    /// Detections dropped because their calibrated confidence is below `min_confidence`; not in `detections`.
    pub unconfident: usize,
}
