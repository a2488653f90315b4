//! Per-laser geometry of a spinning lidar: each laser's azimuth and elevation corrections, the offset of its
//! origin from the sensor origin and its distance bias, in the ros-drivers `velodyne_pointcloud` model.
//!
//! # The ray of a laser
//!
//! A firing happens at encoder azimuth `a` (radians, counter-clockwise from x forward, the simulator's
//! convention; Velodyne's azimuth `A = -a` turns clockwise). Laser `l` then points at azimuth
//! `phi = a + rot` (Velodyne: `A - rot_correction`) and elevation `v = vert`; with `u = (cos phi, sin phi)`,
//! its ray starts at
//!
//! ```text
//! O = vert_offset * (-sin v * u, cos v) + horiz_offset * (-u_y, u_x, 0)
//! ```
//!
//! and runs along the unit direction `D = (cos v * u, sin v)`. A return at true range `r` along the ray (from
//! `O`) is the point `O + r D`, and the sensor reports the raw count `round((r - dist_correction) / 2 mm)`.
//! This is exactly ros-drivers' `RawData::unpack` (velofcn-velodyne's decoder) solved for the ray, with
//! x forward, y left, z up: decoding the raw count gives the point back to within half the 2 mm unit.
//!
//! Not modelled: the two-point (x/y) distance correction of the HDL-64E calibrations
//! (`dist_correction_x/y`), a range-dependent refinement of the distance bias that a decoder applying it
//! moves points by up to a few centimetres; the intensity corrections (focal distance and slope); and the
//! time between the lasers of a firing (the 32 lasers of a block fire together, as the decoder assumes).
//!
//! # The calibration tables
//!
//! [`HDL64E_S2_LASERS`] and [`HDL64E_KITTI_LASERS`] are real units' calibrations ([`crate::calibrations`]).
//! The simulator's default is the second, whose elevations are KITTI's sensor's.

pub use crate::calibrations::{HDL64E_KITTI_LASERS, HDL64E_S2_LASERS};
use crate::error::SimError;
use crate::ground::Ground;
use crate::shape::Shape;
use serde::{Deserialize, Serialize};

/// One laser's geometry (ros-drivers calibration fields, degrees and metres).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LaserGeometry {
    /// Laser id as the packet orders returns (0..64): ids 0-31 fire in the upper block, 32-63 in the lower one.
    pub id: u8,
    /// Rotational correction, degrees: the laser points at Velodyne azimuth `A - rot_deg` (clockwise), that is
    /// counter-clockwise `a + rot_deg` in the simulator's frame.
    pub rot_deg: f64,
    /// Elevation (vertical correction), degrees.
    pub vert_deg: f64,
    /// Offset of the ray's origin perpendicular to the beam in its vertical plane (mostly up), metres.
    #[serde(default)]
    pub vert_offset_m: f64,
    /// Offset of the ray's origin to the left of the beam, horizontal, metres.
    #[serde(default)]
    pub horiz_offset_m: f64,
    /// Distance bias: the sensor reports `true range - dist_correction_m`, metres.
    #[serde(default)]
    pub dist_correction_m: f64,
}

/// The packet's distance unit (HDL-64E), metres.
pub const DISTANCE_UNIT_M: f64 = 0.002;

impl LaserGeometry {
    /// An ideal laser: elevation only, from the sensor origin.
    pub const fn ideal(id: u8, vert_deg: f64) -> Self {
        Self {
            id,
            rot_deg: 0.0,
            vert_deg,
            vert_offset_m: 0.0,
            horiz_offset_m: 0.0,
            dist_correction_m: 0.0,
        }
    }

    /// The ray of this laser at encoder azimuth `a` (radians, counter-clockwise): origin and unit direction,
    /// the formula of the module doc.
    pub fn ray(&self, a: f64) -> ([f64; 3], [f64; 3]) {
        let (sv, cv) = self.vert_deg.to_radians().sin_cos();
        let (s, c) = (a + self.rot_deg.to_radians()).sin_cos();
        ray_from(self.vert_offset_m, self.horiz_offset_m, [c, s], sv, cv)
    }
}

/// Origin and direction of a ray with offsets `vo`, `ho`, horizontal direction `u` and elevation sine/cosine.
#[inline]
pub(crate) fn ray_from(vo: f64, ho: f64, u: [f64; 2], sv: f64, cv: f64) -> ([f64; 3], [f64; 3]) {
    let along = -vo * sv;
    (
        [along * u[0] - ho * u[1], along * u[1] + ho * u[0], vo * cv],
        [cv * u[0], cv * u[1], sv],
    )
}

