//! Primitive shapes and their analytic ray intersections.
//!
//! Every ray starts at the sensor origin. A ray is written `p(t) = t (cos e cos a, cos e sin a, sin e)` for laser
//! elevation `e` and azimuth `a`. For shapes with a vertical axis (prisms, cylinders) the intersection splits into a
//! 2D part that depends only on the azimuth column (the horizontal distance `s = t cos e` at which the ray enters
//! and leaves the footprint) and a 1D vertical part per laser (`z = s tan e` inside `[z0, z1]`), so a whole column
//! of 64 lasers costs one 2D slab test plus a few multiplications per laser.

/// How a surface treats a laser pulse.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Surface {
    /// Opaque diffuse surface: every geometric hit is a candidate return.
    Solid,
    /// Glass: a return with probability `p`, otherwise the pulse goes through.
    Glass {
        /// Probability of a return.
        p: f32,
    },
    /// A car's greenhouse (a prism): metal roof and pillars; glass (a return with probability `glass_p`) on the
    /// end faces (windscreen, rear window) and on the side walls where the entry point is within `glass_half`
    /// metres of the centre along the prism's length. A pulse the glass does not return enters the cabin: the seats
    /// return some (the ray caster's `INTERIOR_P`), the others are lost, and nothing beyond the car is seen.
    Cabin {
        /// Half length of the glazed part, metres.
        glass_half: f32,
        /// Return probability on the glass.
        glass_p: f32,
    },
    /// Foliage: a volume in which the pulse stops after an exponentially distributed depth with this mean
    /// (metres), or passes through when that depth exceeds the volume's thickness along the ray.
    Foliage {
        /// Mean free path, metres.
        mean_free_path: f32,
    },
}

/// Surface optics.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Material {
    /// Mean reflectance in [0, 1].
    pub reflectance: f32,
    /// Standard deviation of the per-return reflectance.
    pub spread: f32,
    /// Transmission model.
    pub surface: Surface,
}

impl Material {
    /// An opaque material.
    pub const fn solid(reflectance: f32, spread: f32) -> Self {
        Self {
            reflectance,
            spread,
            surface: Surface::Solid,
        }
    }
}

/// A primitive's geometry, lidar frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Shape {
    /// A box with a vertical axis: footprint centre, half length (along yaw) and half width, yaw as (cos, sin),
    /// and its z range.
    Prism {
        /// Footprint centre x, y.
        c: [f64; 2],
        /// Half length, half width.
        half: [f64; 2],
        /// cos(yaw), sin(yaw).
        rot: [f64; 2],
        /// Bottom and top z.
        z: [f64; 2],
    },
    /// A vertical cylinder.
    Cylinder {
        /// Axis x, y.
        c: [f64; 2],
        /// Radius.
        r: f64,
        /// Bottom and top z.
        z: [f64; 2],
    },
    /// An ellipsoid with one vertical semi-axis, turned by yaw about z.
    Ellipsoid {
        /// Centre.
        c: [f64; 3],
        /// Semi-axes along yaw, across yaw, vertical.
        r: [f64; 3],
        /// cos(yaw), sin(yaw).
        rot: [f64; 2],
    },
}

/// One ray/shape intersection.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Hit {
    /// Ray parameter (= range) where the ray enters.
    pub t_in: f64,
    /// Where it leaves.
    pub t_out: f64,
    /// |cos| of the incidence angle at the entry.
    pub cos_inc: f64,
    /// The entry is on a top or bottom face.
    pub cap: bool,
    /// Entry coordinate along the prism's length axis, from its centre (0 for other shapes).
    pub along: f64,
    /// The entry is on one of the prism's end faces (front or rear, across its length).
    pub end: bool,
}

/// The column (azimuth) part of a vertical-axis intersection: the footprint is crossed for horizontal distances
/// `s` in `[s_in, s_out]`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Span {
    /// Horizontal entry distance (0 when the sensor is inside the footprint).
    pub s_in: f64,
    /// Horizontal exit distance.
    pub s_out: f64,
    /// |cos| between the horizontal ray direction and the entry wall's normal.
    pub wall_cos: f64,
    /// Along-length coordinate at s = 0 and its rate per unit s (prisms).
    pub along0: f64,
    /// Rate of the along-length coordinate per unit of s.
    pub along_rate: f64,
    /// The footprint is entered through an end face of a prism.
    pub end: bool,
}

