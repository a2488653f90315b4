//! Oriented 3D boxes and their corners.

use nalgebra::{Matrix3, Vector3};

/// The corner order used everywhere in velofcn (box frame: +x forward along `length`, +y left along `width`,
/// +z up along `height`). Corners 0..4 are the bottom face, 4..8 the top face, each counter-clockwise seen from
/// above, starting front-left: `(+l, +w), (-l, +w), (-l, -w), (+l, -w)` (halves).
pub const CORNER_ORDER: [[f64; 3]; 8] = [
    [0.5, 0.5, -0.5],
    [-0.5, 0.5, -0.5],
    [-0.5, -0.5, -0.5],
    [0.5, -0.5, -0.5],
    [0.5, 0.5, 0.5],
    [-0.5, 0.5, 0.5],
    [-0.5, -0.5, 0.5],
    [0.5, -0.5, 0.5],
];

/// An oriented 3D box in the lidar frame.
///
/// `center` is the geometric centre (not the bottom centre that KITTI labels use). `yaw` is the rotation about
/// +z of the box's forward (+length) axis from the lidar's +x axis, in radians.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Box3 {
    /// Geometric centre, metres.
    pub center: Vector3<f64>,
    /// Extent along the heading, metres.
    pub length: f64,
    /// Extent across the heading, metres.
    pub width: f64,
    /// Vertical extent, metres.
    pub height: f64,
    /// Heading about +z, radians.
    pub yaw: f64,
}

impl Box3 {
    /// A box from its centre, size and yaw.
    pub fn new(center: Vector3<f64>, length: f64, width: f64, height: f64, yaw: f64) -> Self {
        Self {
            center,
            length,
            width,
            height,
            yaw,
        }
    }

    /// The rotation about z by `yaw` (box frame to lidar frame).
    pub fn rotation(&self) -> Matrix3<f64> {
        let (s, c) = self.yaw.sin_cos();
        Matrix3::new(c, -s, 0.0, s, c, 0.0, 0.0, 0.0, 1.0)
    }

    /// The 8 corners in [`CORNER_ORDER`].
    pub fn corners(&self) -> [Vector3<f64>; 8] {
        let r = self.rotation();
        CORNER_ORDER.map(|[a, b, h]| {
            self.center + r * Vector3::new(a * self.length, b * self.width, h * self.height)
        })
    }

    /// The 4 bottom corners projected to the ground plane (x, y), counter-clockwise.
    pub fn bev_corners(&self) -> [[f64; 2]; 4] {
        let (s, c) = self.yaw.sin_cos();
        let mut out = [[0.0; 2]; 4];
        for (o, k) in out.iter_mut().zip(CORNER_ORDER.iter()) {
            let (a, b) = (k[0] * self.length, k[1] * self.width);
            *o = [self.center.x + c * a - s * b, self.center.y + s * a + c * b];
        }
        out
    }

    /// Fits a box to 8 corners given in [`CORNER_ORDER`], such as the corners decoded from the network's box map.
    ///
    /// Works on noisy corners: the centre is the corners' mean; the heading is the mean direction of the 4 length
    /// edges plus the 4 width edges turned by -90 degrees (all 8 edges vote); length and width are the mean edge
    /// projections on that heading and its normal; the height is the mean top z minus the mean bottom z. For exact
    /// corners the fit is exact.
    pub fn from_corners(c: &[Vector3<f64>; 8]) -> Self {
        let center = c.iter().fold(Vector3::zeros(), |a, v| a + v) / 8.0;
        // Length edges (front minus rear) and width edges (left minus right), bottom and top.
        let len_edges = [c[0] - c[1], c[3] - c[2], c[4] - c[5], c[7] - c[6]];
        let wid_edges = [c[0] - c[3], c[1] - c[2], c[4] - c[7], c[5] - c[6]];
        let (mut hx, mut hy) = (0.0, 0.0);
        for e in &len_edges {
            hx += e.x;
            hy += e.y;
        }
        for e in &wid_edges {
            // A left-pointing vector turned by -90 degrees points forward.
            hx += e.y;
            hy -= e.x;
        }
        let yaw = hy.atan2(hx);
        let (s, co) = yaw.sin_cos();
        let length = len_edges.iter().map(|e| e.x * co + e.y * s).sum::<f64>() / 4.0;
        let width = wid_edges.iter().map(|e| -e.x * s + e.y * co).sum::<f64>() / 4.0;
        let bottom = c[..4].iter().map(|v| v.z).sum::<f64>() / 4.0;
        let top = c[4..].iter().map(|v| v.z).sum::<f64>() / 4.0;
        Self {
            center,
            length: length.abs(),
            width: width.abs(),
            height: (top - bottom).abs(),
            yaw,
        }
    }