/// The lasers of an ideal sensor with these elevations (degrees, ascending): ids from the top down, so with 64
/// lasers ids 0-31 are the 32 highest (the upper block) and 32-63 the 32 lowest, as velofcn-velodyne's
/// `ideal::hdl64_calibration` numbers them.
pub fn ideal_lasers(elevations_deg: &[f64]) -> Vec<LaserGeometry> {
    let n = elevations_deg.len();
    (0..n)
        .map(|id| LaserGeometry::ideal(id as u8, elevations_deg[n - 1 - id]))
        .collect()
}

/// Encoder azimuth of column `c` of `n`, in the packet's 0.01-degree units (Velodyne's clockwise azimuth):
/// column `c` is centred at `-180 + (c + 0.5) * 360 / n` degrees counter-clockwise, rounded to the unit.
pub fn column_encoder_azimuth(c: usize, n: usize) -> u16 {
    let deg = 180.0 - (c as f64 + 0.5) * 360.0 / n.max(1) as f64;
    ((deg * 100.0).round().rem_euclid(36000.0) as u32 % 36000) as u16
}

/// The simulator's azimuth (radians, counter-clockwise, in `[-pi, pi)`) of an encoder azimuth in 0.01 deg.
pub fn encoder_to_azimuth(units: u16) -> f64 {
    let a = -(f64::from(units) / 100.0).to_radians();
    if a < -std::f64::consts::PI {
        a + std::f64::consts::TAU
    } else {
        a
    }
}

/// Checks a per-laser geometry: 1 to 64 lasers, unique ids below 64, finite values, elevations within
/// +-89 degrees, rotational corrections within +-30 degrees, origin offsets within 1 m and distance
/// corrections in `[0, 10)` m.
pub(crate) fn validate(lasers: &[LaserGeometry]) -> Result<(), SimError> {
    let bad = |reason: &str| {
        Err(SimError::InvalidConfig {
            field: "sensor.lasers",
            reason: reason.to_string(),
        })
    };
    if lasers.is_empty() || lasers.len() > 64 {
        return bad("needs 1 to 64 lasers");
    }
    let mut seen = 0u64;
    for l in lasers {
        if l.id >= 64 || seen >> l.id & 1 == 1 {
            return bad("laser ids must be unique and below 64");
        }
        seen |= 1 << l.id;
        let ok = l.vert_deg.abs() < 89.0
            && l.rot_deg.abs() <= 30.0
            && l.vert_offset_m.abs() < 1.0
            && l.horiz_offset_m.abs() < 1.0
            && (0.0..10.0).contains(&l.dist_correction_m);
        if !ok {
            return bad(
                "needs |vert_deg| < 89, |rot_deg| <= 30, offsets within 1 m, dist_correction_m in [0, 10)",
            );
        }
    }
    Ok(())
}

/// `shape` seen from `o`: translated by `-o`, so that a ray from `o` is a ray from the origin.
#[inline]
pub fn shifted(shape: &Shape, o: [f64; 3]) -> Shape {
    match *shape {
        Shape::Prism { c, half, rot, z } => Shape::Prism {
            c: [c[0] - o[0], c[1] - o[1]],
            half,
            rot,
            z: [z[0] - o[2], z[1] - o[2]],
        },
        Shape::Cylinder { c, r, z } => Shape::Cylinder {
            c: [c[0] - o[0], c[1] - o[1]],
            r,
            z: [z[0] - o[2], z[1] - o[2]],
        },
        Shape::Ellipsoid { c, r, rot } => Shape::Ellipsoid {
            c: [c[0] - o[0], c[1] - o[1], c[2] - o[2]],
            r,
            rot,
        },
    }
}