impl Shape {
    /// A yawed prism from its footprint centre, length, width, yaw and z range.
    pub fn prism(cx: f64, cy: f64, length: f64, width: f64, yaw: f64, z0: f64, z1: f64) -> Self {
        let (s, c) = yaw.sin_cos();
        Shape::Prism {
            c: [cx, cy],
            half: [length / 2.0, width / 2.0],
            rot: [c, s],
            z: [z0, z1],
        }
    }

    /// Bounding circle in the xy plane (centre, radius) and z range, for culling.
    pub fn bounds(&self) -> ([f64; 2], f64, [f64; 2]) {
        match *self {
            Shape::Prism { c, half, z, .. } => (c, half[0].hypot(half[1]), z),
            Shape::Cylinder { c, r, z } => (c, r, z),
            Shape::Ellipsoid { c, r, .. } => {
                ([c[0], c[1]], r[0].max(r[1]), [c[2] - r[2], c[2] + r[2]])
            }
        }
    }

    /// The footprint span of a vertical-axis shape for the horizontal direction `(ux, uy)`; `None` when the
    /// column misses it (or for an ellipsoid, which is not split).
    #[inline]
    pub fn span(&self, ux: f64, uy: f64) -> Option<Span> {
        match *self {
            Shape::Prism { c, half, rot, .. } => {
                // Sensor origin and direction in the box frame.
                let ox = -(rot[0] * c[0] + rot[1] * c[1]);
                let oy = -(-rot[1] * c[0] + rot[0] * c[1]);
                let dx = rot[0] * ux + rot[1] * uy;
                let dy = -rot[1] * ux + rot[0] * uy;
                let (ax0, ax1) = slab(ox, dx, half[0])?;
                let (ay0, ay1) = slab(oy, dy, half[1])?;
                let end = ax0 > ay0;
                let (s_in, wall_cos) = if end {
                    (ax0, dx.abs())
                } else {
                    (ay0, dy.abs())
                };
                let s_out = ax1.min(ay1);
                if s_in > s_out || s_out <= 0.0 {
                    return None;
                }
                Some(Span {
                    s_in: s_in.max(0.0),
                    s_out,
                    wall_cos,
                    along0: ox,
                    along_rate: dx,
                    end,
                })
            }
            Shape::Cylinder { c, r, .. } => {
                let p = ux * c[0] + uy * c[1];
                let d2 = c[0] * c[0] + c[1] * c[1] - p * p;
                let h2 = r * r - d2;
                if h2 < 0.0 {
                    return None;
                }
                let h = h2.sqrt();
                let s_out = p + h;
                if s_out <= 0.0 {
                    return None;
                }
                Some(Span {
                    s_in: (p - h).max(0.0),
                    s_out,
                    wall_cos: h / r,
                    along0: 0.0,
                    along_rate: 0.0,
                    end: false,
                })
            }
            Shape::Ellipsoid { .. } => None,
        }
    }

    /// The z range of a vertical-axis shape.
    #[inline]
    pub fn z_range(&self) -> [f64; 2] {
        match *self {
            Shape::Prism { z, .. } | Shape::Cylinder { z, .. } => z,
            Shape::Ellipsoid { c, r, .. } => [c[2] - r[2], c[2] + r[2]],
        }
    }

