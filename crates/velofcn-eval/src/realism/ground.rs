//! Ground height and roughness, per frame.
//!
//! The ground patch is every point of the raw scan with `GROUND_X_M[0] < x <= GROUND_X_M[1]` and `|y| <=`
//! [`GROUND_HALF_WIDTH_M`]: the road ahead, past the ego car's shadow. Its **height** is the
//! [`GROUND_PERCENTILE`]-th percentile of `z` (cars and kerbs stand above it; few points lie below the road),
//! and its **roughness** the standard deviation of `z` over the patch's points within [`GROUND_BAND_M`] of that
//! height. A frame with fewer than [`GROUND_MIN_POINTS`] points in the patch has no ground sample.

use super::dist::quantile;
use serde::{Deserialize, Serialize};

/// The patch's forward extent `(min, max]`, metres.
pub const GROUND_X_M: [f64; 2] = [2.0, 20.0];
/// The patch's half-width, metres.
pub const GROUND_HALF_WIDTH_M: f64 = 10.0;
/// The percentile of `z` taken as the ground height.
pub const GROUND_PERCENTILE: f64 = 5.0;
/// The band around the ground height whose spread is the roughness, metres.
pub const GROUND_BAND_M: f64 = 0.3;
/// Fewest points in the patch for a sample.
pub const GROUND_MIN_POINTS: usize = 20;

/// The ground of one frame.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct GroundSample {
    /// The frame's id.
    pub frame: String,
    /// Points in the patch.
    pub points: usize,
    /// The ground height, metres in the lidar frame.
    pub height_m: f64,
    /// The standard deviation of `z` within the band, metres.
    pub roughness_m: f64,
}

/// The ground sample of one scan, or `None` when the patch has too few points.
pub fn ground_sample(frame: &str, points: &[[f32; 4]]) -> Option<GroundSample> {
    let z: Vec<f64> = points
        .iter()
        .filter(|p| {
            let (x, y) = (f64::from(p[0]), f64::from(p[1]));
            x > GROUND_X_M[0] && x <= GROUND_X_M[1] && y.abs() <= GROUND_HALF_WIDTH_M
        })
        .map(|p| f64::from(p[2]))
        .filter(|z| z.is_finite())
        .collect();
    if z.len() < GROUND_MIN_POINTS {
        return None;
    }
    let h = quantile(&z, GROUND_PERCENTILE / 100.0)?;
    let band: Vec<f64> = z
        .iter()
        .copied()
        .filter(|v| (v - h).abs() <= GROUND_BAND_M)
        .collect();
    let n = band.len() as f64;
    let m = band.iter().sum::<f64>() / n;
    let var = band.iter().map(|v| (v - m) * (v - m)).sum::<f64>() / n;
    Some(GroundSample {
        frame: frame.to_string(),
        points: z.len(),
        height_m: h,
        roughness_m: var.sqrt(),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A flat road at `z0` on a 1 m grid over the patch, alternating +-`ripple`.
    fn road(z0: f32, ripple: f32) -> Vec<[f32; 4]> {
        let mut pts = Vec::new();
        for i in 3..=20 {
            for j in -10..=10 {
                let s = if (i + j) % 2 == 0 { 1.0 } else { -1.0 };
                pts.push([i as f32, j as f32, z0 + s * ripple, 0.2]);
            }
        }
        pts
    }

    #[test]
    fn flat_road_has_its_height_and_no_roughness() {
        let g = ground_sample("a", &road(-1.73, 0.0)).unwrap();
        assert_eq!(g.points, 18 * 21);
        assert!((g.height_m + 1.73).abs() < 1e-6);
        assert!(g.roughness_m < 1e-6);
    }

    #[test]
    fn ripple_is_the_roughness_and_obstacles_do_not_lift_the_ground() {
        let mut pts = road(-1.7, 0.05);
        // A car's worth of points 1 m above the road, a point 3 m below it and points outside the patch.
        pts.extend((0..100).map(|k| [8.0 + k as f32 * 0.01, 1.0, -0.7, 0.1]));
        pts.push([30.0, 0.0, -9.0, 0.0]);
        pts.push([1.0, 0.0, -9.0, 0.0]);
        pts.push([10.0, 12.0, -9.0, 0.0]);
        let g = ground_sample("b", &pts).unwrap();
        // Half the road points are at -1.75 (over 5% of the patch): the 5th percentile.
        assert!((g.height_m + 1.75).abs() < 1e-6, "{g:?}");
        // The band [-2.05, -1.45] holds the road's two levels in equal numbers: the spread is the ripple.
        assert!((g.roughness_m - 0.05).abs() < 1e-6, "{g:?}");
        assert_eq!(g.points, 18 * 21 + 100);
    }

    #[test]
    fn too_few_points_give_no_sample() {
        assert_eq!(ground_sample("c", &road(-1.7, 0.0)[..19]), None);
        assert_eq!(ground_sample("c", &[]), None);
    }
}
