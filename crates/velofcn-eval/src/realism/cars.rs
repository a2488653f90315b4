//! The car statistics of labelled frames: the empty cells of the point map inside each car's box, and the scan's
//! points inside it, by distance.
//!
//! **Cells inside a car.** The 8 corners of the car's lidar-frame box are projected with the map's own angles
//! (eq. 1, without the clamping to the map): `col = (theta_max - azimuth) / delta_theta`, `row = (phi_max -
//! elevation) / delta_phi`. The car's cells are those whose centre `(row + 0.5, col + 0.5)` lies in the bounding
//! rectangle of the 8 projected corners, clipped to the map. A cell is **empty** when it has no point, or when its
//! point lies farther (horizontal range `d`) than the box's farthest corner plus [`THROUGH_MARGIN_M`]: the ray
//! went through where the car is (glass, a hole, or a corner of the rectangle that the car's silhouette does not
//! cover). A cell whose point is nearer than that (on the car, or an occluder in front) is not empty. The
//! rectangle overestimates the silhouette in the same way on real and simulated scans, so the fractions compare.
//! A car with a corner at or behind the sensor's lateral plane (`x <= 0`) gets no cells (its azimuths could wrap
//! at 180 degrees).
//!
//! **Points per car.** Every point of the raw scan (not only the front view) with [`Box3::contains`] at margin 0.
//!
//! The distance of a car is the horizontal range of its box's centre, binned by [`CAR_BIN_EDGES_M`].

use serde::{Deserialize, Serialize};
use velofcn_geom::{Box3, Plane, PointMapRef, Projector};

/// A cell's point this far (metres) beyond the box's farthest corner means the ray passed through the car.
pub const THROUGH_MARGIN_M: f64 = 0.2;

/// The upper edges of the distance bins, metres: 0-10, 10-20, 20-30, 30-40 and 40 m or more.
pub const CAR_BIN_EDGES_M: [f64; 5] = [10.0, 20.0, 30.0, 40.0, f64::INFINITY];

/// The bin names of [`CAR_BIN_EDGES_M`].
pub const CAR_BIN_NAMES: [&str; 5] = ["0-10 m", "10-20 m", "20-30 m", "30-40 m", "40+ m"];

/// One labelled car.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CarSample {
    /// The frame's id.
    pub frame: String,
    /// Horizontal range of the box's centre, metres.
    pub distance_m: f64,
    /// Points of the scan inside the box.
    pub points: usize,
    /// Map cells in the box's projected rectangle (0 when it is outside the map or behind the sensor).
    pub cells: usize,
    /// Of those, the empty ones (no point, or a point beyond the box).
    pub empty_cells: usize,
}

impl CarSample {
    /// `empty_cells / cells`, or `None` without cells.
    pub fn empty_fraction(&self) -> Option<f64> {
        (self.cells > 0).then(|| self.empty_cells as f64 / self.cells as f64)
    }

    /// The distance bin (an index into [`CAR_BIN_EDGES_M`]).
    pub fn bin(&self) -> usize {
        car_bin(self.distance_m)
    }
}

/// The distance bin of a range, an index into [`CAR_BIN_EDGES_M`] (a non-finite range goes to the last bin).
pub fn car_bin(distance_m: f64) -> usize {
    CAR_BIN_EDGES_M
        .iter()
        .position(|&e| distance_m < e)
        .unwrap_or(CAR_BIN_EDGES_M.len() - 1)
}

/// Points of `points` inside `b` (margin 0).
pub fn points_in_box(points: &[[f32; 4]], b: &Box3) -> usize {
    // A cheap sphere test first: most of a scan is far from any car.
    let r2 = (b.length * b.length + b.width * b.width + b.height * b.height) / 4.0;
    points
        .iter()
        .filter(|p| {
            let v = nalgebra::Vector3::new(f64::from(p[0]), f64::from(p[1]), f64::from(p[2]));
            (v - b.center).norm_squared() <= r2 && b.contains(&v, 0.0)
        })
        .count()
}

