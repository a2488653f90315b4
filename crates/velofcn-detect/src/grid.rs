//! A 2D hash grid (sorted keys) over the candidates' points, to find the points inside a picked box without
//! scanning every candidate.

const OFF: i64 = 1 << 30;
const LIM: i64 = OFF - 1;

/// Side of a grid cell, metres: a car's footprint covers a handful of cells.
pub(crate) const SIDE: f64 = 1.0;

fn cell(v: f64) -> i64 {
    ((v / SIDE).floor() as i64).clamp(-LIM, LIM)
}

fn key(ix: i64, iy: i64) -> u64 {
    (((ix + OFF) as u64) << 32) | ((iy + OFF) as u64)
}

/// Points bucketed by BEV cell; `entries` is sorted by `(key, index)`.
#[derive(Debug, Default, Clone)]
pub(crate) struct PointGrid {
    entries: Vec<(u64, u32)>,
}

impl PointGrid {
    /// Rebuilds the grid over `(x, y)` of each point, reusing the buffer.
    pub(crate) fn build(&mut self, points: impl Iterator<Item = (f64, f64)>) {
        self.entries.clear();
        for (i, (x, y)) in points.enumerate() {
            self.entries.push((key(cell(x), cell(y)), i as u32));
        }
        self.entries.sort_unstable();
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
}
