//! Statistics that compare simulated scans with the real KITTI ones of the sensor facts sheet.

use crate::sim::SimFrame;
use nalgebra::Vector3;
use velofcn_kitti::ObjectType;

/// Distance bins (metres from the sensor) of the real points-per-car table.
pub const DISTANCE_BINS: [[f64; 2]; 6] = [
    [0.0, 10.0],
    [10.0, 20.0],
    [20.0, 30.0],
    [30.0, 40.0],
    [40.0, 60.0],
    [60.0, 100.0],
];

/// Median lidar points inside a labelled Car box in the 13 real KITTI frames, per [`DISTANCE_BINS`] bin.
pub const REAL_MEDIAN_POINTS: [f64; 6] = [2292.0, 624.0, 164.0, 60.0, 26.0, 4.0];

/// Reflectance statistics of a set of points.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct IntensitySummary {
    /// Mean reflectance.
    pub mean: f64,
    /// Median.
    pub median: f64,
    /// 90th percentile.
    pub p90: f64,
    /// Fraction of points reading exactly 0.
    pub zero_fraction: f64,
}

/// Points inside each labelled (non-DontCare) Car box of `frame`, with the box's distance from the sensor: the
/// way the facts sheet counted them (all points of the full scan inside the label box).
pub fn car_point_counts(frame: &SimFrame) -> Vec<(f64, u32)> {
    let mut out = Vec::new();
    for (i, o) in frame.objects.iter().enumerate() {
        if o.kind != ObjectType::Car || frame.label_index.get(i).copied().flatten().is_none() {
            continue;
        }
        let n = frame
            .points
            .iter()
            .filter(|p| {
                o.bbox
                    .contains(&Vector3::new(p[0] as f64, p[1] as f64, p[2] as f64), 0.0)
            })
            .count();
        out.push((o.bbox.center.xy().norm(), n as u32));
    }
    out
}

/// Groups `(distance, count)` pairs by [`DISTANCE_BINS`] and returns per bin (number of cars, median, min, max).
pub fn table(counts: &[(f64, u32)]) -> [(usize, f64, u32, u32); 6] {
    let mut out = [(0, f64::NAN, 0, 0); 6];
    for (k, [lo, hi]) in DISTANCE_BINS.iter().enumerate() {
        let mut v: Vec<u32> = counts
            .iter()
            .filter(|(d, _)| d >= lo && d < hi)
            .map(|&(_, n)| n)
            .collect();
        v.sort_unstable();
        if v.is_empty() {
            continue;
        }
        let m = v.len();
        let median = if m % 2 == 1 {
            v[m / 2] as f64
        } else {
            (v[m / 2 - 1] + v[m / 2]) as f64 / 2.0
        };
        out[k] = (m, median, v[0], v[m - 1]);
    }
    out
}

/// Reflectance summary of `points`.
pub fn intensity_summary(points: &[[f32; 4]]) -> IntensitySummary {
    let mut v: Vec<f32> = points.iter().map(|p| p[3]).collect();
    if v.is_empty() {
        return IntensitySummary {
            mean: f64::NAN,
            median: f64::NAN,
            p90: f64::NAN,
            zero_fraction: f64::NAN,
        };
    }
    v.sort_unstable_by(f32::total_cmp);
    let n = v.len();
    IntensitySummary {
        mean: v.iter().map(|&x| x as f64).sum::<f64>() / n as f64,
        median: v[n / 2] as f64,
        p90: v[(n * 9) / 10] as f64,
        zero_fraction: v.iter().filter(|&&x| x == 0.0).count() as f64 / n as f64,
    }
}