/// The map cells of a box: `(rows, cols)` as inclusive ranges of cell indices, or `None` when the box has a
/// corner at `x <= 0` or its rectangle holds no cell centre of the map.
pub fn box_cells(
    projector: &Projector,
    b: &Box3,
) -> Option<(
    std::ops::RangeInclusive<usize>,
    std::ops::RangeInclusive<usize>,
)> {
    let cfg = projector.config();
    let (theta_max, phi_max) = (
        cfg.azimuth_fov_deg[1].to_radians(),
        cfg.elevation_range_deg[1].to_radians(),
    );
    let (dt, dp) = (
        cfg.delta_theta_deg.to_radians(),
        cfg.delta_phi_deg.to_radians(),
    );
    let (mut r_lo, mut r_hi, mut c_lo, mut c_hi) = (
        f64::INFINITY,
        f64::NEG_INFINITY,
        f64::INFINITY,
        f64::NEG_INFINITY,
    );
    for p in b.corners() {
        let range = p.norm();
        if !(p.x > 0.0 && range.is_finite()) {
            return None;
        }
        let col = (theta_max - p.y.atan2(p.x)) / dt;
        let row = (phi_max - (p.z / range).asin()) / dp;
        (r_lo, r_hi) = (r_lo.min(row), r_hi.max(row));
        (c_lo, c_hi) = (c_lo.min(col), c_hi.max(col));
    }
    // Cell k's centre k + 0.5 lies in [lo, hi] for k in [ceil(lo - 0.5), floor(hi - 0.5)], clipped to the map.
    let span = |lo: f64, hi: f64, n: usize| {
        let a = (lo - 0.5).ceil().max(0.0);
        let b = (hi - 0.5).floor().min(n as f64 - 1.0);
        (a <= b).then_some(a as usize..=b as usize)
    };
    Some((
        span(r_lo, r_hi, projector.rows())?,
        span(c_lo, c_hi, projector.cols())?,
    ))
}

