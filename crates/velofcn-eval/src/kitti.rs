//! Conversions between velofcn-kitti's labels and the evaluator's objects, and result lines for lidar boxes.

use crate::{Kind, Object};
use velofcn_geom::Box3;
use velofcn_kitti::{Calib, Label, ObjectType};

impl From<&Label> for Object {
    /// The devkit's view of a label: `occluded = -1` stays -1, a missing score is 0.
    fn from(l: &Label) -> Self {
        Object {
            kind: Kind::from_name(l.kind.as_str()),
            truncated: l.truncated,
            occluded: if l.occluded == Label::OCCLUDED_UNSET {
                -1
            } else {
                i32::from(l.occluded)
            },
            alpha: l.alpha,
            bbox: l.bbox,
            dimensions: l.dimensions,
            location: l.location,
            rotation_y: l.rotation_y,
            score: l.score.unwrap_or(0.0),
        }
    }
}

/// The 16-column devkit result line of a lidar-frame Car box: camera-frame location, dimensions, rotation_y
/// and alpha from `calib` ([`Calib::box_to_label_fields`]), the 2D box from the projected 3D box clipped to the
/// image ([`Calib::project_box_to_image`]), truncation and occlusion -1 (the devkit ignores them).
///
/// `None` when the box does not reach the image (behind the camera or outside): KITTI labels only what the left
/// camera sees, so such a box could only ever be a false positive nobody can check.
pub fn result_label(calib: &Calib, b: &Box3, score: f64, image_size: (u32, u32)) -> Option<Label> {
    let bbox = calib.project_box_to_image(b, image_size)?;
    let (location, dimensions, rotation_y, alpha) = calib.box_to_label_fields(b);
    Some(Label {
        kind: ObjectType::Car,
        truncated: -1.0,
        occluded: Label::OCCLUDED_UNSET,
        alpha,
        bbox,
        dimensions,
        location,
        rotation_y,
        score: Some(score),
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::{Criterion, Metric, overlap};
    use std::path::Path;
    use velofcn_kitti::{KITTI_IMAGE_SIZE, parse_label_line};

    #[test]
    fn a_label_through_its_lidar_box_and_back_matches_itself() {
        let calib = Calib::kitti_like();
        let line =
            "Car 0.00 0 1.74 741.18 168.83 792.25 208.43 1.70 1.63 4.08 7.24 1.55 33.20 1.95";
        let gt = parse_label_line(line, Path::new("label_2/000008.txt"), 1).unwrap();
        let b = calib.label_to_box(&gt);
        let det = result_label(&calib, &b, 0.8, KITTI_IMAGE_SIZE).unwrap();
        let (g, d) = (Object::from(&gt), Object::from(&det));
        assert_eq!((g.occluded, d.occluded, d.score), (0, -1, 0.8));
        for m in [Metric::Bev, Metric::Box3d] {
            let iou = overlap(&d, &g, m, Criterion::Union);
            assert!(iou > 0.999, "{m:?} {iou}");
        }
        // The 2D box comes from the projected 3D box, close to the labelled one.
        assert!(overlap(&d, &g, Metric::Image, Criterion::Union) > 0.7);
        // Its line has 16 columns and the devkit's reader gets the same numbers back (to the printed decimals).
        let back = crate::parse_object_line(&det.to_line(), Path::new("r.txt"), 1).unwrap();
        assert_eq!(back.kind, Kind::Car);
        assert!((back.location[2] - d.location[2]).abs() < 0.006);
        // A box behind the sensor has no result line.
        let mut behind = b;
        behind.center.x = -b.center.x;
        assert!(result_label(&calib, &behind, 0.5, KITTI_IMAGE_SIZE).is_none());
    }
}
