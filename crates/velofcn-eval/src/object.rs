//! The objects the evaluator compares: ground truth and detections, with the fields the KITTI devkit reads.

use nalgebra::Vector3;
use velofcn_geom::Box3;

/// The object classes the Car evaluation tells apart.
///
/// The devkit compares class names case-insensitively; only these four matter for Car.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Kind {
    /// The evaluated class.
    Car,
    /// Car's neighbouring class: a ground-truth Van is neither a hit nor a miss.
    Van,
    /// An area whose detections are neither true nor false positives (image space).
    DontCare,
    /// Any other class (Truck, Pedestrian, ...): ignored as ground truth, not a Car detection.
    Other,
}

impl Kind {
    /// The kind of a KITTI type name, compared case-insensitively as the devkit does (`strcasecmp`).
    pub fn from_name(name: &str) -> Self {
        if name.eq_ignore_ascii_case("car") {
            Kind::Car
        } else if name.eq_ignore_ascii_case("van") {
            Kind::Van
        } else if name.eq_ignore_ascii_case("dontcare") {
            Kind::DontCare
        } else {
            Kind::Other
        }
    }
}

/// One label line as the devkit reads it (KITTI `label_2` columns), ground truth or detection.
///
/// Camera frame of the rectified left camera: x right, y down, z forward; `location` is the bottom centre of the
/// box. For a detection, `truncated` and `occluded` are unused and `score` is the 16th column; for ground truth
/// `score` is unused.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Object {
    /// Class.
    pub kind: Kind,
    /// Truncation, 0..1.
    pub truncated: f64,
    /// Occlusion level, 0 (visible) .. 3 (unknown).
    pub occluded: i32,
    /// Observation angle, radians; -10 marks "no orientation" (then AOS is not computed).
    pub alpha: f64,
    /// 2D box in the image: left, top, right, bottom, pixels.
    pub bbox: [f64; 4],
    /// Height, width, length, metres.
    pub dimensions: [f64; 3],
    /// Bottom centre in the camera frame, metres.
    pub location: [f64; 3],
    /// Rotation about the camera's y axis, radians.
    pub rotation_y: f64,
    /// Detection confidence (higher is more confident).
    pub score: f64,
}

impl Object {
    /// Height of the 2D box in pixels (bottom minus top).
    pub fn bbox_height(&self) -> f64 {
        self.bbox[3] - self.bbox[1]
    }

    /// The box in a right-handed z-up frame built from the camera frame alone: `(x, y, z) = (cam x, cam z,
    /// -cam y)`, yaw `= -rotation_y`.
    ///
    /// This is the devkit's own geometry: its ground-plane polygon is `(t1, t3)` plus the corners
    /// `(+-l/2, +-w/2)` turned by `[[cos ry, sin ry], [-sin ry, cos ry]]`, and its 3D overlap spans camera y in
    /// `[t2 - h, t2]`. This mapping is a rotation of the camera frame, so it keeps every area and volume; no
    /// calibration is involved, exactly as in the devkit.
    pub fn devkit_box(&self) -> Box3 {
        let [h, w, l] = self.dimensions;
        let [x, y, z] = self.location;
        Box3::new(Vector3::new(x, z, -y + h / 2.0), l, w, h, -self.rotation_y)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn kind_names_are_case_insensitive() {
        assert_eq!(Kind::from_name("Car"), Kind::Car);
        assert_eq!(Kind::from_name("car"), Kind::Car);
        assert_eq!(Kind::from_name("VAN"), Kind::Van);
        assert_eq!(Kind::from_name("DontCare"), Kind::DontCare);
        assert_eq!(Kind::from_name("Truck"), Kind::Other);
    }

    #[test]
    fn devkit_box_corners_match_the_devkit_polygon() {
        let o = Object {
            kind: Kind::Car,
            truncated: 0.0,
            occluded: 0,
            alpha: 0.0,
            bbox: [0.0; 4],
            dimensions: [1.5, 1.8, 4.2],
            location: [2.0, 1.6, 15.0],
            rotation_y: 0.7,
            score: 0.0,
        };
        let b = o.devkit_box();
        let (s, c) = o.rotation_y.sin_cos();
        // The devkit's corners: (t1, t3) + [[c, s], [-s, c]] (+-l/2, +-w/2).
        let mut devkit: Vec<[f64; 2]> = [(1.0, 1.0), (1.0, -1.0), (-1.0, -1.0), (-1.0, 1.0)]
            .iter()
            .map(|&(a, bb)| {
                let (u, v) = (a * 2.1, bb * 0.9);
                [2.0 + c * u + s * v, 15.0 - s * u + c * v]
            })
            .collect();
        let mut ours: Vec<[f64; 2]> = b.bev_corners().to_vec();
        let key = |p: &[f64; 2]| {
            (p[0] * 1e6).round() as i64 * 1_000_000_000 + (p[1] * 1e6).round() as i64
        };
        devkit.sort_by_key(key);
        ours.sort_by_key(key);
        for (a, bb) in devkit.iter().zip(&ours) {
            assert!(
                (a[0] - bb[0]).abs() < 1e-12 && (a[1] - bb[1]).abs() < 1e-12,
                "{a:?} {bb:?}"
            );
        }
        // Vertical extent: camera y in [t2 - h, t2] maps to z in [-t2, -t2 + h].
        assert!((b.center.z - b.height / 2.0 + 1.6).abs() < 1e-12);
    }
}
