//! The devkit's three overlap measures: image boxes, bird's-eye view and 3D.

use crate::Object;
use serde::{Deserialize, Serialize};
use velofcn_geom::{bev_intersection_area, bev_iou, iou_3d};

/// Which overlap a metric uses (the devkit's `METRIC`: IMAGE, GROUND, BOX3D).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Metric {
    /// 2D box IoU in the image (the devkit's `imageBoxOverlap`).
    Image,
    /// Rotated-rectangle IoU on the ground plane (camera x-z; `groundBoxOverlap`).
    Bev,
    /// 3D IoU of boxes rotated about the vertical (`box3DOverlap`).
    #[serde(rename = "3d")]
    Box3d,
}

impl Metric {
    /// All three, in the devkit's order.
    pub const ALL: [Metric; 3] = [Metric::Image, Metric::Bev, Metric::Box3d];

    /// Short name used in file names and tables.
    pub fn name(self) -> &'static str {
        match self {
            Metric::Image => "image",
            Metric::Bev => "bev",
            Metric::Box3d => "3d",
        }
    }
}

/// What the overlap is divided by (the devkit's `criterion`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Criterion {
    /// Intersection over union (`-1`): detection against ground truth.
    Union,
    /// Intersection over the detection's own area or volume (`0`): detection against a DontCare area.
    Detection,
}

/// The overlap of detection `d` and ground truth `g` under `metric` and `criterion`, as the devkit computes it.
///
/// Image: axis-aligned boxes, 0 when the intersection has no positive width or height. BEV and 3D use the
/// devkit's box geometry ([`Object::devkit_box`]) with exact polygon clipping (`velofcn_geom`); the 3D vertical
/// overlap is `max(0, min(t2d, t2g) - max(t2d - hd, t2g - hg))` over volumes `h * w * l`, exactly as in the
/// devkit, so a DontCare line (dimensions -1, location -1000) swallows no real detection in BEV and 3D.
pub fn overlap(d: &Object, g: &Object, metric: Metric, criterion: Criterion) -> f64 {
    match metric {
        Metric::Image => image_overlap(&d.bbox, &g.bbox, criterion),
        Metric::Bev => {
            let (db, gb) = (d.devkit_box(), g.devkit_box());
            match criterion {
                Criterion::Union => bev_iou(&db, &gb),
                Criterion::Detection => bev_intersection_area(&db, &gb) / (db.length * db.width),
            }
        }
        Metric::Box3d => {
            let (db, gb) = (d.devkit_box(), g.devkit_box());
            match criterion {
                Criterion::Union => iou_3d(&db, &gb),
                Criterion::Detection => {
                    let ymax = d.location[1].min(g.location[1]);
                    let ymin =
                        (d.location[1] - d.dimensions[0]).max(g.location[1] - g.dimensions[0]);
                    let inter = bev_intersection_area(&db, &gb) * (ymax - ymin).max(0.0);
                    inter / (d.dimensions[0] * d.dimensions[1] * d.dimensions[2])
                }
            }
        }
    }
}

/// The devkit's `imageBoxOverlap` on `[left, top, right, bottom]` boxes.
pub fn image_overlap(a: &[f64; 4], b: &[f64; 4], criterion: Criterion) -> f64 {
    let w = a[2].min(b[2]) - a[0].max(b[0]);
    let h = a[3].min(b[3]) - a[1].max(b[1]);
    if w <= 0.0 || h <= 0.0 {
        return 0.0;
    }
    let inter = w * h;
    let area_a = (a[2] - a[0]) * (a[3] - a[1]);
    let area_b = (b[2] - b[0]) * (b[3] - b[1]);
    match criterion {
        Criterion::Union => inter / (area_a + area_b - inter),
        Criterion::Detection => inter / area_a,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::Kind;

    fn obj(bbox: [f64; 4], loc: [f64; 3], dims: [f64; 3], ry: f64) -> Object {
        Object {
            kind: Kind::Car,
            truncated: 0.0,
            occluded: 0,
            alpha: 0.0,
            bbox,
            dimensions: dims,
            location: loc,
            rotation_y: ry,
            score: 1.0,
        }
    }

    #[test]
    fn image_overlap_by_hand() {
        let a = [0.0, 0.0, 10.0, 10.0];
        let b = [5.0, 0.0, 15.0, 10.0];
        assert!((image_overlap(&a, &b, Criterion::Union) - 50.0 / 150.0).abs() < 1e-15);
        assert!((image_overlap(&a, &b, Criterion::Detection) - 0.5).abs() < 1e-15);
        assert_eq!(
            image_overlap(&a, &[10.0, 0.0, 20.0, 10.0], Criterion::Union),
            0.0
        );
    }

    #[test]
    fn bev_and_3d_overlap_by_hand() {
        let dims = [1.5, 2.0, 4.0];
        let g = obj([0.0; 4], [0.0, 1.5, 20.0], dims, 0.0);
        // Shifted by 2 m along camera x, across the 4 m length (ry = 0 puts length along camera x).
        let d = obj([0.0; 4], [2.0, 1.5, 20.0], dims, 0.0);
        assert!((overlap(&d, &g, Metric::Bev, Criterion::Union) - 1.0 / 3.0).abs() < 1e-12);
        assert!((overlap(&d, &g, Metric::Bev, Criterion::Detection) - 0.5).abs() < 1e-12);
        // Lifted by half its height: 3D IoU = (1/2 * 1/2) / (2 - 1/4).
        let d3 = obj([0.0; 4], [2.0, 0.75, 20.0], dims, 0.0);
        assert!((overlap(&d3, &g, Metric::Box3d, Criterion::Union) - 0.25 / 1.75).abs() < 1e-12);
        assert!((overlap(&d3, &g, Metric::Box3d, Criterion::Detection) - 0.25).abs() < 1e-12);
        // ry = pi/2 turns the length onto camera z: the 2 m shift is now across the 2 m width.
        let dr = obj(
            [0.0; 4],
            [2.0, 1.5, 20.0],
            dims,
            std::f64::consts::FRAC_PI_2,
        );
        let gr = obj(
            [0.0; 4],
            [0.0, 1.5, 20.0],
            dims,
            std::f64::consts::FRAC_PI_2,
        );
        assert!(overlap(&dr, &gr, Metric::Bev, Criterion::Union) < 1e-12);
    }

    #[test]
    fn dontcare_line_overlaps_nothing_in_world_space() {
        let d = obj(
            [0.0, 0.0, 10.0, 10.0],
            [0.0, 1.5, 20.0],
            [1.5, 1.8, 4.0],
            0.0,
        );
        let dc = obj([0.0, 0.0, 10.0, 10.0], [-1000.0; 3], [-1.0; 3], -10.0);
        assert_eq!(overlap(&d, &dc, Metric::Image, Criterion::Detection), 1.0);
        assert_eq!(overlap(&d, &dc, Metric::Bev, Criterion::Detection), 0.0);
        assert_eq!(overlap(&d, &dc, Metric::Box3d, Criterion::Detection), 0.0);
    }
}
