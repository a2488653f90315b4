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
//! adds round by at most ~24 ulp), so a pruned decision always agrees with the exact check.
//!
//! # Cost
//!
//! Each unordered pair of candidates is decided once. Sure neighbours are added as ranges (a difference array),
//! so a tight cluster (the candidates of one car) costs per member a few pointer steps (inside its own cell the
//! three bounds move monotonically with the sorted radii) or binary searches (against a neighbouring cell),
//! plus the exact check of the annulus. The exact check runs on blocks of 8 candidates stored
//! coordinate-major, vectorised and bit-identical to [`dist2`] (see `kernel`).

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

mod kernel;
pub(crate) use kernel::has_avx2;
mod query;

use kernel::{Block, LANES};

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
    /// `(cell key, input index)` grouped by key, then `(radius bits, input index)` sorted inside each cell.
    order: Vec<(u64, u32)>,
    /// Entry position of each input index, and the threshold of the last count (for [`Self::neighbour_sum`]).
    pos: Vec<u32>,
    d2: f32,
    /// Per entry (the `order` sequence): radius to its cell's centroid.
    radius: Vec<f64>,
    /// Scratch of the per-cell radius sort: `(radius bits, input index, position)` and the moved vectors.
    keyed: Vec<(u64, u32, u32)>,
    moved: Vec<[f32; CODE]>,
    /// The f32 vectors, also in entry order, in blocks of `LANES` for the vectorised exact check.
    sorted: Vec<[f32; CODE]>,
    blocks: Vec<Block>,
    cells: Vec<Cell>,
    /// Counts in entry order (padded to whole blocks), and a difference array for the range increments of sure
    /// neighbours.
    local: Vec<u32>,
    diff: Vec<i64>,
}

fn key_of(ix: i64, iy: i64, iz: i64) -> u64 {
    (((ix + OFF) as u64) << 42) | (((iy + OFF) as u64) << 21) | ((iz + OFF) as u64)
}