/// `ground` seen from `o` (translated by `-o`): the plane's constant, the waves' phases and the road move.
#[inline]
pub(crate) fn shifted_ground(ground: &Ground, o: [f64; 3]) -> Ground {
    let mut g = *ground;
    g.base += g.slope[0] * o[0] + g.slope[1] * o[1] - o[2];
    for w in &mut g.waves {
        w[3] += w[0] * o[0] + w[1] * o[1];
    }
    g.road.origin = [g.road.origin[0] - o[0], g.road.origin[1] - o[1]];
    g
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::ground::Road;

    /// ros-drivers' `RawData::unpack` (no two-point correction) in f64: the point of a laser at Velodyne
    /// azimuth `az_deg` (clockwise) and corrected distance `d`, turned to x forward, y left, z up.
    fn unpack(g: &LaserGeometry, az_deg: f64, d: f64) -> [f64; 3] {
        let (sv, cv) = g.vert_deg.to_radians().sin_cos();
        let (sa, ca) = (az_deg - g.rot_deg).to_radians().sin_cos();
        let (vo, ho) = (g.vert_offset_m, g.horiz_offset_m);
        let xy = d * cv - vo * sv;
        let (sx, sy) = (xy * sa - ho * ca, xy * ca + ho * sa);
        [sy, -sx, d * sv + vo * cv]
    }

    #[test]
    fn rays_are_the_decoders_geometry() {
        for g in HDL64E_S2_LASERS.iter().step_by(5) {
            for units in [0u16, 1234, 17999, 18000, 27001, 35999] {
                let a = encoder_to_azimuth(units);
                assert!((-std::f64::consts::PI..std::f64::consts::PI).contains(&a));
                let (o, d) = g.ray(a);
                assert!((d.iter().map(|v| v * v).sum::<f64>() - 1.0).abs() < 1e-12);
                for r in [2.0, 17.3, 110.0] {
                    let want = unpack(g, f64::from(units) / 100.0, r);
                    for k in 0..3 {
                        assert!(
                            (o[k] + r * d[k] - want[k]).abs() < 1e-9,
                            "{g:?} {units} {r}"
                        );
                    }
                }
            }
        }
    }

    #[test]
    fn ideal_ids_run_from_the_top_and_columns_round_to_the_unit() {
        let l = ideal_lasers(&[-2.0, -1.0, 0.5]);
        assert_eq!(
            l.iter().map(|g| (g.id, g.vert_deg)).collect::<Vec<_>>(),
            [(0, 0.5), (1, -1.0), (2, -2.0)]
        );
        assert_eq!(column_encoder_azimuth(0, 4), 13500);
        assert_eq!(column_encoder_azimuth(3, 4), 22500);
        assert_eq!(column_encoder_azimuth(1, 2), 27000);
        // Column c of n sits within half a unit of -180 + (c + 0.5) * 360 / n degrees counter-clockwise.
        let n = 2083;
        for c in [0, 1, 1041, 2082] {
            let a = encoder_to_azimuth(column_encoder_azimuth(c, n)).to_degrees();
            let want = -180.0 + (c as f64 + 0.5) * 360.0 / n as f64;
            assert!((a - want).abs() <= 0.005 + 1e-9, "{c}: {a} vs {want}");
        }
    }

    #[test]
    fn shifted_shapes_and_ground_are_the_same_surfaces() {
        let road = Road {
            origin: [1.0, -2.0],
            dir: [0.8, 0.6],
            half_width: 6.0,
            lane_width: 3.5,
        };
        let waves = [[0.3, 0.1, 0.03, 0.5], [0.05, 0.2, 0.02, 1.0]];
        let g = Ground::new(1.73, [0.01, -0.005], waves, road);
        let o = [0.03, -0.02, 0.2];
        let s = shifted_ground(&g, o);
        for (x, y) in [(0.0, 0.0), (10.0, 3.0), (-25.0, 40.0)] {
            assert!((s.height(x - o[0], y - o[1]) - (g.height(x, y) - o[2])).abs() < 1e-12);
            assert_eq!(
                s.material_at(x - o[0], y - o[1]),
                g.material_at(x, y),
                "{x} {y}"
            );
        }
        // A downward ray from o meets the original ground where the shifted ground says.
        let (sv, cv) = (-0.1f64).sin_cos();
        let u = [0.6, 0.8];
        let (t, _) = s.hit(u, sv, cv).unwrap();
        let p = [o[0] + t * cv * u[0], o[1] + t * cv * u[1], o[2] + t * sv];
        assert!((p[2] - g.height(p[0], p[1])).abs() < 0.005);
        // A prism seen from o: the ray from o enters where the unshifted box's face is.
        let b = Shape::prism(10.0, 0.0, 2.0, 2.0, 0.0, -1.0, 1.0);
        let sb = shifted(&b, o);
        let span = sb.span(1.0, 0.0).unwrap();
        assert!((span.s_in + o[0] - 9.0).abs() < 1e-12);
        assert_eq!(sb.z_range(), [-1.2, 0.8]);
    }

    #[test]
    fn bad_geometries_are_refused() {
        assert!(validate(&HDL64E_S2_LASERS).is_ok());
        assert!(validate(&[]).is_err());
        let mut l = HDL64E_S2_LASERS.to_vec();
        l[10].id = 64;
        assert!(validate(&l).is_err());
        let mut l = HDL64E_S2_LASERS.to_vec();
        l[1].dist_correction_m = -0.1;
        assert!(validate(&l).is_err());
        let mut l = HDL64E_S2_LASERS.to_vec();
        l[1].vert_offset_m = f64::INFINITY;
        assert!(validate(&l).is_err());
    }
}
