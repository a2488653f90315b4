//! Simulator settings (serde, every field defaulted, unknown keys rejected).

use serde::{Deserialize, Serialize};

use crate::lasers::{HDL64E_KITTI_LASERS, LaserGeometry, ideal_lasers};
use crate::shape::{Shape, vertical_hit};

/// Per-laser elevations of a real HDL-64E S2 unit, degrees, ascending (from the sensor facts sheet).
pub const HDL64E_ELEVATIONS_DEG: [f64; 64] = [
    -24.71, -24.28, -23.76, -23.25, -22.74, -22.23, -21.71, -21.20, -20.69, -20.18, -19.67, -19.16,
    -18.56, -18.14, -17.63, -17.12, -16.62, -16.11, -15.60, -15.09, -14.58, -14.07, -13.56, -13.05,
    -12.54, -12.03, -11.51, -11.00, -10.49, -9.98, -9.46, -8.95, -8.52, -8.18, -7.84, -7.50, -7.16,
    -6.82, -6.48, -6.14, -5.80, -5.46, -5.12, -4.78, -4.44, -4.10, -3.76, -3.42, -3.08, -2.74,
    -2.40, -2.06, -1.72, -1.38, -1.04, -0.70, -0.36, -0.02, 0.32, 0.66, 1.00, 1.34, 1.68, 2.02,
];

/// Everything the simulator can be told. `SimConfig::default()` is a KITTI-like HDL-64E street scene.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SimConfig {
    /// The lidar and its return model.
    pub sensor: SensorConfig,
    /// What the scenes contain.
    pub scene: SceneConfig,
    /// How ground truth is written.
    pub labels: LabelConfig,
}

/// The spinning lidar.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SensorConfig {
    /// Laser elevations, degrees, ascending.
    pub elevations_deg: Vec<f64>,
    /// Firings per laser per turn (10 Hz HDL-64E: about 2083, an azimuth step of 0.1728 degrees).
    pub firings_per_turn: usize,
    /// Height of the sensor origin above the ground under it, metres (KITTI: 1.73).
    pub height: f64,
    /// No return beyond this range, metres.
    pub max_range: f64,
    /// Standard deviation of the range noise along the ray, metres.
    pub range_noise_sd: f64,
    /// Probability that a return is lost whatever the surface.
    pub dropout: f64,
    /// Range at which a white (reflectance 1) surface seen head-on falls to the detection threshold, metres.
    /// The received signal is `reflectance * cos(incidence)^0.5 * (detect_range / range)^2`.
    pub detect_range: f64,
    /// Log-normal spread (sigma of the log) of the received signal, which makes the detection edge soft.
    pub signal_noise: f64,
    /// The ego vehicle's body under the sensor, which blocks the rays that meet it (no return: the real scans'
    /// empty band at the bottom of the point map). `None`: nothing blocks.
    pub ego_body: Option<EgoBody>,
    /// Per-laser geometry: each laser's azimuth and elevation corrections, the offset of its origin and its
    /// distance bias ([`crate::lasers`]). The default is a real HDL-64E's with KITTI's elevations
    /// ([`HDL64E_KITTI_LASERS`]), with `elevations_deg` their elevations, ascending; the two must agree. `None`
    /// or an empty list (`lasers = []` in a file): an ideal sensor, one laser at each of `elevations_deg`, all
    /// from the origin ([`SensorConfig::ideal`]).
    pub lasers: Option<Vec<LaserGeometry>>,
}

/// An axis-aligned box in the sensor frame (x forward, y left, z up, metres; the sensor at the origin), the part
/// of the ego vehicle that the lowest lasers meet.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct EgoBody {
    /// The corner with the smallest x, y and z.
    pub min: [f64; 3],
    /// The corner with the largest x, y and z.
    pub max: [f64; 3],
}

impl EgoBody {
    /// KITTI's car under its HDL-64E, fitted to the lowest laser seen in 33 real scans (13 training, 20 testing):
    /// about -20.1 degrees straight ahead (the hood ends 2.0 m ahead, 0.75 m below the sensor), -17.7 degrees
    /// behind (the trunk ends 2.3 m behind) and none blocked to the sides (the body is 1.8 m wide). The default
    /// lasers' origins sit 0.11-0.21 m above the sensor origin (the S2.1's offsets), which moves the lowest return
    /// ahead below the fitted -20.1 degrees (about -21.4 with the S2.1's own table); raising the hood by 0.11 m
    /// to match deepened the shadow over the other columns (`velofcn realism`: 5.2 rows from the real one instead
    /// of 2.9, with that table), so the fit is kept.
    pub const KITTI: EgoBody = EgoBody {
        min: [-2.3, -0.9, -1.5],
        max: [2.04, 0.9, -0.75],
    };