    /// Whether `p` lies inside the box or on its surface (within `margin` metres, which may be negative).
    pub fn contains(&self, p: &Vector3<f64>, margin: f64) -> bool {
        let d = p - self.center;
        let (s, c) = self.yaw.sin_cos();
        let a = c * d.x + s * d.y;
        let b = -s * d.x + c * d.y;
        a.abs() <= self.length / 2.0 + margin
            && b.abs() <= self.width / 2.0 + margin
            && d.z.abs() <= self.height / 2.0 + margin
    }

    /// Volume in cubic metres.
    pub fn volume(&self) -> f64 {
        self.length * self.width * self.height
    }

    /// The same box (same corner set) with its heading chosen of the two, `yaw` and `yaw + pi`, so that the
    /// heading relative to the azimuth of the box's centre lies in `[-pi/4, 3pi/4)`.
    ///
    /// Not in the paper. A lidar sees a car's front and rear alike, so a box and its half-turn are one target seen
    /// from the sensor, but they list the corners of eq. (4) in swapped order (corner 0 with 2, 1 with 3). With both
    /// headings in the training data, the L2 box loss pulls the prediction to their mean, and that shrinks every
    /// box toward its centre. Encoding the canonical box instead makes the target a function of what the sensor
    /// sees (the heading relative to the viewing ray, which the FCN perceives; Fig. 3b). The cut is put on one
    /// diagonal view, away from cars seen end-on (relative heading 0) and broadside (pi/2), the common cases.
    /// BEV and 3D IoU do not change; the heading of a detection is then known only up to a half-turn.
    pub fn canonical_for_view(&self) -> Self {
        use std::f64::consts::{FRAC_PI_4, PI};
        let view = self.center.y.atan2(self.center.x);
        let rel = wrap_angle(self.yaw - view);
        let yaw = if (-FRAC_PI_4..3.0 * FRAC_PI_4).contains(&rel) {
            self.yaw
        } else {
            wrap_angle(self.yaw + PI)
        };
        Self { yaw, ..*self }
    }
}

