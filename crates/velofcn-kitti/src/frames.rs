//! Conversions between the lidar frame (velofcn's [`Box3`]) and KITTI's camera-frame labels, and the projection of
//! 3D boxes into the left colour image.

use crate::calib::Calib;
use crate::label::Label;
use nalgebra::{Matrix3, Vector3, Vector4};
use velofcn_geom::{Box3, wrap_angle};

/// Nearest rectified-camera depth (metres) at which box corners are still projected; box edges crossing it are
/// clipped there, so a box partly behind the camera still gets the 2D box of its visible part.
pub const NEAR_PLANE_M: f64 = 0.1;

/// Corner pairs forming the 12 edges of a box in `velofcn_geom::CORNER_ORDER`.
const EDGES: [(usize, usize); 12] = [
    (0, 1),
    (1, 2),
    (2, 3),
    (3, 0),
    (4, 5),
    (5, 6),
    (6, 7),
    (7, 4),
    (0, 4),
    (1, 5),
    (2, 6),
    (3, 7),
];

fn inverse3(m: &Matrix3<f64>) -> Matrix3<f64> {
    // Both matrices inverted here are (near) rotations; a singular one can only come from a broken file, and its
    // transpose is the closest meaningful answer that does not panic.
    m.try_inverse().unwrap_or_else(|| m.transpose())
}

impl Calib {
    /// `R0_rect * Tr_velo_to_cam` split into its linear part and translation: velodyne to rectified camera.
    fn velo_to_rect_parts(&self) -> (Matrix3<f64>, Vector3<f64>) {
        let r = self.tr_velo_to_cam.fixed_view::<3, 3>(0, 0).into_owned();
        let t = self.tr_velo_to_cam.column(3).into_owned();
        (self.r0_rect * r, self.r0_rect * t)
    }

    /// A velodyne point in the rectified camera frame (x right, y down, z forward): `R0_rect * Tr_velo_to_cam * X`.
    pub fn velo_to_cam(&self, p: &Vector3<f64>) -> Vector3<f64> {
        let (a, t) = self.velo_to_rect_parts();
        a * p + t
    }

    /// The inverse of [`Calib::velo_to_cam`]: a rectified-camera point in the velodyne frame.
    pub fn cam_to_velo(&self, p: &Vector3<f64>) -> Vector3<f64> {
        let (a, t) = self.velo_to_rect_parts();
        inverse3(&a) * (p - t)
    }

    /// A velodyne point in left colour image pixels `(u, v)` through `P2`, or `None` when it lies closer than
    /// [`NEAR_PLANE_M`] in front of the camera (or behind it).
    pub fn project_to_image(&self, p: &Vector3<f64>) -> Option<[f64; 2]> {
        let c = self.velo_to_cam(p);
        if c.z < NEAR_PLANE_M {
            return None;
        }
        Some(self.project_rect(&c))
    }

    fn project_rect(&self, c: &Vector3<f64>) -> [f64; 2] {
        let h = self.p2 * Vector4::new(c.x, c.y, c.z, 1.0);
        [h.x / h.z, h.y / h.z]
    }

    /// The lidar-frame box of a label: the bottom centre (camera y is down) moves up by half the height to the
    /// geometric centre, then into the velodyne frame; the heading is the label's length axis `(cos ry, 0, -sin ry)`
    /// carried through the calibration's rotation (in the ideal KITTI mounting `yaw = -rotation_y - pi/2`).
    pub fn label_to_box(&self, label: &Label) -> Box3 {
        let [h, w, l] = label.dimensions;
        let [x, y, z] = label.location;
        let center = self.cam_to_velo(&Vector3::new(x, y - h / 2.0, z));
        let (a, _) = self.velo_to_rect_parts();
        let (s, c) = label.rotation_y.sin_cos();
        let dir = inverse3(&a) * Vector3::new(c, 0.0, -s);
        Box3::new(center, l, w, h, dir.y.atan2(dir.x))
    }

