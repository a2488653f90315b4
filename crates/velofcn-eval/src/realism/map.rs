//! The statistics of the front-view point map (eq. 1): row fill, empty runs along a row, the range and intensity
//! histograms, the farthest return per row and the empty rows at the bottom of each column (the ego shadow).

use super::dist::Histogram;
use serde::{Deserialize, Serialize};
use velofcn_geom::{Plane, PointMapRef};

/// Horizontal ranges are binned 0..[`RANGE_MAX_M`] m in 1 m bins; farther ones count in the last bin.
pub const RANGE_MAX_M: f64 = 150.0;
/// Intensity bins over 0..1.
pub const INTENSITY_BINS: usize = 50;

/// The point-map statistics of a tree, pooled over its frames.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct MapStats {
    /// Maps counted.
    pub frames: u64,
    /// Rows of each map.
    pub rows: usize,
    /// Columns of each map.
    pub cols: usize,
    /// Per row: filled cells over `frames x cols`.
    pub row_fill: Vec<f64>,
    /// `empty_runs[n]`: how many maximal runs of exactly `n` empty cells along a row (0 unused; a wholly empty
    /// row is one run of `cols`).
    pub empty_runs: Vec<u64>,
    /// Row-frames counted (the denominator of the runs a row).
    pub row_frames: u64,
    /// The horizontal range `d` of every filled cell, metres, 1 m bins.
    pub range_m: Histogram,
    /// Per row: the mean, over the frames where the row has a point, of the row's largest `d`, metres.
    pub farthest_per_row_m: Vec<Option<f64>>,
    /// Per column: the mean over frames of the empty cells below the column's lowest filled cell (all `rows`
    /// when the column is empty).
    pub shadow_rows: Vec<f64>,
    /// The intensity (KITTI reflectance) of every filled cell, 0..1.
    pub intensity: Histogram,
}

/// Accumulates [`MapStats`] map by map.
#[derive(Debug, Clone)]
pub struct MapAccumulator {
    stats: MapStats,
    filled: Vec<u64>,
    far_sum: Vec<f64>,
    far_n: Vec<u64>,
    shadow_sum: Vec<u64>,
}

impl MapAccumulator {
    /// For maps of `rows x cols`.
    pub fn new(rows: usize, cols: usize) -> Self {
        Self {
            stats: MapStats {
                frames: 0,
                rows,
                cols,
                row_fill: vec![0.0; rows],
                empty_runs: vec![0; cols + 1],
                row_frames: 0,
                range_m: Histogram::new(0.0, RANGE_MAX_M, RANGE_MAX_M as usize),
                farthest_per_row_m: vec![None; rows],
                shadow_rows: vec![0.0; cols],
                intensity: Histogram::new(0.0, 1.0, INTENSITY_BINS),
            },
            filled: vec![0; rows],
            far_sum: vec![0.0; rows],
            far_n: vec![0; rows],
            shadow_sum: vec![0; cols],
        }
    }

    /// Adds one map. A map of another size is ignored (the projector is fixed per tree, so it cannot happen).
    pub fn add(&mut self, map: &PointMapRef<'_>) {
        let (rows, cols) = (self.stats.rows, self.stats.cols);
        if map.rows() != rows || map.cols() != cols {
            return;
        }
        let (mask, d, inten) = (
            map.plane(Plane::Mask),
            map.plane(Plane::D),
            map.plane(Plane::Intensity),
        );
        let on = |k: usize| mask[k] != 0.0;
        self.stats.frames += 1;
        for r in 0..rows {
            let mut run = 0usize;
            let mut far = f64::NEG_INFINITY;
            for c in 0..cols {
                let k = r * cols + c;
                if on(k) {
                    self.filled[r] += 1;
                    let dk = f64::from(d[k]);
                    far = far.max(dk);
                    self.stats.range_m.add(dk);
                    self.stats.intensity.add(f64::from(inten[k]));
                    if run > 0 {
                        self.stats.empty_runs[run] += 1;
                    }
                    run = 0;
                } else {
                    run += 1;
                }
            }
            if run > 0 {
                self.stats.empty_runs[run] += 1;
            }
            if far.is_finite() {
                self.far_sum[r] += far;
                self.far_n[r] += 1;
            }
        }
        self.stats.row_frames += rows as u64;
        for c in 0..cols {
            let empty_below = (0..rows).rev().take_while(|&r| !on(r * cols + c)).count();
            self.shadow_sum[c] += empty_below as u64;
        }
    }

    /// The statistics so far.
    pub fn finish(&self) -> MapStats {
        let mut s = self.stats.clone();
        let f = s.frames.max(1) as f64;
        s.row_fill = self
            .filled
            .iter()
            .map(|&n| n as f64 / (f * s.cols.max(1) as f64))
            .collect();
        s.farthest_per_row_m = (0..s.rows)
            .map(|r| (self.far_n[r] > 0).then(|| self.far_sum[r] / self.far_n[r] as f64))
            .collect();
        s.shadow_rows = self.shadow_sum.iter().map(|&n| n as f64 / f).collect();
        s
    }
}