/// Wraps an angle to (-pi, pi].
pub fn wrap_angle(a: f64) -> f64 {
    let t = std::f64::consts::TAU;
    let mut r = a % t;
    if r <= -std::f64::consts::PI {
        r += t;
    } else if r > std::f64::consts::PI {
        r -= t;
    }
    r
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    fn arb_box() -> impl Strategy<Value = Box3> {
        (
            -50.0..50.0f64,
            -50.0..50.0f64,
            -3.0..1.0f64,
            0.5..8.0f64,
            0.5..3.0f64,
            0.5..4.0f64,
            -3.1..3.1f64,
        )
            .prop_map(|(x, y, z, l, w, h, yaw)| Box3::new(Vector3::new(x, y, z), l, w, h, yaw))
    }

    #[test]
    fn corner_order_is_documented_order() {
        let b = Box3::new(Vector3::zeros(), 4.0, 2.0, 1.0, 0.0);
        let c = b.corners();
        assert_eq!(c[0], Vector3::new(2.0, 1.0, -0.5));
        assert_eq!(c[2], Vector3::new(-2.0, -1.0, -0.5));
        assert_eq!(c[7], Vector3::new(2.0, -1.0, 0.5));
    }

    #[test]
    fn yaw_turns_forward_axis_left() {
        let b = Box3::new(Vector3::zeros(), 4.0, 2.0, 1.0, std::f64::consts::FRAC_PI_2);
        let front = (b.corners()[0] + b.corners()[3]) / 2.0;
        assert!((front - Vector3::new(0.0, 2.0, -0.5)).norm() < 1e-12);
    }

    proptest! {
        #[test]
        fn corners_round_trip(b in arb_box()) {
            let f = Box3::from_corners(&b.corners());
            prop_assert!((f.center - b.center).norm() < 1e-9);
            prop_assert!((f.length - b.length).abs() < 1e-9);
            prop_assert!((f.width - b.width).abs() < 1e-9);
            prop_assert!((f.height - b.height).abs() < 1e-9);
            prop_assert!(wrap_angle(f.yaw - b.yaw).abs() < 1e-9);
        }

        #[test]
        fn noisy_corners_fit_close(b in arb_box(), noise in proptest::collection::vec(-0.05..0.05f64, 24)) {
            let mut c = b.corners();
            for (i, v) in c.iter_mut().enumerate() {
                *v += Vector3::new(noise[3 * i], noise[3 * i + 1], noise[3 * i + 2]);
            }
            let f = Box3::from_corners(&c);
            prop_assert!((f.center - b.center).norm() < 0.05 * 3f64.sqrt());
            prop_assert!((f.length - b.length).abs() < 0.15);
            prop_assert!((f.width - b.width).abs() < 0.15);
            prop_assert!((f.height - b.height).abs() < 0.1);
            // 0.05 m of noise on an edge of >= 0.5 m turns it by at most ~0.2 rad; the 8-edge vote does better.
            prop_assert!(wrap_angle(f.yaw - b.yaw).abs() < 0.2);
        }

        #[test]
        fn corners_are_inside_and_outside_points_are_not(b in arb_box()) {
            for c in b.corners() {
                prop_assert!(b.contains(&c, 1e-9));
                let outward = c + (c - b.center) * 0.01;
                prop_assert!(!b.contains(&outward, 0.0));
            }
            prop_assert!(b.contains(&b.center, 0.0));
        }
    }

    #[test]
    fn wrap_angle_range() {
        for a in [-10.0, -3.2, -1.0, 0.0, 3.2, 10.0, std::f64::consts::PI] {
            let w = wrap_angle(a);
            assert!(w > -std::f64::consts::PI && w <= std::f64::consts::PI);
            assert!(
                ((a - w) / std::f64::consts::TAU - ((a - w) / std::f64::consts::TAU).round()).abs()
                    < 1e-12
            );
        }
    }

    proptest! {
        #[test]
        fn canonical_for_view_keeps_the_corner_set(b in arb_box()) {
            let c = b.canonical_for_view();
            let rel = wrap_angle(c.yaw - c.center.y.atan2(c.center.x));
            prop_assert!((-std::f64::consts::FRAC_PI_4 - 1e-9..3.0 * std::f64::consts::FRAC_PI_4).contains(&rel));
            // Same corners as a set: each corner of one is a corner of the other.
            for a in c.corners() {
                prop_assert!(b.corners().iter().any(|k| (k - a).norm() < 1e-9));
            }
            // Idempotent, and a half-turned box gives the same canonical box.
            prop_assert!((c.canonical_for_view().yaw - c.yaw).abs() < 1e-12);
            let turned = Box3 { yaw: wrap_angle(b.yaw + std::f64::consts::PI), ..b };
            prop_assert!(wrap_angle(turned.canonical_for_view().yaw - c.yaw).abs() < 1e-9);
        }
    }
}
