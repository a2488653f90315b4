//! Detections as KITTI result lines (16 columns, readable by the official devkit).

use crate::{Detection, DetectionClass};
use velofcn_kitti::{Calib, Label, ObjectType};

fn kind(c: DetectionClass) -> ObjectType {
    match c {
        DetectionClass::Vehicle => ObjectType::Car,
    }
}

/// The KITTI label of a detection: the box through `calib` into the camera frame (bottom-centre location,
/// `[h, w, l]`, `rotation_y`, `alpha`), its 2D box in the image through `P2` clipped to `image_size`, and the NMS
/// score in the 16th column. `truncated` and `occluded` are unknown for detections (-1 and unset, as in KITTI
/// result files). A detection that does not reach the image gets the 2D box `[0, 0, 0, 0]` (the devkit then
/// ignores it as too small); [`detections_to_kitti_labels`] leaves such detections out.
pub fn detection_to_kitti_label(det: &Detection, calib: &Calib, image_size: (u32, u32)) -> Label {
    let (location, dimensions, rotation_y, alpha) = calib.box_to_label_fields(&det.bbox);
    Label {
        kind: kind(det.class),
        truncated: -1.0,
        occluded: Label::OCCLUDED_UNSET,
        alpha,
        bbox: calib
            .project_box_to_image(&det.bbox, image_size)
            .unwrap_or([0.0; 4]),
        dimensions,
        location,
        rotation_y,
        score: Some(det.score as f64),
    }
}

/// The labels of the detections that reach the image, appended to `out` (a frame's result file).
pub fn detections_to_kitti_labels(
    dets: &[Detection],
    calib: &Calib,
    image_size: (u32, u32),
    out: &mut Vec<Label>,
) {
    for d in dets {
        if calib.project_box_to_image(&d.bbox, image_size).is_some() {
            out.push(detection_to_kitti_label(d, calib, image_size));
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Vector3;
    use std::path::Path;
    use velofcn_geom::{Box3, wrap_angle};
    use velofcn_kitti::{KITTI_IMAGE_SIZE, parse_label_line};

    fn det(b: Box3) -> Detection {
        Detection {
            bbox: b,
            score: 37.0,
            count: 37,
            objectness: 0.9,
            num_points: 30,
            class: DetectionClass::Vehicle,
        }
    }

    #[test]
    fn a_detection_round_trips_through_a_result_line() {
        let calib = Calib::kitti_like();
        let b = Box3::new(Vector3::new(20.0, -3.0, -0.9), 4.1, 1.7, 1.5, 0.4);
        let label = detection_to_kitti_label(&det(b), &calib, KITTI_IMAGE_SIZE);
        assert_eq!(label.kind, ObjectType::Car);
        assert_eq!(label.score, Some(37.0));
        let line = label.to_line();
        assert_eq!(line.split_whitespace().count(), 16, "{line}");
        let back = parse_label_line(&line, Path::new("results/000000.txt"), 1).unwrap();
        let bb = calib.label_to_box(&back);
        // The line keeps two decimals.
        assert!((bb.center - b.center).norm() < 0.02, "{bb:?}");
        assert!((bb.length - b.length).abs() < 0.01 && (bb.height - b.height).abs() < 0.01);
        assert!(wrap_angle(bb.yaw - b.yaw).abs() < 0.01);
        let [l, t, r, bt] = back.bbox;
        assert!(l < r && t < bt && r <= 1241.0 && bt <= 374.0);
    }

    #[test]
    fn detections_behind_the_camera_are_left_out() {
        let calib = Calib::kitti_like();
        let front = Box3::new(Vector3::new(15.0, 0.0, -0.9), 4.0, 1.8, 1.5, 0.0);
        let behind = Box3::new(Vector3::new(-15.0, 0.0, -0.9), 4.0, 1.8, 1.5, 0.0);
        let mut out = Vec::new();
        detections_to_kitti_labels(
            &[det(front), det(behind)],
            &calib,
            KITTI_IMAGE_SIZE,
            &mut out,
        );
        assert_eq!(out.len(), 1);
        assert!(out[0].location[2] > 10.0);
        let l = detection_to_kitti_label(&det(behind), &calib, KITTI_IMAGE_SIZE);
        assert_eq!(l.bbox, [0.0; 4]);
    }
}
