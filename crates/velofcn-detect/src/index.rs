//! The NMS score of the paper ("Testing Phase"): for each candidate `b_p`, the number of candidates `x` with
//! `||x - b_p|| < delta` in the 24-d corner space (the candidate itself included), computed with a spatial index.
//!
//! # Why the index is exact
//!
//! **Grid on the box centre.** A candidate's box centre is the mean of its 8 corners, `m(b) = (1/8) sum_i c_i`.
//! For two candidates `a`, `b` with corner differences `e_i = c_i(a) - c_i(b)`,
//! `||m(a) - m(b)|| = (1/8) ||sum_i e_i|| <= (1/8) sum_i ||e_i|| <= (1/8) sqrt(8) sqrt(sum_i ||e_i||^2)
//! = ||a - b|| / sqrt(8)` (triangle inequality, then Cauchy-Schwarz over the 8 corners). So neighbours
//! (`||a - b|| < delta`) have centres closer than `delta / sqrt(8)` on every axis, and with a cubic grid of side
//! `s >= delta / sqrt(8)` their cell indices differ by at most 1 per axis: only the 27 cells around a candidate's
//! own cell can hold its neighbours. The side is enlarged by a relative 1e-6 so that the rounding of the centre
//! (coordinates are bounded by `max_coordinate` <= 1e6 m, and `delta >= 1e-3`) cannot push a neighbour two
//! cells away. Cell indices are clamped to +-(2^20 - 1), which never increases an index difference.
//!
//! **Pruning inside a cell.** Each grid cell `G` keeps its members' 24-d centroid `g` and their radii
//! `r_j = ||x_j - g||`, sorted. For a query `x` at `d = ||x - g||` the triangle inequality gives
//! `| d - r_j | <= ||x - x_j|| <= d + r_j`, so members with `r_j < delta - d` are neighbours without a distance
//! computation, and members with `r_j <= d - delta` or `r_j >= d + delta` are not; only the annulus between is
//! checked exactly. Vectors are rounded to f32 (the box map's precision) and the exact check is the f32
//! [`dist2`] `< delta^2` that the quadratic reference [`neighbour_counts_naive`] also uses; the bounds are
//! computed in f64 from the same rounded values and tightened by `1e-4 delta`, far above the relative error of
//! the f32 distance (about 2e-6: differences of f32 values close to each other are exact, and 24 squares and
//! adds round by at most ~24 ulp), so a pruned decision always agrees with the exact check. Tight clusters (the common case: the candidates of
//! one car) cost a few binary searches per candidate and cell instead of one distance per pair.

/// Length of a candidate's corner vector (8 corners x 3).
pub const CODE: usize = 24;

const OFF: i64 = 1 << 20;
const LIM: i64 = OFF - 1;

/// Squared L2 distance of two corner vectors in f32, the one exact check both the index and the reference use
/// (vectors are rounded to f32 first, the precision of the network's box map). Eight independent partial sums
/// in a fixed order keep it deterministic, vectorised and off the add-latency chain.
#[inline]
pub fn dist2(a: &[f32; CODE], b: &[f32; CODE]) -> f32 {
    let mut acc = [0.0f32; 8];
    for chunk in 0..3 {
        for l in 0..8 {
            let d = a[8 * chunk + l] - b[8 * chunk + l];
            acc[l] += d * d;
        }
    }
    ((acc[0] + acc[4]) + (acc[1] + acc[5])) + ((acc[2] + acc[6]) + (acc[3] + acc[7]))
}

/// A corner vector rounded to f32, as the index stores it.
#[inline]
pub fn to_f32(v: &[f64; CODE]) -> [f32; CODE] {
    v.map(|x| x as f32)
}

#[inline]
fn dist_f64(a: &[f64; CODE], b: &[f64; CODE]) -> f64 {
    let mut acc = [0.0f64; 4];
    for k in 0..CODE {
        let d = a[k] - b[k];
        acc[k % 4] += d * d;
    }
    ((acc[0] + acc[1]) + (acc[2] + acc[3])).sqrt()
}

/// The reference: `counts[i] = #{ j : dist2(v_i, v_j) < delta^2 }` on the f32-rounded vectors, quadratic in
/// `vecs.len()`.
pub fn neighbour_counts_naive(vecs: &[[f64; CODE]], delta: f64) -> Vec<u32> {
    let d2 = (delta * delta) as f32;
    let v: Vec<[f32; CODE]> = vecs.iter().map(to_f32).collect();
    v.iter()
        .map(|a| v.iter().filter(|b| dist2(a, b) < d2).count() as u32)
        .collect()
}

#[derive(Debug, Clone)]
struct Cell {
    key: u64,
    start: usize,
    end: usize,
    centroid: [f64; CODE],
}

