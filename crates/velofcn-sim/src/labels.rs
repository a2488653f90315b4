//! KITTI `label_2` lines from the ground truth and the scan's ray counts, the way KITTI's annotators fill them:
//! only objects in the left camera's image, truncation from the part of the box outside the image, occlusion from
//! the part of the object the sensor saw, DontCare for tiny or far ones.

use crate::config::LabelConfig;
use crate::raycast::RayStats;
use crate::scene::SimObject;
use velofcn_kitti::{Calib, Label, NEAR_PLANE_M, ObjectType};

/// Occlusion level 0 needs at least this fraction of the object's rays to see it first.
pub const FULLY_VISIBLE: f64 = 0.75;
/// Occlusion level 1 needs at least this fraction; below it the object is largely occluded (level 2).
pub const PARTLY_VISIBLE: f64 = 0.3;

/// Occlusion level from the ray counts: 0 fully visible, 1 partly, 2 largely occluded; `None` when no ray of the
/// object reached it first (hidden, so not labelled). An object no ray reaches at all (too small or far for the
/// lasers) counts as visible: the image would still show it.
pub fn occlusion_level(stats: &RayStats) -> Option<u8> {
    if stats.potential == 0 {
        return Some(0);
    }
    let f = stats.visible as f64 / stats.potential as f64;
    if stats.visible == 0 {
        None
    } else if f >= FULLY_VISIBLE {
        Some(0)
    } else if f >= PARTLY_VISIBLE {
        Some(1)
    } else {
        Some(2)
    }
}

/// Fraction of the box's image extent that lies outside the image: `1 - area(clipped) / area(unclipped)` of the
/// 2D box of the corners in front of the near plane; a box with corners behind the camera counts at least the
/// fraction of such corners.
pub fn truncation(calib: &Calib, obj: &SimObject, clipped: &[f64; 4]) -> f64 {
    let corners = obj.bbox.corners();
    let (mut lo, mut hi) = ([f64::INFINITY; 2], [f64::NEG_INFINITY; 2]);
    let mut behind = 0;
    for c in &corners {
        if calib.velo_to_cam(c).z < NEAR_PLANE_M {
            behind += 1;
            continue;
        }
        if let Some(uv) = calib.project_to_image(c) {
            for k in 0..2 {
                lo[k] = lo[k].min(uv[k]);
                hi[k] = hi[k].max(uv[k]);
            }
        }
    }
    let area = |b: [f64; 4]| ((b[2] - b[0]).max(0.0)) * ((b[3] - b[1]).max(0.0));
    let full = area([lo[0], lo[1], hi[0], hi[1]]);
    let by_area = if full.is_finite() && full > 0.0 {
        1.0 - area(*clipped) / full
    } else {
        1.0
    };
    by_area.max(behind as f64 / 8.0).clamp(0.0, 1.0)
}

/// Appends the labels of the objects that the camera sees to `out`; `labelled[i]` receives the index in `out`
/// of object `i`'s line (`None` when it has none, or only a DontCare line).
pub fn make_labels(
    objects: &[SimObject],
    stats: &[RayStats],
    calib: &Calib,
    cfg: &LabelConfig,
    out: &mut Vec<Label>,
    labelled: &mut Vec<Option<usize>>,
) {
    labelled.clear();
    labelled.resize(objects.len(), None);
    for (i, obj) in objects.iter().enumerate() {
        let Some(bbox) = calib.project_box_to_image(&obj.bbox, cfg.image_size) else {
            continue;
        };
        let stat = stats.get(i).copied().unwrap_or_default();
        let Some(occluded) = occlusion_level(&stat) else {
            continue;
        };
        let truncated = truncation(calib, obj, &bbox);
        if truncated > 0.9 {
            continue;
        }
        let dist = obj.bbox.center.xy().norm();
        if bbox[3] - bbox[1] < cfg.dontcare_below_px || dist > cfg.dontcare_beyond_m {
            out.push(Label {
                kind: ObjectType::DontCare,
                truncated: -1.0,
                occluded: Label::OCCLUDED_UNSET,
                alpha: -10.0,
                bbox,
                dimensions: [-1.0; 3],
                location: [-1000.0; 3],
                rotation_y: -10.0,
                score: None,
            });
            continue;
        }
        let (location, dimensions, rotation_y, alpha) = calib.box_to_label_fields(&obj.bbox);
        labelled[i] = Some(out.len());
        out.push(Label {
            kind: obj.kind,
            truncated: (truncated * 100.0).round() / 100.0,
            occluded,
            alpha,
            bbox,
            dimensions,
            location,
            rotation_y,
            score: None,
        });
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Vector3;
    use velofcn_geom::Box3;

    fn obj(x: f64, y: f64) -> SimObject {
        SimObject {
            kind: ObjectType::Car,
            bbox: Box3::new(Vector3::new(x, y, -0.95), 3.9, 1.6, 1.5, 0.2),
            track_id: 1,
            velocity: Vector3::zeros(),
        }
    }

    #[test]
    fn occlusion_levels_follow_the_visible_fraction() {
        let s = |p, v| RayStats {
            potential: p,
            visible: v,
            points: v,
        };
        assert_eq!(occlusion_level(&s(100, 90)), Some(0));
        assert_eq!(occlusion_level(&s(100, 50)), Some(1));
        assert_eq!(occlusion_level(&s(100, 10)), Some(2));
        assert_eq!(occlusion_level(&s(100, 0)), None);
        assert_eq!(occlusion_level(&s(0, 0)), Some(0));
    }

    #[test]
    fn only_objects_in_the_image_get_labels_and_edge_ones_are_truncated() {
        let calib = Calib::kitti_like();
        let objects = [
            obj(15.0, 0.0),
            obj(-15.0, 0.0),
            obj(8.0, 7.5),
            obj(15.0, 40.0),
        ];
        let stats = [RayStats {
            potential: 100,
            visible: 100,
            points: 90,
        }; 4];
        let (mut out, mut idx) = (Vec::new(), Vec::new());
        make_labels(
            &objects,
            &stats,
            &calib,
            &LabelConfig::default(),
            &mut out,
            &mut idx,
        );
        assert_eq!(idx[0], Some(0));
        assert_eq!(idx[1], None, "behind the camera");
        assert_eq!(idx[3], None, "beside the camera");
        let ahead = &out[0];
        assert_eq!((ahead.kind, ahead.occluded), (ObjectType::Car, 0));
        assert!(ahead.truncated < 0.01);
        // The car back to the left edge of the image leaves part of its box outside.
        let edge = &out[idx[2].expect("edge car labelled")];
        assert!(edge.truncated > 0.05 && edge.bbox[0] == 0.0, "{edge:?}");
        // Round trip of the 3D box through the label fields.
        let back = calib.label_to_box(ahead);
        assert!((back.center - objects[0].bbox.center).norm() < 1e-9);
    }
}