/// The car statistics of one box in one frame: `map` is the frame's point map from `projector`, `points` its
/// raw scan. A map of another size than the projector's gives the car no cells.
pub fn car_sample(
    frame: &str,
    projector: &Projector,
    map: &PointMapRef<'_>,
    points: &[[f32; 4]],
    b: &Box3,
) -> CarSample {
    let (mut cells, mut empty) = (0, 0);
    let same_size = map.rows() == projector.rows() && map.cols() == projector.cols();
    if let Some((rows, cols)) = box_cells(projector, b).filter(|_| same_size) {
        let far = b
            .bev_corners()
            .iter()
            .map(|q| q[0].hypot(q[1]))
            .fold(0.0, f64::max)
            + THROUGH_MARGIN_M;
        let (mask, d, n) = (map.plane(Plane::Mask), map.plane(Plane::D), map.cols());
        for r in rows {
            for c in cols.clone() {
                let k = r * n + c;
                cells += 1;
                if mask[k] == 0.0 || f64::from(d[k]) > far {
                    empty += 1;
                }
            }
        }
    }
    CarSample {
        frame: frame.to_string(),
        distance_m: b.center.x.hypot(b.center.y),
        points: points_in_box(points, b),
        cells,
        empty_cells: empty,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Vector3;
    use velofcn_geom::{PointMap, ProjectorConfig};

    fn projector() -> Projector {
        Projector::new(ProjectorConfig::default()).unwrap()
    }

    /// A 2 x 2 x 2 m box 20 m ahead, from the ground (z = -2) to the sensor's height (z = 0).
    fn cube() -> Box3 {
        Box3::new(Vector3::new(20.0, 0.0, -1.0), 2.0, 2.0, 2.0, 0.0)
    }

    #[test]
    fn box_cells_cover_the_projected_corners() {
        // By hand: azimuths +-atan(1/19) = +-3.013 deg give columns 238.86..273.14, so cell centres 239..=272;
        // elevations 0 and -asin(2/19.13) = -6.00 deg give rows 5.18..19.30, so 5..=18. 14 x 34 = 476 cells.
        let (rows, cols) = box_cells(&projector(), &cube()).unwrap();
        assert_eq!((rows, cols), (5..=18, 239..=272));
        // Behind the sensor, or beside it with a corner at x <= 0: no cells.
        let mut behind = cube();
        behind.center.x = -20.0;
        assert_eq!(box_cells(&projector(), &behind), None);
        behind.center.x = 0.5;
        assert_eq!(box_cells(&projector(), &behind), None);
        // Far to the side (azimuth 60 deg, outside the map's 45): nothing in the map.
        let side = Box3::new(Vector3::new(10.0, 17.3, -1.0), 2.0, 2.0, 2.0, 0.0);
        assert_eq!(box_cells(&projector(), &side), None);
    }

    /// Fills every cell of `cols` in rows 0..64 with a point at horizontal range `d`.
    fn map_with(cols: std::ops::Range<usize>, d: f32) -> PointMap {
        let mut m = PointMap::zeros(64, 512);
        let n = 64 * 512;
        for r in 0..64 {
            for c in cols.clone() {
                m.data[Plane::D.index() * n + r * 512 + c] = d;
                m.data[Plane::Mask.index() * n + r * 512 + c] = 1.0;
            }
        }
        m
    }

    #[test]
    fn empty_cells_are_holes_or_rays_through_the_box() {
        let p = projector();
        let b = cube();
        let sample = |m: &PointMap| car_sample("f", &p, &m.view(), &[], &b);
        // No points: every cell is empty.
        let s = sample(&PointMap::zeros(64, 512));
        assert_eq!((s.cells, s.empty_cells, s.points), (476, 476, 0));
        assert_eq!(s.empty_fraction(), Some(1.0));
        // Every cell returns from the car's front face (19 m): none empty.
        assert_eq!(sample(&map_with(0..512, 19.0)).empty_fraction(), Some(0.0));
        // From 21.1 m: within the margin of the farthest corner (hypot(21, 1) = 21.02 m), not empty.
        assert_eq!(sample(&map_with(0..512, 21.1)).empty_cells, 0);
        // From a wall at 40 m: every ray went through, all empty.
        assert_eq!(sample(&map_with(0..512, 40.0)).empty_fraction(), Some(1.0));
        // The car's left half (columns 239..256, 17 of 34) returns: half empty.
        let s = sample(&map_with(239..256, 19.0));
        assert_eq!((s.cells, s.empty_cells), (476, 238));
        assert!((s.distance_m - 20.0).abs() < 1e-12);
        assert_eq!(s.bin(), 2);
    }

    #[test]
    fn points_inside_a_rotated_box_are_counted() {
        // A car 4 x 2 x 1.5 m at (10, 5), turned 90 degrees: it extends 1 m in x and 2 m in y.
        let b = Box3::new(
            Vector3::new(10.0, 5.0, -1.0),
            4.0,
            2.0,
            1.5,
            std::f64::consts::FRAC_PI_2,
        );
        let pts = [
            [10.0, 5.0, -1.0, 0.0], // centre
            [10.9, 6.9, -0.3, 0.0], // near a corner, inside
            [11.5, 5.0, -1.0, 0.0], // 1.5 m ahead: outside (half-width 1)
            [10.0, 6.9, -0.2, 0.0], // 0.05 m above the roof: outside
            [10.0, 3.1, -1.7, 0.0], // near the bottom, inside
            [f32::NAN, 5.0, -1.0, 0.0],
        ];
        assert_eq!(points_in_box(&pts, &b), 3);
    }

    #[test]
    fn distance_bins() {
        assert_eq!(car_bin(0.0), 0);
        assert_eq!(car_bin(9.99), 0);
        assert_eq!(car_bin(10.0), 1);
        assert_eq!(car_bin(39.0), 3);
        assert_eq!(car_bin(75.0), 4);
        assert_eq!(car_bin(f64::NAN), 4);
        assert_eq!(CAR_BIN_NAMES.len(), CAR_BIN_EDGES_M.len());
    }
}
