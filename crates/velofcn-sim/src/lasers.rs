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
//! # The HDL-64E S2 table
//!
//! [`HDL64E_S2_LASERS`] is the calibration of a real HDL-64E S2 unit, `64e_s2.1-sztaki.yaml` from the
//! ros-drivers/velodyne repository (`velodyne_pointcloud/params`), BSD licence, (c) its authors; kept unchanged
//! in velofcn-velodyne's `fixtures/calibration/rosdrivers_64e_s2.1-sztaki.yaml` (see that folder's README).
//! Radians were converted to degrees; laser ids are those of the file.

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

/// HDL-64E S2 calibration rows by laser id: rot_deg, vert_deg, vert_offset_m, horiz_offset_m,
/// dist_correction_m (see the module doc for its source and licence).
#[rustfmt::skip]
const S2: [[f64; 5]; 64] = [
    [-7.1559157, -8.7686234, 0.19548199, 0.025999999, 1.5195264],
    [-3.967427, -8.3563347, 0.19601112, -0.025999999, 1.5145139],
    [4.7212691, 2.486347, 0.2096954, 0.025999999, 1.4963768],
    [7.8958368, 2.9771359, 0.21031273, -0.025999999, 1.3771207],
    [-0.64169002, -7.7822719000000005, 0.19674604, 0.025999999, 1.2947885],
    [2.623884, -7.264264100000001, 0.19740747, -0.025999999, 1.4395787],
    [-1.8131849000000002, -10.860783, 0.19277746, 0.025999999, 1.3618773],
    [1.3411983, -10.362929, 0.19342419, -0.025999999, 1.5325716],
    [5.7673278, -6.860538000000001, 0.19792192, 0.025999999, 1.3743323],
    [9.1652756, -6.2594609, 0.19868624, -0.025999999, 1.4969112],
    [4.7631793, -9.8180084, 0.19412971, 0.025999999, 1.434263],
    [7.9426689, -9.3397217, 0.19474705, -0.025999999, 1.5500841],
    [-7.195232900000001, -2.5933869, 0.20331627, 0.025999999, 1.3725992],
    [-3.8482758999999995, -2.0555191, 0.20399239, -0.025999999, 1.3111591],
    [-8.3530884, -5.6685958, 0.19943586, 0.025999999, 1.5360803],
    [-5.0952554, -5.1927018, 0.20003851, -0.025999999, 1.4755449],
    [-0.74519908, -1.587509, 0.20458033, 0.025999999, 1.4410587],
    [2.6336744, -1.15441, 0.20512417, -0.025999999, 1.4434521],
    [-1.8548379999999998, -4.7044559, 0.20065582, 0.025999999, 1.3243448],
    [1.3930181, -4.1689248, 0.20133196, -0.025999999, 1.4565854],
    [5.746419, -0.568941, 0.20585909, 0.025999999, 1.3313776],
    [9.0916338, -0.217594, 0.20630005, -0.025999999, 1.3787535],
    [4.6091719, -3.714313, 0.20190519, 0.025999999, 1.3419412],
    [7.945611499999999, -3.1891811, 0.20256662, -0.025999999, 1.4338304],
    [-7.1650081000000005, 3.5024951, 0.21097416, 0.025999999, 1.4930911],
    [-3.904608, 4.0039558, 0.2116062, -0.025999999, 1.4367653],
    [-8.3260279, 0.50854403, 0.20721134, 0.025999999, 1.5279892],
    [-5.1018195, 0.97694802, 0.20779928, -0.025999999, 1.5077638],
    [-0.69107699, 4.4931631, 0.21222351, 0.025999999, 1.3627797],
    [2.5148804, 4.9700899, 0.21282616, -0.025999999, 1.3749608],
    [-1.8946992, 1.4452220000000002, 0.20838722, 0.025999999, 1.2940709],
    [1.4630644, 1.9717960000000003, 0.20904865, -0.025999999, 1.3907666],
    [-7.626048600000001, -22.727167, 0.10812235, 0.025999999, 1.3461819],
    [-4.1488786, -22.35751, 0.10859233, -0.025999999, 1.2487466],
    [4.7513733, -11.520303, 0.12148494, 0.025999999, 1.5016498],
    [8.0251369, -10.945655, 0.12213274, -0.025999999, 1.2495708],
    [-0.68779838, -21.885101, 0.10918932, 0.025999999, 1.2674536],
    [2.7686412, -21.307959, 0.10991334, -0.025999999, 1.2481956],
    [-2.052953, -24.845081, 0.1053787, 0.025999999, 1.4516722],
    [1.5403103, -24.419271, 0.10593759, -0.025999999, 1.3843004],
    [6.1668367, -20.859316, 0.11047223, 0.025999999, 1.244738],
    [9.621645, -20.119377, 0.11138678, -0.025999999, 1.3284543],
    [4.9340644, -23.853561, 0.10667431, 0.025999999, 1.4055542],
    [8.6081295, -23.183969, 0.10753805, -0.025999999, 1.3529747],
    [-7.4476075, -16.55401, 0.11568009, 0.025999999, 1.240738],
    [-4.0160227, -16.111792, 0.11620087, -0.025999999, 1.5288052],
    [-8.7875204, -19.570175, 0.11205999, 0.025999999, 1.5423979],
    [-5.3164234, -19.184532, 0.11252997, -0.025999999, 1.3086253],
    [-0.6877985, -15.689306000000002, 0.11669625, 0.025999999, 1.340533],
    [2.7199085, -15.177824, 0.11729325, -0.025999999, 1.2994545],
    [-1.9355293999999998, -18.723572, 0.11308886, 0.025999999, 1.4499763],
    [1.4515518, -18.217821000000004, 0.11369856, -0.025999999, 1.3516956],
    [6.0057297, -14.598064000000003, 0.11796646, 0.025999999, 1.2374236],
    [9.3459244, -14.081364, 0.11856346, -0.025999999, 1.3730562],
    [4.804235, -17.762243, 0.11424475, 0.025999999, 1.4445888],
    [8.2360468, -17.111965, 0.11501958, -0.025999999, 1.3861449],
    [-7.300587200000001, -10.538668, 0.12259002, 0.025999999, 1.4635341],
    [-3.9265539999999994, -9.9943476, 0.12319972, -0.025999999, 1.3715826],
    [-8.578989, -13.407262, 0.11933828, 0.025999999, 1.4644832],
    [-5.1414781, -12.974276000000001, 0.11983367, -0.025999999, 1.3074548],
    [-0.67333692, -9.6190624, 0.12361888, 0.025999999, 1.4378391],
    [2.5721638, -9.0717077, 0.12422858, -0.025999999, 1.3585466],
    [-1.9503998, -12.416959, 0.12046877, 0.025999999, 1.4478067],
    [1.4242532, -12.070212, 0.12086253, -0.025999999, 1.4329738],
];

/// The 64 lasers of the real HDL-64E S2 unit of the module doc, by laser id.
pub const HDL64E_S2_LASERS: [LaserGeometry; 64] = {
    let mut out = [LaserGeometry::ideal(0, 0.0); 64];
    let mut i = 0;
    while i < 64 {
        let [
            rot_deg,
            vert_deg,
            vert_offset_m,
            horiz_offset_m,
            dist_correction_m,
        ] = S2[i];
        out[i] = LaserGeometry {
            id: i as u8,
            rot_deg,
            vert_deg,
            vert_offset_m,
            horiz_offset_m,
            dist_correction_m,
        };
        i += 1;
    }
    out
};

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
