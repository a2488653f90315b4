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
    /// `[h, w, l]`, and `alpha = rotation_y - atan2(x, z)` wrapped to (-pi, pi], the way KITTI defines it.
    pub fn box_to_label_fields(&self, b: &Box3) -> ([f64; 3], [f64; 3], f64, f64) {
        let c = self.velo_to_cam(&b.center);
        let location = [c.x, c.y + b.height / 2.0, c.z];
        let (a, _) = self.velo_to_rect_parts();
        let (s, co) = b.yaw.sin_cos();
        let dir = a * Vector3::new(co, s, 0.0);
        let rotation_y = wrap_angle((-dir.z).atan2(dir.x));
        let alpha = wrap_angle(rotation_y - location[0].atan2(location[2]));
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
