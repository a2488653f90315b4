//! Exact IoU of rotated boxes: bird's-eye view by convex polygon clipping, and 3D.

use crate::Box3;

/// The most vertices the intersection of two quadrilaterals can have (plus headroom for clipping steps).
const MAX_VERTS: usize = 16;

/// A convex polygon of at most [`MAX_VERTS`] vertices, stored inline (no heap).
#[derive(Clone, Copy)]
struct Poly {
    v: [[f64; 2]; MAX_VERTS],
    n: usize,
}

impl Poly {
    fn from_quad(q: &[[f64; 2]; 4]) -> Self {
        let mut v = [[0.0; 2]; MAX_VERTS];
        v[..4].copy_from_slice(q);
        Self { v, n: 4 }
    }

    fn area(&self) -> f64 {
        let mut a = 0.0;
        for i in 0..self.n {
            let p = self.v[i];
            let q = self.v[(i + 1) % self.n];
            a += p[0] * q[1] - q[0] * p[1];
        }
        0.5 * a.abs()
    }
}

/// Signed side of `p` against the directed edge a->b: > 0 when left (inside for a counter-clockwise polygon).
fn side(a: [f64; 2], b: [f64; 2], p: [f64; 2]) -> f64 {
    (b[0] - a[0]) * (p[1] - a[1]) - (b[1] - a[1]) * (p[0] - a[0])
}

/// Sutherland-Hodgman: clips `subject` by every edge of the counter-clockwise convex `clip`.
fn clip(subject: &Poly, clip: &[[f64; 2]; 4]) -> Poly {
    let mut out = *subject;
    for e in 0..4 {
        let (a, b) = (clip[e], clip[(e + 1) % 4]);
        let input = out;
        out.n = 0;
        if input.n == 0 {
            break;
        }
        for i in 0..input.n {
            let cur = input.v[i];
            let prev = input.v[(i + input.n - 1) % input.n];
            let (sc, sp) = (side(a, b, cur), side(a, b, prev));
            if sc >= 0.0 {
                if sp < 0.0 {
                    push(&mut out, intersect(prev, cur, sp, sc));
                }
                push(&mut out, cur);
            } else if sp >= 0.0 {
                push(&mut out, intersect(prev, cur, sp, sc));
            }
        }
    }
    out
}

fn push(p: &mut Poly, v: [f64; 2]) {
    if p.n < MAX_VERTS {
        p.v[p.n] = v;
        p.n += 1;
    }
}

/// The point where segment p->q crosses the clip line, from the signed sides of its ends.
fn intersect(p: [f64; 2], q: [f64; 2], sp: f64, sq: f64) -> [f64; 2] {
    let t = sp / (sp - sq);
    [p[0] + t * (q[0] - p[0]), p[1] + t * (q[1] - p[1])]
}

/// The area of the intersection of two boxes' ground-plane rectangles, in square metres.
pub fn bev_intersection_area(a: &Box3, b: &Box3) -> f64 {
    let qa = a.bev_corners();
    let qb = b.bev_corners();
    // Quick reject on circumscribed circles.
    let ra = 0.5 * a.length.hypot(a.width);
    let rb = 0.5 * b.length.hypot(b.width);
    if (a.center.xy() - b.center.xy()).norm() > ra + rb {
        return 0.0;
    }
    clip(&Poly::from_quad(&qa), &qb).area()
}

/// Exact bird's-eye-view IoU of two rotated boxes (their ground-plane rectangles), in [0, 1].
///
/// Degenerate boxes (zero area) give 0.
pub fn bev_iou(a: &Box3, b: &Box3) -> f64 {
    let inter = bev_intersection_area(a, b);
    let union = a.length * a.width + b.length * b.width - inter;
    if union <= 0.0 {
        0.0
    } else {
        (inter / union).clamp(0.0, 1.0)
    }
}

