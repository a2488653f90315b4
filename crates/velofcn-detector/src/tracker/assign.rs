//! Gated Hungarian assignment with pathfinding's `kuhn_munkres` over a reusable similarity matrix.

use pathfinding::prelude::{Weights, kuhn_munkres};

/// Similarities of tracks (rows) to detections (columns), as integers (`kuhn_munkres` needs an exact `Ord`
/// weight). 0 means "gated out": such a pair is never a match.
#[derive(Debug, Clone, Default)]
pub(crate) struct Similarity {
    rows: usize,
    cols: usize,
    w: Vec<i64>,
    transposed: bool,
}

impl Weights<i64> for Similarity {
    fn rows(&self) -> usize {
        if self.transposed {
            self.cols
        } else {
            self.rows
        }
    }
    fn columns(&self) -> usize {
        if self.transposed {
            self.rows
        } else {
            self.cols
        }
    }
    fn at(&self, r: usize, c: usize) -> i64 {
        if self.transposed {
            self.w[c * self.cols + r]
        } else {
            self.w[r * self.cols + c]
        }
    }
    fn neg(&self) -> Self {
        Self {
            w: self.w.iter().map(|v| -v).collect(),
            ..*self
        }
    }
}

impl Similarity {
    /// Resets to `rows x cols` zeros.
    pub(crate) fn reset(&mut self, rows: usize, cols: usize) {
        self.rows = rows;
        self.cols = cols;
        self.w.clear();
        self.w.resize(rows * cols, 0);
    }

    /// Sets one similarity (>= 0).
    pub(crate) fn set(&mut self, r: usize, c: usize, v: i64) {
        self.w[r * self.cols + c] = v.max(0);
    }

    /// The maximum-similarity matching; writes `matches[r] = Some(c)` for each matched track with a positive
    /// similarity.
    pub(crate) fn solve(&mut self, matches: &mut Vec<Option<usize>>) {
        matches.clear();
        matches.resize(self.rows, None);
        if self.rows == 0 || self.cols == 0 {
            return;
        }
        // kuhn_munkres assigns every row, so the smaller side goes on the rows.
        self.transposed = self.rows > self.cols;
        let (_, assign) = kuhn_munkres(&*self);
        for (i, j) in assign.into_iter().enumerate() {
            let (r, c) = if self.transposed { (j, i) } else { (i, j) };
            if self.w[r * self.cols + c] > 0 {
                matches[r] = Some(c);
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    /// The best total over all partial one-to-one matchings, by brute force.
    fn brute(w: &[Vec<i64>], r: usize, used: &mut Vec<bool>) -> i64 {
        if r == w.len() {
            return 0;
        }
        let mut best = brute(w, r + 1, used);
        for c in 0..used.len() {
            if !used[c] && w[r][c] > 0 {
                used[c] = true;
                best = best.max(w[r][c] + brute(w, r + 1, used));
                used[c] = false;
            }
        }
        best
    }

    proptest! {
        #[test]
        fn matches_the_brute_force_optimum(rows in 0usize..5, cols in 0usize..5,
                                           vals in proptest::collection::vec(0i64..100, 25)) {
            let mut s = Similarity::default();
            s.reset(rows, cols);
            let mut w = vec![vec![0; cols]; rows];
            for r in 0..rows {
                for c in 0..cols {
                    let v = if vals[r * 5 + c] < 30 { 0 } else { vals[r * 5 + c] };
                    s.set(r, c, v);
                    w[r][c] = v;
                }
            }
            let mut m = Vec::new();
            s.solve(&mut m);
            let mut seen = vec![false; cols];
            let mut total = 0;
            for (r, c) in m.iter().enumerate() {
                if let Some(c) = c {
                    prop_assert!(!seen[*c] && w[r][*c] > 0);
                    seen[*c] = true;
                    total += w[r][*c];
                }
            }
            prop_assert_eq!(total, brute(&w, 0, &mut vec![false; cols]));
        }
    }
}