    /// The body as the caster's own shape: an unrotated prism.
    pub fn shape(&self) -> Shape {
        let (lo, hi) = (self.min, self.max);
        Shape::prism(
            (lo[0] + hi[0]) / 2.0,
            (lo[1] + hi[1]) / 2.0,
            hi[0] - lo[0],
            hi[1] - lo[1],
            0.0,
            lo[2],
            hi[2],
        )
    }

    /// Whether the ray from the origin along `dir` meets the body, by the caster's own column and laser tests
    /// ([`Shape::span`], [`vertical_hit`]). No laser fires straight up or down, so a vertical ray never does.
    pub fn blocks(&self, dir: [f64; 3]) -> bool {
        let h = dir[0].hypot(dir[1]);
        if h < 1e-12 {
            return false;
        }
        let n = h.hypot(dir[2]);
        let shape = self.shape();
        shape
            .span(dir[0] / h, dir[1] / h)
            .and_then(|s| vertical_hit(&s, shape.z_range(), dir[2] / h, dir[2] / n, h / n))
            .is_some()
    }

    /// Whether the ray from `origin` (sensor frame) along `dir` meets the body: [`EgoBody::blocks`] of the box
    /// seen from `origin`.
    pub fn blocks_from(&self, origin: [f64; 3], dir: [f64; 3]) -> bool {
        let shift = |p: [f64; 3]| [p[0] - origin[0], p[1] - origin[1], p[2] - origin[2]];
        EgoBody {
            min: shift(self.min),
            max: shift(self.max),
        }
        .blocks(dir)
    }
}

impl Default for SensorConfig {
    fn default() -> Self {
        Self {
            firings_per_turn: 2083,
            height: 1.73,
            max_range: 120.0,
            range_noise_sd: 0.02,
            dropout: 0.02,
            detect_range: 210.0,
            signal_noise: 0.35,
            ego_body: Some(EgoBody::KITTI),
            lasers: Some(HDL64E_KITTI_LASERS.to_vec()),
            elevations_deg: elevations_of(&HDL64E_KITTI_LASERS),
        }
    }
}

/// The elevations of `lasers`, degrees, ascending.
pub fn elevations_of(lasers: &[LaserGeometry]) -> Vec<f64> {
    let mut e: Vec<f64> = lasers.iter().map(|l| l.vert_deg).collect();
    e.sort_by(f64::total_cmp);
    e
}

impl SensorConfig {
    /// The default sensor made ideal: the 64 lasers at [`HDL64E_ELEVATIONS_DEG`] (the sensor facts sheet), all
    /// from the origin, on the column grid, with no corrections.
    pub fn ideal() -> Self {
        Self {
            elevations_deg: HDL64E_ELEVATIONS_DEG.to_vec(),
            lasers: None,
            ..Self::default()
        }
    }

    /// Whether the lasers have their own geometry (a non-empty `lasers`).
    pub fn is_calibrated(&self) -> bool {
        self.lasers.as_ref().is_some_and(|l| !l.is_empty())
    }

    /// The lasers the caster fires: `lasers`, or for an ideal sensor [`ideal_lasers`] of `elevations_deg`.
    pub fn laser_geometry(&self) -> Vec<LaserGeometry> {
        match &self.lasers {
            Some(l) if !l.is_empty() => l.clone(),
            _ => ideal_lasers(&self.elevations_deg),
        }
    }
}

