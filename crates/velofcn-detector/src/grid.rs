//! A 2D hash grid (sorted keys) over the candidates' points, to find the points inside a picked box without
//! scanning every candidate.

const OFF: i64 = 1 << 30;
const LIM: i64 = OFF - 1;

/// Side of a grid cell, metres: a car's footprint covers a handful of cells.
pub(crate) const SIDE: f64 = 1.0;

fn cell(v: f64) -> i64 {
    // floor without a libm call (see `index::cell_index`).
    let t = v / SIDE;
    let i = t as i64;
    let i = if (i as f64) > t {
        i.saturating_sub(1)
    } else {
        i
    };
    i.clamp(-LIM, LIM)
}

fn key(ix: i64, iy: i64) -> u64 {
    (((ix + OFF) as u64) << 32) | ((iy + OFF) as u64)
}

/// Points bucketed by BEV cell; `entries` is sorted by `(key, index)`.
#[derive(Debug, Default, Clone)]
pub(crate) struct PointGrid {
    entries: Vec<(u64, u32)>,
    /// Cell indices per point, and the bucket starts of the counting sort.
    cells: Vec<(i64, i64)>,
    starts: Vec<u32>,
}

impl PointGrid {
    /// Rebuilds the grid over `(x, y)` of each point, reusing the buffers. Where the points' cells span a
    /// rectangle of at most `4 n + 1024` cells (a frame's points do), a counting sort over that rectangle gives
    /// `entries` in `(key, index)` order in linear time; otherwise a comparison sort does.
    pub(crate) fn build(&mut self, points: impl Iterator<Item = (f64, f64)>) {
        self.entries.clear();
        self.cells.clear();
        self.cells.extend(points.map(|(x, y)| (cell(x), cell(y))));
        let n = self.cells.len();
        let (mut x0, mut x1, mut y0, mut y1) = (i64::MAX, i64::MIN, i64::MAX, i64::MIN);
        for &(ix, iy) in &self.cells {
            (x0, x1, y0, y1) = (x0.min(ix), x1.max(ix), y0.min(iy), y1.max(iy));
        }
        let span = if n == 0 {
            0
        } else {
            // Both spans are below 2^31, so the product fits.
            ((x1 - x0 + 1) * (y1 - y0 + 1)) as u64
        };
        if n == 0 || span > 4 * n as u64 + 1024 {
            self.entries.extend(
                self.cells
                    .iter()
                    .enumerate()
                    .map(|(i, &(ix, iy))| (key(ix, iy), i as u32)),
            );
            self.entries.sort_unstable();
            return;
        }
        let ny = (y1 - y0 + 1) as usize;
        let bucket = |ix: i64, iy: i64| (ix - x0) as usize * ny + (iy - y0) as usize;
        self.starts.clear();
        self.starts.resize(span as usize + 1, 0);
        for &(ix, iy) in &self.cells {
            self.starts[bucket(ix, iy) + 1] += 1;
        }
        for b in 0..span as usize {
            self.starts[b + 1] += self.starts[b];
        }
        // Rows of the rectangle in x-major order are exactly the key order; placing points in index order keeps
        // each bucket sorted by index.
        self.entries.resize(n, (0, 0));
        for (i, &(ix, iy)) in self.cells.iter().enumerate() {
            let b = bucket(ix, iy);
            self.entries[self.starts[b] as usize] = (key(ix, iy), i as u32);
            self.starts[b] += 1;
        }
    }

    /// Calls `f(i)` for every point whose cell meets the rectangle `[x0, x1] x [y0, y1]` (a superset of the
    /// points inside it; the caller does the exact test).
    pub(crate) fn for_each_near(
        &self,
        x0: f64,
        x1: f64,
        y0: f64,
        y1: f64,
        mut f: impl FnMut(usize),
    ) {
        let (ix0, ix1, iy0, iy1) = (cell(x0), cell(x1), cell(y0), cell(y1));
        if ix1 < ix0 || iy1 < iy0 {
            return;
        }
        let columns = (ix1 - ix0 + 1) as usize;
        if columns > self.entries.len() {
            // A huge box: a scan is cheaper than the column searches.
            self.entries.iter().for_each(|e| f(e.1 as usize));
            return;
        }
        for ix in ix0..=ix1 {
            let (lo, hi) = (key(ix, iy0), key(ix, iy1));
            let a = self.entries.partition_point(|e| e.0 < lo);
            let b = self.entries.partition_point(|e| e.0 <= hi);
            self.entries[a..b.max(a)]
                .iter()
                .for_each(|e| f(e.1 as usize));
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    #[test]
    fn finds_a_superset_of_the_points_in_a_rectangle() {
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        let pts: Vec<(f64, f64)> = (0..2000)
            .map(|_| (rng.random_range(-40.0..40.0), rng.random_range(-40.0..40.0)))
            .collect();
        let mut g = PointGrid::default();
        g.build(pts.iter().copied());
        for _ in 0..50 {
            let (x0, y0) = (rng.random_range(-45.0..45.0), rng.random_range(-45.0..45.0));
            let (x1, y1) = (
                x0 + rng.random_range(0.0..8.0),
                y0 + rng.random_range(0.0..8.0),
            );
            let mut got = vec![false; pts.len()];
            g.for_each_near(x0, x1, y0, y1, |i| got[i] = true);
            for (i, &(x, y)) in pts.iter().enumerate() {
                if (x0..=x1).contains(&x) && (y0..=y1).contains(&y) {
                    assert!(got[i], "missed point {i}");
                }
            }
        }
        let mut all = 0;
        g.for_each_near(-1e9, 1e9, -1e9, 1e9, |_| all += 1);
        assert_eq!(all, pts.len());
    }

    #[test]
    fn counting_sort_and_comparison_sort_agree() {
        let mut rng = ChaCha8Rng::seed_from_u64(8);
        for spread in [3.0, 40.0, 1.0e5] {
            let pts: Vec<(f64, f64)> = (0..500)
                .map(|_| {
                    (
                        rng.random_range(-spread..spread),
                        rng.random_range(-spread..spread),
                    )
                })
                .collect();
            let mut g = PointGrid::default();
            g.build(pts.iter().copied());
            let mut want: Vec<(u64, u32)> = pts
                .iter()
                .enumerate()
                .map(|(i, &(x, y))| (key(cell(x), cell(y)), i as u32))
                .collect();
            want.sort_unstable();
            assert_eq!(g.entries, want, "spread {spread}");
        }
        let mut g = PointGrid::default();
        g.build(std::iter::empty());
        assert!(g.entries.is_empty());
    }
}