    /// The label fields of a lidar-frame box: `(location, dimensions, rotation_y, alpha)`, the inverse of
    /// [`Calib::label_to_box`]. `location` is the bottom centre in the rectified camera frame, `dimensions` are
    /// `[h, w, l]`, and the observation angle is `alpha = rotation_y + atan2(y, x)` of the box centre in the
    /// *lidar* frame, wrapped to (-pi, pi].
    ///
    /// That ray from the lidar, not the camera's `rotation_y - atan2(x, z)`, is how KITTI's labels were made: on
    /// the 58 objects of the 13 sample frames it reproduces every label's alpha within 0.0098 rad (the two decimals
    /// of alpha and rotation_y), where the camera-ray formula is off by up to 0.033 rad for near objects (the
    /// lidar sits 0.27-0.33 m behind the camera). In the ideal mounting both agree.
    pub fn box_to_label_fields(&self, b: &Box3) -> ([f64; 3], [f64; 3], f64, f64) {
        let c = self.velo_to_cam(&b.center);
        let location = [c.x, c.y + b.height / 2.0, c.z];
        let (a, _) = self.velo_to_rect_parts();
        let (s, co) = b.yaw.sin_cos();
        let dir = a * Vector3::new(co, s, 0.0);
        let rotation_y = wrap_angle((-dir.z).atan2(dir.x));
        let alpha = wrap_angle(rotation_y + b.center.y.atan2(b.center.x));
        (location, [b.height, b.width, b.length], rotation_y, alpha)
    }