/// Scene content.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SceneConfig {
    /// Most vehicles (cars, vans, trucks) placed in the camera's field, 5-60 m ahead.
    pub max_front_vehicles: usize,
    /// Most vehicles placed elsewhere around the sensor (not labelled when outside the camera's field).
    pub max_other_vehicles: usize,
    /// Nearest and farthest distance of a front vehicle, metres.
    pub vehicle_range: [f64; 2],
    /// Fraction of vehicles that are vans.
    pub van_fraction: f64,
    /// Fraction of vehicles that are trucks.
    pub truck_fraction: f64,
    /// Most pedestrians.
    pub max_pedestrians: usize,
    /// Most cyclists.
    pub max_cyclists: usize,
    /// Most poles (lamps, signs).
    pub max_poles: usize,
    /// Most trees and bushes.
    pub max_vegetation: usize,
    /// Probability that a side of the street is lined with buildings or walls.
    pub building_probability: f64,
    /// Largest ground slope (rise over run) in each direction.
    pub max_slope: f64,
    /// Amplitude of the gentle ground undulation, metres.
    pub undulation: f64,
    /// Probability that a side of the street has a row of parked cars along the kerb.
    pub parked_row_probability: f64,
    /// Probability that a parked row is angled or perpendicular (in a wider bay) instead of parallel.
    pub angled_row_probability: f64,
    /// Range of a row's occupancy: the probability that each space of the row holds a car.
    pub parked_occupancy: [f64; 2],
    /// Range of the gap between neighbouring parked cars of a row, metres (bumper to bumper, or side to side
    /// in angled rows).
    pub parked_gap: [f64; 2],
    /// Probability that a parallel-parked car has a second car double-parked beside it, in the lane.
    pub double_parked_probability: f64,
    /// Probability that a side of the street has a kerb step up to the pavement.
    pub kerb_probability: f64,
    /// Range of the kerb height, metres.
    pub kerb_height: [f64; 2],
    /// Range of the pavement width beyond the kerb, metres.
    pub sidewalk_width: [f64; 2],
    /// Probability that a side of the street has hedges (rows of foliage blobs) along the kerb or the back of
    /// the pavement.
    pub hedge_probability: f64,
    /// Probability that a side of the street has fences (boards or wire mesh on posts) behind the pavement.
    pub fence_probability: f64,
    /// Range of the facades' distance from the road's centre line, metres (sides with a parking lot add 14).
    pub building_distance: [f64; 2],
    /// Scenery (buildings, walls, hedges, fences, poles, trees) is placed along the street within this many
    /// metres of the sensor (real scans have almost nothing beyond 80 m).
    pub scenery_range: f64,
}

impl Default for SceneConfig {
    fn default() -> Self {
        Self {
            max_front_vehicles: 15,
            max_other_vehicles: 10,
            vehicle_range: [5.0, 60.0],
            van_fraction: 0.1,
            truck_fraction: 0.05,
            max_pedestrians: 6,
            max_cyclists: 3,
            max_poles: 14,
            max_vegetation: 16,
            building_probability: 0.75,
            max_slope: 0.02,
            undulation: 0.04,
            parked_row_probability: 0.7,
            angled_row_probability: 0.12,
            parked_occupancy: [0.55, 1.0],
            parked_gap: [0.5, 1.5],
            double_parked_probability: 0.03,
            kerb_probability: 0.85,
            kerb_height: [0.08, 0.18],
            sidewalk_width: [2.0, 5.0],
            hedge_probability: 0.3,
            fence_probability: 0.25,
            building_distance: [8.0, 30.0],
            scenery_range: 80.0,
        }
    }
}

/// How labels are derived.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct LabelConfig {
    /// Image width and height, pixels (KITTI: 1242 x 375).
    pub image_size: (u32, u32),
    /// Objects whose 2D box is shorter than this many pixels are written as DontCare.
    pub dontcare_below_px: f64,
    /// Objects farther than this many metres are written as DontCare.
    pub dontcare_beyond_m: f64,
}

impl Default for LabelConfig {
    fn default() -> Self {
        Self {
            image_size: (1242, 375),
            dontcare_below_px: 12.0,
            dontcare_beyond_m: 75.0,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn ray(azimuth_deg: f64, elevation_deg: f64) -> [f64; 3] {
        let (a, e) = (azimuth_deg.to_radians(), elevation_deg.to_radians());
        [e.cos() * a.cos(), e.cos() * a.sin(), e.sin()]
    }

    #[test]
    fn the_kitti_body_blocks_the_low_rays_ahead_and_behind_only() {
        let b = EgoBody::KITTI;
        let blocks = |dir| b.blocks(dir);
        // Ahead: the hood ends 2.04 m out, 0.75 m down (atan = 20.2 degrees).
        assert!(blocks(ray(0.0, -24.71)));
        assert!(blocks(ray(0.0, -20.69)));
        assert!(!blocks(ray(0.0, -19.67)));
        // Behind: 2.3 m back (18.1 degrees).
        assert!(blocks(ray(180.0, -18.56)));
        assert!(!blocks(ray(180.0, -17.63)));
        // To the side the lowest laser passes over the 0.9 m half-width.
        assert!(!blocks(ray(90.0, -24.71)));
        assert!(!blocks(ray(-45.0, -24.71)));
        // Upward and level rays never meet it.
        assert!(!blocks(ray(0.0, 2.0)));
        assert!(!blocks(ray(0.0, 0.0)));
    }
}