    /// Full 3D intersection of the ray with direction `d` (unit) from the origin, for an ellipsoid.
    #[inline]
    pub fn ellipsoid_hit(&self, d: [f64; 3]) -> Option<Hit> {
        let Shape::Ellipsoid { c, r, rot } = *self else {
            return None;
        };
        // Origin and direction in the unit-sphere frame.
        let (ox, oy) = (
            -(rot[0] * c[0] + rot[1] * c[1]),
            -(-rot[1] * c[0] + rot[0] * c[1]),
        );
        let o = [ox / r[0], oy / r[1], -c[2] / r[2]];
        let dl = [
            (rot[0] * d[0] + rot[1] * d[1]) / r[0],
            (-rot[1] * d[0] + rot[0] * d[1]) / r[1],
            d[2] / r[2],
        ];
        let a = dot(dl, dl);
        let b = dot(o, dl);
        let cc = dot(o, o) - 1.0;
        let disc = b * b - a * cc;
        if disc < 0.0 {
            return None;
        }
        let q = disc.sqrt();
        let t_out = (-b + q) / a;
        if t_out <= 0.0 {
            return None;
        }
        let t_in = ((-b - q) / a).max(0.0);
        // Normal of the unit sphere at the entry, mapped back: n ~ S^-1 p_unit.
        let pu = [
            o[0] + t_in * dl[0],
            o[1] + t_in * dl[1],
            o[2] + t_in * dl[2],
        ];
        let n = [pu[0] / r[0], pu[1] / r[1], pu[2] / r[2]];
        let nd = [
            rot[0] * n[0] - rot[1] * n[1],
            rot[1] * n[0] + rot[0] * n[1],
            n[2],
        ];
        let cos_inc = (dot(nd, d) / dot(nd, nd).sqrt().max(1e-12)).abs();
        Some(Hit {
            t_in,
            t_out,
            cos_inc,
            cap: false,
            along: 0.0,
            end: false,
        })
    }
}

/// The vertical part: a ray with `tan_e`, `cos_e` inside a column span of a shape spanning `[z0, z1]`.
#[inline]
pub fn vertical_hit(span: &Span, z: [f64; 2], tan_e: f64, sin_e: f64, cos_e: f64) -> Option<Hit> {
    let (lo, hi) = if tan_e > 1e-12 {
        (z[0] / tan_e, z[1] / tan_e)
    } else if tan_e < -1e-12 {
        (z[1] / tan_e, z[0] / tan_e)
    } else if z[0] <= 0.0 && z[1] >= 0.0 {
        (f64::NEG_INFINITY, f64::INFINITY)
    } else {
        return None;
    };
    let s_in = span.s_in.max(lo);
    let s_out = span.s_out.min(hi);
    if s_in > s_out || s_out <= 0.0 {
        return None;
    }
    let cap = lo > span.s_in;
    let inv = 1.0 / cos_e;
    Some(Hit {
        t_in: s_in * inv,
        t_out: s_out * inv,
        cos_inc: if cap {
            sin_e.abs()
        } else {
            span.wall_cos * cos_e
        },
        cap,
        along: span.along0 + s_in * span.along_rate,
        end: span.end && !cap,
    })
}

#[inline]
fn slab(o: f64, d: f64, half: f64) -> Option<(f64, f64)> {
    if d.abs() < 1e-12 {
        return if o.abs() <= half {
            Some((f64::NEG_INFINITY, f64::INFINITY))
        } else {
            None
        };
    }
    let inv = 1.0 / d;
    let a = (-half - o) * inv;
    let b = (half - o) * inv;
    Some(if a < b { (a, b) } else { (b, a) })
}