/// Exact 3D IoU of two boxes that rotate about z only: BEV intersection times the vertical overlap.
pub fn iou_3d(a: &Box3, b: &Box3) -> f64 {
    let za = (a.center.z - a.height / 2.0, a.center.z + a.height / 2.0);
    let zb = (b.center.z - b.height / 2.0, b.center.z + b.height / 2.0);
    let dz = (za.1.min(zb.1) - za.0.max(zb.0)).max(0.0);
    let inter = bev_intersection_area(a, b) * dz;
    let union = a.volume() + b.volume() - inter;
    if union <= 0.0 {
        0.0
    } else {
        (inter / union).clamp(0.0, 1.0)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Vector3;
    use proptest::prelude::*;
    use std::f64::consts::{FRAC_PI_2, FRAC_PI_4};

    fn b(x: f64, y: f64, l: f64, w: f64, yaw: f64) -> Box3 {
        Box3::new(Vector3::new(x, y, 0.0), l, w, 1.5, yaw)
    }

    #[test]
    fn identical_boxes_give_one() {
        let a = b(3.0, -2.0, 4.0, 1.8, 0.7);
        assert!((bev_iou(&a, &a) - 1.0).abs() < 1e-12);
        assert!((iou_3d(&a, &a) - 1.0).abs() < 1e-12);
    }

    #[test]
    fn disjoint_boxes_give_zero() {
        assert_eq!(
            bev_iou(&b(0.0, 0.0, 4.0, 2.0, 0.0), &b(10.0, 0.0, 4.0, 2.0, 1.0)),
            0.0
        );
        // Close enough to pass the circle test, yet apart.
        assert!(bev_iou(&b(0.0, 0.0, 4.0, 2.0, 0.0), &b(4.01, 0.0, 4.0, 2.0, 0.0)) < 1e-12);
    }

    #[test]
    fn half_overlap_gives_one_third() {
        // Shift by half the length: intersection = half of each, union = 1.5 boxes.
        let iou = bev_iou(&b(0.0, 0.0, 4.0, 2.0, 0.0), &b(2.0, 0.0, 4.0, 2.0, 0.0));
        assert!((iou - 1.0 / 3.0).abs() < 1e-12, "{iou}");
    }

    #[test]
    fn ninety_degree_rotation_of_a_rectangle() {
        // 4x2 and its 90-degree turn about the same centre overlap in a 2x2 square: 4 / (8 + 8 - 4).
        let iou = bev_iou(
            &b(1.0, 1.0, 4.0, 2.0, 0.0),
            &b(1.0, 1.0, 4.0, 2.0, FRAC_PI_2),
        );
        assert!((iou - 4.0 / 12.0).abs() < 1e-12, "{iou}");
        // A square turned by 90 degrees is itself.
        assert!(
            (bev_iou(
                &b(0.0, 0.0, 2.0, 2.0, 0.0),
                &b(0.0, 0.0, 2.0, 2.0, FRAC_PI_2)
            ) - 1.0)
                .abs()
                < 1e-12
        );
    }

    #[test]
    fn square_and_its_45_degree_turn() {
        // Unit squares: the octagon of intersection has area 2(sqrt2 - 1).
        let inter = bev_intersection_area(
            &b(0.0, 0.0, 1.0, 1.0, 0.0),
            &b(0.0, 0.0, 1.0, 1.0, FRAC_PI_4),
        );
        assert!((inter - 2.0 * (2f64.sqrt() - 1.0)).abs() < 1e-12, "{inter}");
    }

    #[test]
    fn vertical_offset_halves_3d_overlap() {
        let a = b(0.0, 0.0, 4.0, 2.0, 0.3);
        let mut c = a;
        c.center.z += a.height / 2.0;
        // Same footprint, half the height overlapping: 0.5 / 1.5.
        assert!((iou_3d(&a, &c) - 1.0 / 3.0).abs() < 1e-12);
        assert!((bev_iou(&a, &c) - 1.0).abs() < 1e-12);
    }

    proptest! {
        #[test]
        fn iou_is_symmetric_bounded_and_matches_sampling(
            x in -3.0..3.0f64, y in -3.0..3.0f64, yaw1 in -3.1..3.1f64, yaw2 in -3.1..3.1f64,
            l in 1.0..5.0f64, w in 0.5..2.5f64,
        ) {
            let a = b(0.0, 0.0, 4.0, 1.8, yaw1);
            let c = b(x, y, l, w, yaw2);
            let i1 = bev_iou(&a, &c);
            let i2 = bev_iou(&c, &a);
            prop_assert!((i1 - i2).abs() < 1e-9);
            prop_assert!((0.0..=1.0).contains(&i1));
            // Monte Carlo reference on a grid over a's footprint.
            let n = 60;
            let mut inside = 0usize;
            for i in 0..n {
                for j in 0..n {
                    let u = (i as f64 + 0.5) / n as f64 - 0.5;
                    let v = (j as f64 + 0.5) / n as f64 - 0.5;
                    let (s, co) = yaw1.sin_cos();
                    let p = Vector3::new(co * u * 4.0 - s * v * 1.8, s * u * 4.0 + co * v * 1.8, 0.0);
                    if c.contains(&p, 0.0) { inside += 1; }
                }
            }
            let inter_ref = inside as f64 / (n * n) as f64 * 4.0 * 1.8;
            prop_assert!((bev_intersection_area(&a, &c) - inter_ref).abs() < 0.25, "{} vs {}", bev_intersection_area(&a, &c), inter_ref);
        }
    }
}