fn cell_index(v: f64, inv_side: f64) -> i64 {
    // floor without a libm call: `as` truncates toward zero (and saturates; NaN gives 0), so step down when the
    // truncation rounded up. Exact for every f64 (beyond 2^52 the value is already an integer). Clamping keeps
    // index differences from growing.
    let t = v * inv_side;
    let i = t as i64;
    let i = if (i as f64) > t {
        i.saturating_sub(1)
    } else {
        i
    };
    i.clamp(-LIM, LIM)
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
        self.count_with(vecs, delta, counts, kernel::has_avx2());
    }

    fn count_with(&mut self, vecs: &[[f64; CODE]], delta: f64, counts: &mut Vec<u32>, avx2: bool) {
        counts.clear();
        counts.resize(vecs.len(), 0);
        self.build(vecs, delta);
        let n = vecs.len();
        if n == 0 {
            return;
        }
        let d2 = (delta * delta) as f32;
        // Pruning margin: far above the f32 rounding of dist2 (relative ~2e-6) and the f64 rounding of the bounds.
        let eps = 1.0e-4 * delta;
        self.local.clear();
        self.local.resize(self.blocks.len() * LANES, 0);
        self.diff.clear();
        self.diff.resize(n + 1, 0);
        let mut neigh = [0usize; 27];

        for a in 0..self.cells.len() {
            let nn = self.neighbour_cells(a, &mut neigh);
            // Each unordered pair is decided once: within a cell from its lower position, across cells from the
            // cell with the lower index.
            for &b in &neigh[..nn] {
                if b == a {
                    self.count_within(a, delta, d2, eps, avx2);
                } else if b > a {
                    self.count_across(a, b, delta, d2, eps, avx2);
                }
            }
        }
        self.d2 = d2;
        self.pos.clear();
        self.pos.resize(n, 0);
        for (p, e) in self.order.iter().enumerate() {
            self.pos[e.1 as usize] = p as u32;
        }
        let mut run = 0i64;
        for p in 0..n {
            run += self.diff[p];
            // `run` counts sure neighbours added as ranges; +1 for the candidate itself.
            counts[self.order[p].1 as usize] = self.local[p] + run as u32 + 1;
        }
    }

    /// Buckets the vectors by the grid cell of their centre, computes each cell's centroid and its members'
    /// radii, sorts each cell by radius, and lays out the f32 vectors.
    fn build(&mut self, vecs: &[[f64; CODE]], delta: f64) {
        self.order.clear();
        self.radius.clear();
        self.sorted.clear();
        self.blocks.clear();
        self.cells.clear();
        let n = vecs.len();
        let side = delta / 8f64.sqrt() * (1.0 + 1.0e-6);
        let inv = 1.0 / side;
        self.order.extend(vecs.iter().enumerate().map(|(i, v)| {
            let [x, y, z] = centre(v);
            let key = key_of(cell_index(x, inv), cell_index(y, inv), cell_index(z, inv));
            (key, i as u32)
        }));
        // Only the grouping matters here: each cell is sorted by (radius, index) below.
        self.order.sort_unstable_by_key(|e| e.0);
        // The f32-rounded vectors in entry order: one gather, then every pass below reads them contiguously.
        self.sorted
            .extend(self.order.iter().map(|e| to_f32(&vecs[e.1 as usize])));
        let mut start = 0;
        while start < n {
            let key = self.order[start].0;
            let end = start
                + self.order[start..]
                    .iter()
                    .position(|e| e.0 != key)
                    .unwrap_or(n - start);
            let mut centroid = [0.0; CODE];
            for v in &self.sorted[start..end] {
                for k in 0..CODE {
                    centroid[k] += f64::from(v[k]);
                }
            }
            let m = (end - start) as f64;
            centroid.iter_mut().for_each(|c| *c /= m);
            // (radius bits, input index, position in the cell): radii are >= 0, so their bit patterns sort like
            // their values; the position moves each vector along with its entry.
            self.keyed.clear();
            for (q, (e, v)) in self.order[start..end]
                .iter()
                .zip(&self.sorted[start..end])
                .enumerate()
            {
                let r = dist_f64(&v.map(f64::from), &centroid);
                self.keyed.push((r.to_bits(), e.1, q as u32));
            }
            self.keyed.sort_unstable();
            self.moved.clear();
            self.moved
                .extend(self.keyed.iter().map(|k| self.sorted[start + k.2 as usize]));
            self.sorted[start..end].copy_from_slice(&self.moved);
            for (e, k) in self.order[start..end].iter_mut().zip(&self.keyed) {
                *e = (k.0, k.1);
            }
            self.cells.push(Cell {
                key,
                start,
                end,
                centroid,
            });
            start = end;
        }
        self.radius
            .extend(self.order.iter().map(|e| f64::from_bits(e.0)));
        self.blocks.resize(n.div_ceil(LANES), [[0.0; LANES]; CODE]);
        for (blk, vs) in self.blocks.iter_mut().zip(self.sorted.chunks(LANES)) {
            for (lane, v) in vs.iter().enumerate() {
                for k in 0..CODE {
                    blk[k][lane] = v[k];
                }
            }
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
        let (z0, z1) = ((iz - 1).max(-LIM), (iz + 1).min(LIM));
        let mut n = 0;
        for dx in -1..=1 {
            for dy in -1..=1 {
                let (x, y) = (ix + dx, iy + dy);
                if x.abs() > LIM || y.abs() > LIM {
                    continue;
                }
                // z is the key's lowest field, so the (up to 3) cells of this column are consecutive.
                let (k0, k1) = (key_of(x, y, z0), key_of(x, y, z1));
                let mut b = self.cells.partition_point(|c| c.key < k0);
                while b < self.cells.len() && self.cells[b].key <= k1 {
                    out[n] = b;
                    n += 1;
                    b += 1;
                }
            }
        }
        n
    }

    /// Decides every pair of distinct members of cell `a` once, pruned by the triangle inequality (see the module
    /// page), and adds each neighbour pair to both members' counts. Here the distance of member `p` to the
    /// centroid is its radius, and the radii are sorted, so the three pruning bounds move monotonically with `p`
    /// and are found by walking pointers instead of searching.
    fn count_within(&mut self, a: usize, delta: f64, d2: f32, eps: f64, avx2: bool) {
        let (start, end) = (self.cells[a].start, self.cells[a].end);
        let m = end - start;
        // Sure neighbours of member i: radii < delta - r_i - eps (shrinks as i grows); candidates for the exact
        // check: radii in (r_i - delta - eps, r_i + delta + eps) (both ends grow).
        let (mut sure_in, mut out_low, mut out_high) = (m, 0, 0);
        for i in 0..m {
            let p = start + i;
            let d = self.radius[p];
            while sure_in > 0 && self.radius[start + sure_in - 1] >= delta - d - eps {
                sure_in -= 1;
            }
            while out_low < m && self.radius[start + out_low] <= d - delta - eps {
                out_low += 1;
            }
            while out_high < m && self.radius[start + out_high] < d + delta + eps {
                out_high += 1;
            }
            let first = i + 1;
            if sure_in > first {
                self.local[p] += (sure_in - first) as u32;
                self.diff[start + first] += 1;
                self.diff[start + sure_in] -= 1;
            }
            let lo = start + sure_in.max(out_low).max(first);
            let hi = start + out_high;

            // The range lies after `p`, so `local[p]` gets no lane of it.
            Self::add_hits(
                (&self.sorted, &self.blocks, &mut self.local),
                p,
                lo..hi,
                d2,
                avx2,
            );
        }
    }

    /// Decides the pairs of `p` with the members at `range` (which must not contain `p`, so that `local[p]`
    /// gets no lane of it) exactly, adding each neighbour to both counts.
    /// (An associated function over the fields it uses, so callers may hold borrows of the others.)
    fn add_hits(
        (sorted, blocks, local): (&[[f32; CODE]], &[Block], &mut [u32]),
        p: usize,
        range: std::ops::Range<usize>,
        d2: f32,
        avx2: bool,
    ) {
        let hits =
            kernel::hits_in_range(avx2, &sorted[p], blocks, range.start, range.end, d2, local);
        local[p] += hits;
    }

    /// Decides every pair (member of cell `a`, member of cell `b`), `a != b`, once, pruned by the triangle
    /// inequality (see the module page), and adds each neighbour pair to both members' counts.
    fn count_across(&mut self, a: usize, b: usize, delta: f64, d2: f32, eps: f64, avx2: bool) {
        let (ca, cb) = (&self.cells[a], &self.cells[b]);
        let radii = &self.radius[cb.start..cb.end];
        let (r_min, r_max) = (radii[0], radii[radii.len() - 1]);
        for p in ca.start..ca.end {
            let d = dist_f64(&self.sorted[p].map(f64::from), &cb.centroid);

            if d - r_max >= delta + eps || r_min - d >= delta + eps {
                continue;
            }
            // Searches only where a bound falls inside the radii.
            let search = |t: f64, strict: bool| {
                if t <= r_min {
                    0
                } else if t > r_max {
                    radii.len()
                } else if strict {
                    radii.partition_point(|&r| r < t)
                } else {
                    radii.partition_point(|&r| r <= t)
                }
            };
            let sure_in = search(delta - d - eps, true);
            let sure_out_low = if d - delta - eps < r_min {
                0
            } else {
                search(d - delta - eps, false)
            };
            let sure_out_high = search(d + delta + eps, true);
            if sure_in > 0 {
                self.local[p] += sure_in as u32;
                self.diff[cb.start] += 1;
                self.diff[cb.start + sure_in] -= 1;
            }
            let lo = cb.start + sure_in.max(sure_out_low);
            let hi = cb.start + sure_out_high;

            // The range lies in another cell, so `local[p]` gets no lane of it.
            Self::add_hits(
                (&self.sorted, &self.blocks, &mut self.local),
                p,
                lo..hi,
                d2,
                avx2,
            );
        }
    }
}

#[cfg(test)]
mod tests;
