//! The box encoding of eqs. (3)-(4) and its inverse.
//!
//! For a lidar point `p` with observation angles `(theta, phi)` of eq. (1), `R = Rz(theta) Ry(phi)` is the frame
//! whose x axis `r_x` points along the ray to `p` and whose y axis `r_y` is horizontal (Fig. 3a). With the usual
//! right-handed `Ry`, tilting +x up to elevation `phi` is a rotation by `-phi` about y; we use that sign so that
//! `r_x = p / |p|` exactly as the paper states. Each corner is encoded as `c' = R^T (c - p)` (eq. 3), and the 8
//! encoded corners are concatenated in [`crate::CORNER_ORDER`] into the 24-d `b'_p` (eq. 4).

use crate::Box3;
use nalgebra::{Matrix3, Vector3};

/// Length of the encoded box vector of eq. (4): 8 corners x 3 coordinates.
pub const ENCODING_LEN: usize = 24;

/// `R = Rz(theta) Ry(phi)` for the point `p` (eq. 3): columns `r_x` (along the ray), `r_y` (horizontal, left
/// of the ray) and `r_z = r_x x r_y`.
///
/// The point at the origin has no ray; it gets the identity.
pub fn observation_rotation(p: &Vector3<f64>) -> Matrix3<f64> {
    let horiz = p.x.hypot(p.y);
    let range = horiz.hypot(p.z);
    if range == 0.0 || !range.is_finite() {
        return Matrix3::identity();
    }
    let (st, ct) = if horiz > 0.0 {
        (p.y / horiz, p.x / horiz)
    } else {
        (0.0, 1.0)
    };
    let (sp, cp) = (p.z / range, horiz / range);
    // r_x = (cp ct, cp st, sp), r_y = (-st, ct, 0), r_z = r_x x r_y = (-sp ct, -sp st, cp).
    Matrix3::new(cp * ct, -st, -sp * ct, cp * st, ct, -sp * st, sp, 0.0, cp)
}

/// Encodes 8 corners relative to the point `p` (eqs. 3-4).
pub fn encode_corners(p: &Vector3<f64>, corners: &[Vector3<f64>; 8]) -> [f64; ENCODING_LEN] {
    let rt = observation_rotation(p).transpose();
    let mut out = [0.0; ENCODING_LEN];
    for (i, c) in corners.iter().enumerate() {
        let e = rt * (c - p);
        out[3 * i..3 * i + 3].copy_from_slice(e.as_slice());
    }
    out
}

/// Encodes a box's corners relative to the point `p` (eqs. 3-4).
pub fn encode_box(p: &Vector3<f64>, b: &Box3) -> [f64; ENCODING_LEN] {
    encode_corners(p, &b.corners())
}

/// The inverse of eq. (3): `c = R c' + p` for each of the 8 encoded corners.
pub fn decode_corners(p: &Vector3<f64>, code: &[f64; ENCODING_LEN]) -> [Vector3<f64>; 8] {
    let r = observation_rotation(p);
    std::array::from_fn(|i| r * Vector3::new(code[3 * i], code[3 * i + 1], code[3 * i + 2]) + p)
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    fn arb_point() -> impl Strategy<Value = Vector3<f64>> {
        (-80.0..80.0f64, -80.0..80.0f64, -3.0..3.0f64)
            .prop_filter("not at the origin", |(x, y, _)| x.hypot(*y) > 0.5)
            .prop_map(|(x, y, z)| Vector3::new(x, y, z))
    }

    #[test]
    fn rotation_axes_match_the_paper() {
        let p = Vector3::new(3.0, 4.0, 1.2);
        let r = observation_rotation(&p);
        let rx = r.column(0).into_owned();
        assert!((rx - p.normalize()).norm() < 1e-12, "r_x is along p");
        assert!(r.column(1)[2].abs() < 1e-12, "r_y is horizontal");
        assert!((r.transpose() * r - Matrix3::identity()).norm() < 1e-12);
        assert!((r.determinant() - 1.0).abs() < 1e-12);
        // The encoding of p itself is the origin, and of a point farther along the ray is on +x.
        let e = r.transpose() * (p * 2.0 - p);
        assert!((e - Vector3::new(p.norm(), 0.0, 0.0)).norm() < 1e-12);
    }

    proptest! {
        #[test]
        fn encode_decode_round_trip(p in arb_point(), dx in -3.0..3.0f64, dy in -3.0..3.0f64,
                                    l in 2.0..6.0f64, w in 1.4..2.2f64, h in 1.2..2.0f64, yaw in -3.1..3.1f64) {
            let b = Box3::new(p + Vector3::new(dx, dy, 0.3), l, w, h, yaw);
            let code = encode_box(&p, &b);
            let back = decode_corners(&p, &code);
            for (a, c) in back.iter().zip(b.corners().iter()) {
                prop_assert!((a - c).norm() < 1e-5);
            }
            // And through f32, as the box map stores it: still well within 1e-5 m of relative offsets.
            let code32: [f64; 24] = code.map(|v| v as f32 as f64);
            for (a, c) in decode_corners(&p, &code32).iter().zip(b.corners().iter()) {
                prop_assert!((a - c).norm() < 1e-5);
            }
        }

        /// Fig. 3(b): rotating a car together with its points about z leaves the encoding unchanged.
        #[test]
        fn encoding_is_rotation_invariant_about_z(p in arb_point(), alpha in -3.1..3.1f64,
                                                 yaw in -3.1..3.1f64, dx in -2.0..2.0f64) {
            let car = Box3::new(p + Vector3::new(dx, 0.5, 0.2), 4.5, 1.8, 1.5, yaw);
            let rz = nalgebra::Rotation3::from_axis_angle(&Vector3::z_axis(), alpha);
            let car_r = Box3::new(rz * car.center, car.length, car.width, car.height, yaw + alpha);
            let a = encode_box(&p, &car);
            let b = encode_box(&(rz * p), &car_r);
            for (u, v) in a.iter().zip(b.iter()) {
                prop_assert!((u - v).abs() < 1e-9);
            }
        }
    }
}