    /// The 2D box `[left, top, right, bottom]` of a lidar-frame 3D box in the left colour image: its 8 corners
    /// (with edges clipped at [`NEAR_PLANE_M`]) through `P2`, then clipped to `[0, width-1] x [0, height-1]` as
    /// KITTI's labels are. `None` when the box is entirely behind the near plane or outside the image.
    pub fn project_box_to_image(&self, b: &Box3, image_size: (u32, u32)) -> Option<[f64; 4]> {
        let corners = b.corners().map(|p| self.velo_to_cam(&p));
        let (mut lo, mut hi) = ([f64::INFINITY; 2], [f64::NEG_INFINITY; 2]);
        let mut any = false;
        let mut add = |c: &Vector3<f64>| {
            let uv = self.project_rect(c);
            for k in 0..2 {
                lo[k] = lo[k].min(uv[k]);
                hi[k] = hi[k].max(uv[k]);
            }
            any = true;
        };
        for c in corners.iter().filter(|c| c.z >= NEAR_PLANE_M) {
            add(c);
        }
        for (i, j) in EDGES {
            let (a, b) = (corners[i], corners[j]);
            if (a.z < NEAR_PLANE_M) != (b.z < NEAR_PLANE_M) {
                let t = (NEAR_PLANE_M - a.z) / (b.z - a.z);
                add(&(a + (b - a) * t));
            }
        }
        if !any || !lo.iter().chain(hi.iter()).all(|v| v.is_finite()) {
            return None;
        }
        let (wmax, hmax) = (
            f64::from(image_size.0.max(1) - 1),
            f64::from(image_size.1.max(1) - 1),
        );
        let left = lo[0].max(0.0);
        let top = lo[1].max(0.0);
        let right = hi[0].min(wmax);
        let bottom = hi[1].min(hmax);
        (right > left && bottom > top).then_some([left, top, right, bottom])
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::label::ObjectType;
    use nalgebra::Matrix3x4;
    use proptest::prelude::*;
    use std::f64::consts::{FRAC_PI_2, PI};

    /// The ideal KITTI mounting: camera x = -lidar y, camera y = -lidar z, camera z = lidar x, no offset.
    fn ideal() -> Calib {
        let mut c = Calib::kitti_like();
        c.r0_rect = Matrix3::identity();
        c.tr_velo_to_cam =
            Matrix3x4::new(0.0, -1.0, 0.0, 0.0, 0.0, 0.0, -1.0, 0.0, 1.0, 0.0, 0.0, 0.0);
        c
    }

    fn label(dims: [f64; 3], loc: [f64; 3], ry: f64) -> Label {
        Label {
            kind: ObjectType::Car,
            truncated: 0.0,
            occluded: 0,
            alpha: 0.0,
            bbox: [0.0; 4],
            dimensions: dims,
            location: loc,
            rotation_y: ry,
            score: None,
        }
    }

    #[test]
    fn ideal_mounting_gives_the_standard_yaw() {
        let c = ideal();
        for ry in [-3.0, -FRAC_PI_2, -0.4, 0.0, 0.7, FRAC_PI_2, 3.1] {
            let b = c.label_to_box(&label([1.5, 1.6, 3.9], [2.0, 1.7, 20.0], ry));
            assert!(
                (wrap_angle(b.yaw - (-ry - FRAC_PI_2))).abs() < 1e-12,
                "{ry}"
            );
            // Bottom centre at camera y = 1.7 (down), so the geometric centre is 0.75 m higher.
            assert!((b.center - Vector3::new(20.0, -2.0, -1.7 + 0.75)).norm() < 1e-12);
            assert_eq!((b.length, b.width, b.height), (3.9, 1.6, 1.5));
        }
    }

    #[test]
    fn alpha_is_rotation_minus_ray_angle() {
        // A car straight ahead has alpha = rotation_y; one at 45 degrees to the right has alpha = ry - pi/4.
        let c = ideal();
        let ahead = c.label_to_box(&label([1.5, 1.6, 3.9], [0.0, 1.7, 20.0], 0.3));
        assert!((c.box_to_label_fields(&ahead).3 - 0.3).abs() < 1e-12);
        let right = c.label_to_box(&label([1.5, 1.6, 3.9], [10.0, 1.7, 10.0], 0.3));
        assert!((c.box_to_label_fields(&right).3 - (0.3 - PI / 4.0)).abs() < 1e-12);
    }

    #[test]
    fn boxes_behind_or_beside_the_camera_have_no_image_box() {
        let c = Calib::kitti_like();
        let behind = Box3::new(Vector3::new(-10.0, 0.0, -0.8), 4.0, 1.7, 1.5, 0.0);
        assert_eq!(
            c.project_box_to_image(&behind, crate::KITTI_IMAGE_SIZE),
            None
        );
        let left = Box3::new(Vector3::new(2.0, 30.0, -0.8), 4.0, 1.7, 1.5, 0.0);
        assert_eq!(c.project_box_to_image(&left, crate::KITTI_IMAGE_SIZE), None);
        assert!(c.project_to_image(&behind.center).is_none());
    }

    #[test]
    fn box_straddling_the_camera_is_clipped_not_dropped() {
        let c = Calib::kitti_like();
        // A long vehicle alongside, from 1.5 m behind to 4.5 m ahead of the lidar, 3 m to the right.
        let b = Box3::new(Vector3::new(1.5, -3.0, -0.9), 6.0, 1.8, 1.5, 0.0);
        let bb = c.project_box_to_image(&b, crate::KITTI_IMAGE_SIZE).unwrap();
        // It reaches the right image edge and most of the image height.
        assert_eq!(bb[2], 1241.0);
        assert!(bb[3] - bb[1] > 150.0, "{bb:?}");
    }

    /// A dense grid of points in the box, in front of the near plane, through P2: the naive reference.
    fn sampled_bbox(c: &Calib, b: &Box3, size: (u32, u32)) -> Option<[f64; 4]> {
        let (mut lo, mut hi) = ([f64::INFINITY; 2], [f64::NEG_INFINITY; 2]);
        let n = 12;
        let r = b.rotation();
        for i in 0..=n {
            for j in 0..=n {
                for k in 0..=n {
                    let f = |t: usize| t as f64 / n as f64 - 0.5;
                    let p = b.center
                        + r * Vector3::new(f(i) * b.length, f(j) * b.width, f(k) * b.height);
                    if let Some(uv) = c.project_to_image(&p) {
                        for a in 0..2 {
                            lo[a] = lo[a].min(uv[a]);
                            hi[a] = hi[a].max(uv[a]);
                        }
                    }
                }
            }
        }
        let (w, h) = (f64::from(size.0 - 1), f64::from(size.1 - 1));
        let out = [lo[0].max(0.0), lo[1].max(0.0), hi[0].min(w), hi[1].min(h)];
        (out[2] > out[0] && out[3] > out[1]).then_some(out)
    }

    proptest! {
        #[test]
        fn box_lidar_camera_lidar_round_trip(
            x in -60.0f64..60.0, y in -40.0f64..40.0, z in -3.0f64..1.0,
            l in 0.5f64..15.0, w in 0.4f64..3.0, h in 0.5f64..4.0, yaw in -PI..PI,
        ) {
            for (c, tol) in [(ideal(), 1e-12), (Calib::kitti_like(), 1e-3)] {
                let b = Box3::new(Vector3::new(x, y, z), l, w, h, yaw);
                let (location, dimensions, rotation_y, alpha) = c.box_to_label_fields(&b);
                prop_assert!((-PI..=PI).contains(&rotation_y) && (-PI..=PI).contains(&alpha));
                let lab = Label { alpha, ..label(dimensions, location, rotation_y) };
                let back = c.label_to_box(&lab);
                prop_assert!((back.center - b.center).norm() < 1e-9);
                prop_assert_eq!((back.length, back.width, back.height), (l, w, h));
                // The camera's y axis is tilted by ~0.9 deg from the lidar's z in the real calibration, so the
                // heading survives the trip to second order only.
                prop_assert!(wrap_angle(back.yaw - yaw).abs() < tol, "{} vs {}", back.yaw, yaw);
                // And the camera-side fields survive label -> box -> label.
                let (loc2, _, ry2, _) = c.box_to_label_fields(&back);
                for k in 0..3 {
                    prop_assert!((loc2[k] - location[k]).abs() < 1e-9);
                }
                prop_assert!(wrap_angle(ry2 - rotation_y).abs() < tol);
            }
        }

        #[test]
        fn image_box_matches_a_dense_sampling(
            x in 4.0f64..60.0, y in -25.0f64..25.0, z in -2.0f64..0.5,
            l in 0.5f64..6.0, w in 0.4f64..3.0, h in 0.5f64..3.0, yaw in -PI..PI,
        ) {
            let c = Calib::kitti_like();
            let b = Box3::new(Vector3::new(x, y, z), l, w, h, yaw);
            let size = crate::KITTI_IMAGE_SIZE;
            let got = c.project_box_to_image(&b, size);
            let want = sampled_bbox(&c, &b, size);
            let all_in_front = b.corners().iter().all(|p| c.velo_to_cam(p).z >= NEAR_PLANE_M);
            match (got, want) {
                (Some(g), Some(s)) => {
                    // The grid holds the corners, so a box fully in front matches exactly; otherwise the grid's
                    // box lies inside the exact one.
                    for k in 0..4 {
                        if all_in_front {
                            prop_assert!((g[k] - s[k]).abs() < 1e-6, "{g:?} vs {s:?}");
                        }
                    }
                    prop_assert!(g[0] <= s[0] + 1e-6 && g[1] <= s[1] + 1e-6);
                    prop_assert!(g[2] >= s[2] - 1e-6 && g[3] >= s[3] - 1e-6);
                }
                (None, Some(s)) => prop_assert!(false, "missed {s:?}"),
                (_, None) => {}
            }
        }
    }
}