impl MapStats {
    /// Filled cells over all cells.
    pub fn fill(&self) -> f64 {
        self.row_fill.iter().sum::<f64>() / self.rows.max(1) as f64
    }

    /// Empty runs per row and frame.
    pub fn runs_per_row(&self) -> f64 {
        self.empty_runs.iter().sum::<u64>() as f64 / self.row_frames.max(1) as f64
    }

    /// The median length of an empty run, cells; `None` without runs.
    pub fn median_run(&self) -> Option<usize> {
        let n: u64 = self.empty_runs.iter().sum();
        let mut seen = 0;
        for (len, &c) in self.empty_runs.iter().enumerate() {
            seen += c;
            if c > 0 && 2 * seen >= n {
                return Some(len);
            }
        }
        None
    }

    /// The run lengths' support on a log2 scale (`log2(n)` for `n = 1..=cols`) and their counts, for the
    /// Wasserstein distance in doublings.
    pub fn runs_log2(&self) -> (Vec<f64>, Vec<f64>) {
        let support = (1..self.empty_runs.len())
            .map(|n| (n as f64).log2())
            .collect();
        let counts = self.empty_runs.iter().skip(1).map(|&c| c as f64).collect();
        (support, counts)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use velofcn_geom::{PLANES, PointMap};

    /// A 4 x 6 map with the given cells filled at range `d` and intensity 0.25.
    fn map(filled: &[(usize, usize, f32)]) -> PointMap {
        let (rows, cols) = (4, 6);
        let mut m = PointMap::zeros(rows, cols);
        let n = rows * cols;
        for &(r, c, d) in filled {
            let k = r * cols + c;
            m.data[Plane::D.index() * n + k] = d;
            m.data[Plane::Intensity.index() * n + k] = 0.25;
            m.data[Plane::Mask.index() * n + k] = 1.0;
        }
        assert_eq!(m.data.len(), PLANES * n);
        m
    }

    #[test]
    fn hand_made_map_gives_known_fill_runs_shadow_and_ranges() {
        // Row 0: cells 0 and 3 (runs 2 and 2); row 1: full (no run); row 2: empty (one run of 6); row 3: cell 5
        // (run 5).
        let mut filled = vec![(0, 0, 10.0), (0, 3, 30.5)];
        filled.extend((0..6).map(|c| (1, c, 5.0)));
        filled.push((3, 5, 2.0));
        let m = map(&filled);
        let mut acc = MapAccumulator::new(4, 6);
        acc.add(&m.view());
        let s = acc.finish();
        assert_eq!(s.frames, 1);
        assert_eq!(s.row_fill, vec![2.0 / 6.0, 1.0, 0.0, 1.0 / 6.0]);
        assert!((s.fill() - 9.0 / 24.0).abs() < 1e-12);
        assert_eq!(s.empty_runs, vec![0, 0, 2, 0, 0, 1, 1]);
        assert!((s.runs_per_row() - 1.0).abs() < 1e-12);
        assert_eq!(s.median_run(), Some(2));
        // Every column's lowest filled cell is in row 1 (rows 2 and 3 empty below it), except column 5's (row 3).
        assert_eq!(s.shadow_rows, vec![2.0, 2.0, 2.0, 2.0, 2.0, 0.0]);
        assert_eq!(
            s.farthest_per_row_m,
            vec![Some(30.5), Some(5.0), None, Some(2.0)]
        );
        assert_eq!(s.range_m.total(), 9);
        assert_eq!(s.range_m.counts[5], 6);
        assert_eq!(s.range_m.counts[30], 1);
        assert_eq!(s.intensity.counts[12], 9); // 0.25 in bins of 0.02
        let (support, counts) = s.runs_log2();
        assert_eq!((support.len(), counts[1], support[1]), (6, 2.0, 1.0));
    }

    #[test]
    fn frames_pool_and_an_empty_map_is_all_shadow() {
        let mut acc = MapAccumulator::new(4, 6);
        acc.add(&map(&[(3, 0, 7.0)]).view());
        acc.add(&map(&[]).view());
        // A map of another size is ignored.
        acc.add(&PointMap::zeros(2, 6).view());
        let s = acc.finish();
        assert_eq!(s.frames, 2);
        assert_eq!(s.row_fill[3], 1.0 / 12.0);
        // Column 0: 0 rows then 4; the others 4 and 4.
        assert_eq!(s.shadow_rows[0], 2.0);
        assert_eq!(s.shadow_rows[1], 4.0);
        // The farthest return of row 3 is averaged over the one frame that has it.
        assert_eq!(s.farthest_per_row_m[3], Some(7.0));
        // Row 3 of map 1 has a run of 5; every other row of both maps is one run of 6.
        assert_eq!(s.empty_runs[5], 1);
        assert_eq!(s.empty_runs[6], 7);
    }
}
