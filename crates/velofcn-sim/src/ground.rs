//! The ground: a gently sloped plane with a low undulation, a straight road with lane markings, and a kerb step
//! up to the pavement on each side of the road.

use crate::shape::Material;

/// Asphalt.
pub const ASPHALT: Material = Material::solid(0.32, 0.08);
/// Painted lane markings (retro-reflective beads).
pub const MARKING: Material = Material::solid(0.62, 0.1);
/// Pavement and verge beyond the road.
pub const VERGE: Material = Material::solid(0.36, 0.14);
/// The kerb stone's face (concrete or granite).
pub const KERB: Material = Material::solid(0.4, 0.1);
/// Half-width of the band around the road edge whose ground material is [`KERB`] (the kerb face is hit exactly
/// at the edge), metres.
const KERB_BAND: f64 = 0.02;

/// A straight road on the ground.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Road {
    /// A point of the centre line (x, y).
    pub origin: [f64; 2],
    /// Unit direction of the centre line.
    pub dir: [f64; 2],
    /// Half the paved width, metres.
    pub half_width: f64,
    /// Lane width, metres (markings every lane, dashed).
    pub lane_width: f64,
}

impl Road {
    /// (along, across) coordinates of a point: distance along the centre line and signed offset to its left.
    pub fn local(&self, x: f64, y: f64) -> (f64, f64) {
        let (dx, dy) = (x - self.origin[0], y - self.origin[1]);
        (
            dx * self.dir[0] + dy * self.dir[1],
            -dx * self.dir[1] + dy * self.dir[0],
        )
    }

    /// The world point at (along, across).
    pub fn world(&self, along: f64, across: f64) -> [f64; 2] {
        [
            self.origin[0] + along * self.dir[0] - across * self.dir[1],
            self.origin[1] + along * self.dir[1] + across * self.dir[0],
        ]
    }

    /// Heading of the road, radians.
    pub fn heading(&self) -> f64 {
        self.dir[1].atan2(self.dir[0])
    }
}

/// The ground surface `z(x, y) = base + sx x + sy y + sum_i a_i sin(kx_i x + ky_i y + phi_i)`, raised by the
/// side's kerb height beyond the road's edges (the pavement).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Ground {
    /// Constant term, chosen so that z(0, 0) = -sensor height.
    pub base: f64,
    /// Slopes along x and y.
    pub slope: [f64; 2],
    /// Undulation waves: kx, ky (rad/m), amplitude (m), phase.
    pub waves: [[f64; 4]; 2],
    /// The road.
    pub road: Road,
    /// Kerb heights (the pavement above the road), metres: right side (negative across), left side.
    pub kerb: [f64; 2],
}

impl Ground {
    /// A ground with the sensor `height` metres above the point under it.
    pub fn new(height: f64, slope: [f64; 2], waves: [[f64; 4]; 2], road: Road) -> Self {
        let mut g = Self {
            base: 0.0,
            slope,
            waves,
            road,
            kerb: [0.0; 2],
        };
        g.base = -height - g.undulation(0.0, 0.0);
        g
    }

    /// The same ground with kerbs of `kerb` metres (right, left; each at least 0) at the road's edges. The
    /// sensor, on the road, stays at its height.
    pub fn with_kerb(mut self, kerb: [f64; 2]) -> Self {
        self.kerb = [kerb[0].max(0.0), kerb[1].max(0.0)];
        self
    }

    /// The kerb step at signed offset `across` from the centre line: 0 on the road, the side's kerb beyond.
    #[inline]
    fn step(&self, across: f64) -> f64 {
        if across > self.road.half_width {
            self.kerb[1]
        } else if across < -self.road.half_width {
            self.kerb[0]
        } else {
            0.0
        }
    }

    #[inline]
    fn undulation(&self, x: f64, y: f64) -> f64 {
        self.waves
            .iter()
            .map(|w| w[2] * (w[0] * x + w[1] * y + w[3]).sin())
            .sum()
    }

    /// Ground height at (x, y).
    #[inline]
    pub fn height(&self, x: f64, y: f64) -> f64 {
        self.base
            + self.slope[0] * x
            + self.slope[1] * y
            + self.undulation(x, y)
            + self.step(self.road.local(x, y).1)
    }

    /// Range at which the ray (unit horizontal direction `u`, elevation sine/cosine) meets the ground, and the
    /// |cos| of incidence; `None` when it never comes down to it. The plane hit is refined by one Newton step on
    /// the undulation (its slope is tiny, so one step leaves millimetres). A ray whose road-level hit lies beyond
    /// a kerb meets the raised pavement instead, or the kerb's vertical face where the raised hit is still over
    /// the road (the sensor is on the road, so a ray crosses each edge at most once).
    #[inline]
    pub fn hit(&self, u: [f64; 2], sin_e: f64, cos_e: f64) -> Option<(f64, f64)> {
        let g = self.slope[0] * u[0] + self.slope[1] * u[1];
        let denom = sin_e - cos_e * g;
        if denom > -1e-6 {
            return None;
        }
        let n2 = 1.0 + self.slope[0] * self.slope[0] + self.slope[1] * self.slope[1];
        // Incidence against the plane's normal (-sx, -sy, 1).
        let cos_plane = (-denom / n2.sqrt()).abs();
        let t = self.plane_hit(u, cos_e, denom, 0.0)?;
        let (_, across) = self.road.local(t * cos_e * u[0], t * cos_e * u[1]);
        let k = self.step(across);
        if k <= 0.0 {
            return Some((t, cos_plane));
        }
        // Beyond the kerb: the pavement, or the kerb face if the ray comes down onto the road side first.
        if let Some(tp) = self.plane_hit(u, cos_e, denom, k) {
            let (_, ap) = self.road.local(tp * cos_e * u[0], tp * cos_e * u[1]);
            if ap.abs() > self.road.half_width {
                return Some((tp, cos_plane));
            }
        }
        // Where the ray's column crosses the edge line across = +-half_width.
        let (_, a0) = self.road.local(0.0, 0.0);
        let rate = -u[0] * self.road.dir[1] + u[1] * self.road.dir[0];
        let edge = self.road.half_width * across.signum();
        let s = (edge - a0) / rate;
        if !(s > 0.0 && s.is_finite()) {
            return Some((t, cos_plane));
        }
        Some((s / cos_e, (rate * cos_e).abs()))
    }