#[inline]
fn dot(a: [f64; 3], b: [f64; 3]) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Naive reference: march along the ray in small steps and report the first inside point.
    fn march(inside: impl Fn([f64; 3]) -> bool, d: [f64; 3]) -> Option<f64> {
        let mut t = 0.0;
        while t < 60.0 {
            if inside([t * d[0], t * d[1], t * d[2]]) {
                return Some(t);
            }
            t += 0.001;
        }
        None
    }

    fn dir(e: f64, a: f64) -> [f64; 3] {
        [e.cos() * a.cos(), e.cos() * a.sin(), e.sin()]
    }

    fn column_hit(s: &Shape, e: f64, a: f64) -> Option<f64> {
        let span = s.span(a.cos(), a.sin())?;
        vertical_hit(&span, s.z_range(), e.tan(), e.sin(), e.cos()).map(|h| h.t_in)
    }

    #[test]
    fn prism_matches_ray_marching() {
        let s = Shape::prism(10.0, 2.0, 4.4, 1.8, 0.7, -1.7, -0.3);
        let Shape::Prism { c, half, rot, z } = s else {
            unreachable!()
        };
        let inside = |p: [f64; 3]| {
            let (dx, dy) = (p[0] - c[0], p[1] - c[1]);
            let a = rot[0] * dx + rot[1] * dy;
            let b = -rot[1] * dx + rot[0] * dy;
            a.abs() <= half[0] && b.abs() <= half[1] && p[2] >= z[0] && p[2] <= z[1]
        };
        let mut hits = 0;
        for i in 0..40 {
            for j in 0..30 {
                let a = 0.0 + 0.012 * i as f64;
                let e = -0.25 + 0.01 * j as f64;
                let got = column_hit(&s, e, a);
                let want = march(inside, dir(e, a));
                match (got, want) {
                    (Some(g), Some(w)) => {
                        hits += 1;
                        assert!((g - w).abs() < 0.01, "e {e} a {a}: {g} vs {w}");
                    }
                    (None, None) => {}
                    other => panic!("e {e} a {a}: {other:?}"),
                }
            }
        }
        assert!(hits > 50);
    }

    #[test]
    fn cylinder_and_ellipsoid_match_ray_marching() {
        let cyl = Shape::Cylinder {
            c: [6.0, -1.0],
            r: 0.3,
            z: [-1.7, 3.0],
        };
        let ell = Shape::Ellipsoid {
            c: [8.0, 1.0, 1.0],
            r: [2.0, 1.0, 1.5],
            rot: [0.6f64.cos(), 0.6f64.sin()],
        };
        let in_cyl =
            |p: [f64; 3]| (p[0] - 6.0).hypot(p[1] + 1.0) <= 0.3 && p[2] >= -1.7 && p[2] <= 3.0;
        let in_ell = |p: [f64; 3]| {
            let (dx, dy) = (p[0] - 8.0, p[1] - 1.0);
            let (s, c) = 0.6f64.sin_cos();
            let a = (c * dx + s * dy) / 2.0;
            let b = (-s * dx + c * dy) / 1.0;
            a * a + b * b + ((p[2] - 1.0) / 1.5).powi(2) <= 1.0
        };
        let (mut n_cyl, mut n_ell) = (0, 0);
        for i in 0..50 {
            for j in 0..30 {
                let a = -0.4 + 0.016 * i as f64;
                let e = -0.3 + 0.02 * j as f64;
                let got = column_hit(&cyl, e, a);
                let want = march(in_cyl, dir(e, a));
                assert_eq!(got.is_some(), want.is_some(), "cyl e {e} a {a}");
                if let (Some(g), Some(w)) = (got, want) {
                    n_cyl += 1;
                    assert!((g - w).abs() < 0.01);
                }
                let got = ell.ellipsoid_hit(dir(e, a)).map(|h| h.t_in);
                let want = march(in_ell, dir(e, a));
                assert_eq!(got.is_some(), want.is_some(), "ell e {e} a {a}");
                if let (Some(g), Some(w)) = (got, want) {
                    n_ell += 1;
                    assert!((g - w).abs() < 0.01);
                }
            }
        }
        assert!(n_cyl > 5 && n_ell > 20, "{n_cyl} {n_ell}");
    }

    #[test]
    fn head_on_wall_has_unit_incidence_and_grazing_roof_small() {
        let s = Shape::prism(10.0, 0.0, 2.0, 20.0, 0.0, -2.0, 5.0);
        let span = s.span(1.0, 0.0).unwrap();
        let h = vertical_hit(&span, s.z_range(), 0.0, 0.0, 1.0).unwrap();
        assert!((h.t_in - 9.0).abs() < 1e-12 && (h.cos_inc - 1.0).abs() < 1e-12 && !h.cap);
        let roof = Shape::prism(10.0, 0.0, 8.0, 4.0, 0.0, -2.0, -0.5);
        let span = roof.span(1.0, 0.0).unwrap();
        let e: f64 = -0.08;
        let h = vertical_hit(&span, roof.z_range(), e.tan(), e.sin(), e.cos()).unwrap();
        assert!(h.cap && (h.cos_inc - e.sin().abs()).abs() < 1e-12);
    }
}
