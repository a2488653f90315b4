//! One candidate's neighbours after a count, for the box refinement of the detector.

use super::{CODE, NeighbourIndex, dist2};

impl NeighbourIndex {
    /// Adds to `sum` the corner vectors `vecs[j]` of every neighbour `j` of candidate `i` (itself included),
    /// by the same check as the count, and returns how many there were: `counts[i]` of the last
    /// [`NeighbourIndex::count`], which must have been run on these `vecs`. Returns 0 (and adds nothing) when
    /// `i` is out of range. Costs the members of the up to 27 cells around `i`'s; allocates nothing.
    pub fn neighbour_sum(&self, vecs: &[[f64; CODE]], i: usize, sum: &mut [f64; CODE]) -> u32 {
        let Some(&p) = self.pos.get(i) else {
            return 0;
        };
        let p = p as usize;
        if p >= self.sorted.len() || vecs.len() != self.sorted.len() {
            return 0;
        }
        // The cell holding entry `p`: cells are contiguous runs of entries in order.
        let a = self.cells.partition_point(|c| c.end <= p);
        if a >= self.cells.len() {
            return 0;
        }
        let mut neigh = [0usize; 27];
        let nn = self.neighbour_cells(a, &mut neigh);
        let x = &self.sorted[p];
        let mut found = 0;
        for &b in &neigh[..nn] {
            let c = &self.cells[b];
            for q in c.start..c.end {
                if dist2(x, &self.sorted[q]) < self.d2 {
                    let v = &vecs[self.order[q].1 as usize];
                    for k in 0..CODE {
                        sum[k] += v[k];
                    }
                    found += 1;
                }
            }
        }
        found
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    #[test]
    fn sums_exactly_the_counted_neighbours() {
        let mut rng = ChaCha8Rng::seed_from_u64(9);
        let base: [f64; CODE] = std::array::from_fn(|_| rng.random_range(-20.0..20.0));
        let mut v: Vec<[f64; CODE]> = (0..300)
            .map(|_| base.map(|b| b + rng.random_range(-0.3..0.3)))
            .collect();
        v.extend((0..50).map(|_| std::array::from_fn(|_| rng.random_range(-30.0..30.0))));
        let delta = 1.0;
        let mut idx = NeighbourIndex::new();
        let mut counts = Vec::new();
        idx.count(&v, delta, &mut counts);
        let d2 = (delta * delta) as f32;
        for i in [0, 7, 150, 299, 300, 349] {
            let mut sum = [0.0; CODE];
            assert_eq!(idx.neighbour_sum(&v, i, &mut sum), counts[i]);
            let x = super::super::to_f32(&v[i]);
            let mut want = [0.0; CODE];
            for w in &v {
                if dist2(&x, &super::super::to_f32(w)) < d2 {
                    for k in 0..CODE {
                        want[k] += w[k];
                    }
                }
            }
            for k in 0..CODE {
                assert!(
                    (sum[k] - want[k]).abs() < 1e-9 * (1.0 + want[k].abs()),
                    "i {i} k {k}"
                );
            }
        }
        let mut sum = [0.0; CODE];
        assert_eq!(idx.neighbour_sum(&v, 10_000, &mut sum), 0);
    }
}