    /// The hit with the ground raised by `lift`, by the plane and one Newton step on the undulation.
    #[inline]
    fn plane_hit(&self, u: [f64; 2], cos_e: f64, denom: f64, lift: f64) -> Option<f64> {
        let mut t = (self.base + lift) / denom;
        if t <= 0.0 {
            return None;
        }
        let s = t * cos_e;
        t += self.undulation(s * u[0], s * u[1]) / denom;
        (t > 0.0).then_some(t)
    }

    /// The ground material at (x, y): asphalt on the road, dashed markings between lanes and solid ones at the
    /// edges, verge beyond.
    pub fn material_at(&self, x: f64, y: f64) -> &'static Material {
        let (along, across) = self.road.local(x, y);
        let a = across.abs();
        let side_kerb = self.kerb[usize::from(across > 0.0)];
        if (a - self.road.half_width).abs() < KERB_BAND && side_kerb > 0.0 {
            return &KERB;
        }
        if a > self.road.half_width {
            return &VERGE;
        }
        if (self.road.half_width - a) < 0.15 {
            return &MARKING;
        }
        let lane = (across + self.road.half_width) / self.road.lane_width;
        let frac = lane - lane.round();
        if lane.round() > 0.5
            && (frac * self.road.lane_width).abs() < 0.07
            && along.rem_euclid(9.0) < 3.0
        {
            return &MARKING;
        }
        &ASPHALT
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn ground() -> Ground {
        let road = Road {
            origin: [0.0, 1.0],
            dir: [1.0, 0.0],
            half_width: 7.0,
            lane_width: 3.5,
        };
        Ground::new(
            1.73,
            [0.01, -0.015],
            [[0.05, 0.02, 0.04, 0.3], [-0.01, 0.09, 0.02, 1.0]],
            road,
        )
    }

    #[test]
    fn sensor_sits_at_its_height_and_hits_lie_on_the_surface() {
        let g = ground();
        assert!((g.height(0.0, 0.0) + 1.73).abs() < 1e-12);
        for k in 0..40 {
            let a = k as f64 * 0.157;
            let e = -0.02 - 0.01 * (k % 20) as f64;
            let u = [a.cos(), a.sin()];
            let (t, cos) = g.hit(u, e.sin(), e.cos()).unwrap();
            let p = [t * e.cos() * u[0], t * e.cos() * u[1], t * e.sin()];
            assert!((p[2] - g.height(p[0], p[1])).abs() < 0.005, "k {k}: t {t}");
            assert!(cos > 0.0 && cos <= 1.0);
        }
        // Rays at or above the horizon never meet a gently sloped ground ahead within reason.
        assert!(g.hit([1.0, 0.0], 0.05f64.sin(), 0.05f64.cos()).is_none());
    }

    #[test]
    fn kerbs_raise_the_pavement_and_rays_meet_the_top_or_the_face() {
        let g = ground().with_kerb([0.12, 0.16]);
        assert!(
            (g.height(0.0, 0.0) + 1.73).abs() < 1e-12,
            "the sensor is on the road"
        );
        for (y, k) in [(1.0 + 7.5, 0.16), (1.0 - 7.5, 0.12)] {
            let step = g.height(5.0, y) - ground().height(5.0, y);
            assert!((step - k).abs() < 1e-12 && (0.08..=0.18).contains(&step));
        }
        let (mut tops, mut faces) = (0, 0);
        for k in 0..400 {
            let a = k as f64 * 0.0157;
            let e = -0.03 - 0.002 * (k % 60) as f64;
            let u = [a.cos(), a.sin()];
            let (t, cos) = g.hit(u, e.sin(), e.cos()).unwrap();
            assert!(cos > 0.0 && cos <= 1.0);
            let p = [t * e.cos() * u[0], t * e.cos() * u[1], t * e.sin()];
            let (_, across) = g.road.local(p[0], p[1]);
            if (across.abs() - 7.0).abs() < 1e-6 {
                // On the face: between the road and the pavement.
                faces += 1;
                let road = ground().height(p[0], p[1]);
                let top = road + g.kerb[usize::from(across > 0.0)];
                assert!(p[2] >= road - 0.005 && p[2] <= top + 0.005, "k {k}: {p:?}");
                assert_eq!(g.material_at(p[0], p[1]), &KERB);
            } else {
                tops += usize::from(across.abs() > 7.0);
                assert!((p[2] - g.height(p[0], p[1])).abs() < 0.005, "k {k}: {p:?}");
            }
        }
        assert!(
            tops > 50 && faces > 3,
            "{tops} pavement hits, {faces} kerb face hits"
        );
    }

    #[test]
    fn markings_and_verge_are_where_the_road_says() {
        let g = ground();
        assert_eq!(g.material_at(5.0, 1.0 + 7.9), &VERGE);
        assert_eq!(g.material_at(5.0, 1.0 - 6.95), &MARKING);
        assert_eq!(g.material_at(5.0, 1.0 + 1.7), &ASPHALT);
    }
}