/// Reusable buffers of the neighbour count; after the first frames of a given size it allocates nothing.
#[derive(Debug, Default, Clone)]
pub struct NeighbourIndex {
    /// `(cell key, radius, input index)`, sorted by key then radius.
    entries: Vec<(u64, f64, u32)>,
    /// Corner vectors rounded to f32, in `entries` order, and the same values in f64 for the bounds.
    sorted: Vec<[f32; CODE]>,
    exact: Vec<[f64; CODE]>,
    cells: Vec<Cell>,
    /// Counts in `entries` order, and a difference array for the range increments of sure neighbours.
    local: Vec<u32>,
    diff: Vec<i64>,
}

fn key_of(ix: i64, iy: i64, iz: i64) -> u64 {
    (((ix + OFF) as u64) << 42) | (((iy + OFF) as u64) << 21) | ((iz + OFF) as u64)
}

fn cell_index(v: f64, inv_side: f64) -> i64 {
    // `as` saturates, and clamping keeps index differences from growing.
    ((v * inv_side).floor() as i64).clamp(-LIM, LIM)
}

/// The box centre of a corner vector: the mean of its 8 corners.
#[inline]
pub fn centre(v: &[f64; CODE]) -> [f64; 3] {
    let mut c = [0.0; 3];
    for i in 0..8 {
        for (a, cc) in c.iter_mut().enumerate() {
            *cc += v[3 * i + a];
        }
    }
    c.map(|x| x / 8.0)
}

impl NeighbourIndex {
    /// An empty index.
    pub fn new() -> Self {
        Self::default()
    }

    /// Fills `counts[i]` with the paper's score of `vecs[i]` (see the module page). `delta` must be in
    /// `[1e-3, 1e3]` and every coordinate finite with magnitude <= 1e6 (the detector guarantees both).
    pub fn count(&mut self, vecs: &[[f64; CODE]], delta: f64, counts: &mut Vec<u32>) {
        counts.clear();
        counts.resize(vecs.len(), 0);
        self.entries.clear();
        self.sorted.clear();
        self.exact.clear();
        self.cells.clear();
        if vecs.is_empty() {
            return;
        }
        let side = delta / 8f64.sqrt() * (1.0 + 1.0e-6);
        let inv = 1.0 / side;
        for (i, v) in vecs.iter().enumerate() {
            let [x, y, z] = centre(v);
            let key = key_of(cell_index(x, inv), cell_index(y, inv), cell_index(z, inv));
            self.entries.push((key, 0.0, i as u32));
        }
        self.entries.sort_unstable_by_key(|e| (e.0, e.2));
        // Group into cells, compute centroids and radii, and sort each cell by radius.
        let mut start = 0;
        while start < self.entries.len() {
            let key = self.entries[start].0;
            let mut end = start;
            let mut centroid = [0.0; CODE];
            while end < self.entries.len() && self.entries[end].0 == key {
                let v = &to_f32(&vecs[self.entries[end].2 as usize]).map(f64::from);
                for k in 0..CODE {
                    centroid[k] += v[k];
                }
                end += 1;
            }
            let m = (end - start) as f64;
            centroid.iter_mut().for_each(|c| *c /= m);
            for e in &mut self.entries[start..end] {
                e.1 = dist_f64(&to_f32(&vecs[e.2 as usize]).map(f64::from), &centroid);
            }
            self.entries[start..end]
                .sort_unstable_by(|a, b| a.1.total_cmp(&b.1).then(a.2.cmp(&b.2)));
            self.cells.push(Cell {
                key,
                start,
                end,
                centroid,
            });
            start = end;
        }
        self.sorted
            .extend(self.entries.iter().map(|e| to_f32(&vecs[e.2 as usize])));
        self.exact
            .extend(self.sorted.iter().map(|v| v.map(f64::from)));
        let d2 = (delta * delta) as f32;
        // Pruning margin: far above the f32 rounding of dist2 (relative ~2e-6) and the f64 rounding of the bounds.
        let eps = 1.0e-4 * delta;
        let n = vecs.len();
        self.local.clear();
        self.local.resize(n, 0);
        self.diff.clear();
        self.diff.resize(n + 1, 0);
        let mut neigh = [0usize; 27];
        for a in 0..self.cells.len() {
            let nn = self.neighbour_cells(a, &mut neigh);
            // Each unordered pair is decided once: within a cell from its lower position, across cells from the
            // cell with the lower index.
            for &b in &neigh[..nn] {
                if b >= a {
                    self.count_pairs(a, b, delta, d2, eps);
                }
            }
        }
        let mut run = 0i64;
        for p in 0..n {
            run += self.diff[p];
            // `run` counts sure neighbours added as ranges; +1 for the candidate itself.
            counts[self.entries[p].2 as usize] = self.local[p] + run as u32 + 1;
        }
    }

    /// The indices of the (up to 27) existing cells around cell `a`, itself included.
    fn neighbour_cells(&self, a: usize, out: &mut [usize; 27]) -> usize {
        let key = self.cells[a].key;
        let m = (1u64 << 21) - 1;
        let (ix, iy, iz) = (
            (key >> 42) as i64 - OFF,
            ((key >> 21) & m) as i64 - OFF,
            (key & m) as i64 - OFF,
        );
        let mut n = 0;
        for dx in -1..=1 {
            for dy in -1..=1 {
                for dz in -1..=1 {
                    let (x, y, z) = (ix + dx, iy + dy, iz + dz);
                    if [x, y, z].iter().any(|c| c.abs() > LIM) {
                        continue;
                    }
                    let k = key_of(x, y, z);
                    if let Ok(b) = self.cells.binary_search_by_key(&k, |c| c.key) {
                        out[n] = b;
                        n += 1;
                    }
                }
            }
        }
        n
    }

    /// Decides every pair (member of cell `a`, member of cell `b`) once, pruned by the triangle inequality (see
    /// the module page), and adds each neighbour pair to both members' counts. For `a == b` only pairs of
    /// distinct members, each once.
    fn count_pairs(&mut self, a: usize, b: usize, delta: f64, d2: f32, eps: f64) {
        let (ca, cb) = (&self.cells[a], &self.cells[b]);
        let ents = &self.entries[cb.start..cb.end];
        let r_max = ents[ents.len() - 1].1;
        for p in ca.start..ca.end {
            let x = &self.sorted[p];
            let d = dist_f64(&self.exact[p], &cb.centroid);
            if d - r_max >= delta + eps {
                continue;
            }
            let first = if a == b { p - cb.start + 1 } else { 0 };
            let sure_in = ents.partition_point(|e| e.1 < delta - d - eps);
            let sure_out_low = ents.partition_point(|e| e.1 <= d - delta - eps);
            let sure_out_high = ents.partition_point(|e| e.1 < d + delta + eps);
            if sure_in > first {
                self.local[p] += (sure_in - first) as u32;
                self.diff[cb.start + first] += 1;
                self.diff[cb.start + sure_in] -= 1;
            }
            for q in sure_in.max(sure_out_low).max(first)..sure_out_high {
                if dist2(x, &self.sorted[cb.start + q]) < d2 {
                    self.local[p] += 1;
                    self.local[cb.start + q] += 1;
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;
    use rand_distr::{Distribution, Normal};

    /// Clusters of noisy copies of random boxes, plus exact duplicates and uniform outliers.
    fn clustered(
        seed: u64,
        clusters: usize,
        per: usize,
        sigma: f64,
        outliers: usize,
    ) -> Vec<[f64; CODE]> {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let noise = Normal::new(0.0, sigma).unwrap();
        let mut out = Vec::new();
        for _ in 0..clusters {
            let base: [f64; CODE] = {
                let (cx, cy) = (rng.random_range(-30.0..30.0), rng.random_range(0.0..60.0));
                std::array::from_fn(|k| match k % 3 {
                    0 => cx + rng.random_range(-2.0..2.0),
                    1 => cy + rng.random_range(-1.0..1.0),
                    _ => rng.random_range(-1.8..0.0),
                })
            };
            for j in 0..per {
                if j % 7 == 3 {
                    out.push(base);
                } else {
                    out.push(base.map(|v| v + noise.sample(&mut rng)));
                }
            }
        }
        for _ in 0..outliers {
            out.push(std::array::from_fn(|_| rng.random_range(-50.0..50.0)));
        }
        out
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(48))]
        #[test]
        fn index_matches_the_quadratic_reference(seed in 0u64..1_000_000, clusters in 0usize..6,
                                                 per in 1usize..60, sigma in 0.0..0.6f64,
                                                 outliers in 0usize..20, delta in 0.05..3.0f64) {
            let v = clustered(seed, clusters, per, sigma, outliers);
            let mut idx = NeighbourIndex::new();
            let mut counts = Vec::new();
            idx.count(&v, delta, &mut counts);
            prop_assert_eq!(counts, neighbour_counts_naive(&v, delta));
        }
    }

    #[test]
    fn pairs_at_exactly_delta_are_not_neighbours_and_self_counts() {
        let a = [0.0; CODE];
        let mut b = [0.0; CODE];
        b[0] = 1.0; // distance exactly 1
        let mut c = [0.0; CODE];
        c[0] = 0.999_999;
        let v = vec![a, b, c];
        let mut idx = NeighbourIndex::new();
        let mut counts = Vec::new();
        idx.count(&v, 1.0, &mut counts);
        assert_eq!(counts, vec![2, 2, 3]);
        assert_eq!(counts, neighbour_counts_naive(&v, 1.0));
    }

    #[test]
    fn far_apart_and_clamped_coordinates_still_agree() {
        let mut v = clustered(7, 3, 30, 0.1, 5);
        v.push([9.0e5; CODE]);
        v.push([-9.0e5; CODE]);
        v.push([9.0e5 - 0.1; CODE]);
        let mut idx = NeighbourIndex::new();
        let mut counts = Vec::new();
        for delta in [0.001, 0.5, 1.0, 1000.0] {
            idx.count(&v, delta, &mut counts);
            assert_eq!(counts, neighbour_counts_naive(&v, delta), "delta {delta}");
        }
        idx.count(&[], 1.0, &mut counts);
        assert!(counts.is_empty());
    }
}
