//! Eq. (1)'s cell without `atan2` and `asin` on the common path.
//!
//! The bins of one angle (the columns' azimuth, the rows' elevation) are confirmed against the unit vectors of
//! their edges, precomputed: a direction is past an edge when its cross product with the edge's unit vector has
//! that sign by more than `1e-9 (|a| + |b|)`, an angle of about 1e-9 rad. That is a million times the rounding of
//! eq. (1)'s own formula, so where the test is clear it gives eq. (1)'s answer; a point closer to an edge than that
//! is answered by the formula itself ([`super::Projector::cell`]). The first bin tried comes from a table indexed
//! by the tangent of the angle from the range's middle (`t = tan(angle - mid)`, one division), a quarter of a bin
//! wide or less; from there the test moves one bin at a time towards the point, so a poor start costs time, never
//! the answer.

use super::Outside;

/// Table entries per bin.
const PER_BIN: usize = 4;

/// The edges of the bins along one angle and the table of first guesses.
#[derive(Debug, Clone)]
pub(super) struct Bins {
    /// `edges[k]`: the unit vector `(cos, sin)` of `max - k * step`, `k = 0..=n`.
    edges: Vec<(f64, f64)>,
    /// Table over `t = tan(angle - mid)`: entry `i` covers `t0 + [i, i + 1) / inv_w`.
    t0: f64,
    inv_w: f64,
    start: Vec<u32>,
}

/// What the edge test says of a point.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(super) enum Bin {
    /// Inside bin `k`.
    In(usize),
    /// Past the first or the last edge.
    Outside,
    /// Within rounding of an edge: the formula decides.
    Unsure,
}

impl Bins {
    /// `n` bins of `step` radians below `max`, for directions within a quarter-turn of `mid` (so that
    /// `tan(angle - mid)` is finite): `None` when the range's ends are not.
    pub(super) fn new(max: f64, step: f64, n: usize, mid: f64) -> Option<Self> {
        let min = max - n as f64 * step;
        let limit = 89f64.to_radians();
        if n == 0 || (max - mid).abs() > limit || (min - mid).abs() > limit {
            return None;
        }
        let edges = (0..=n)
            .map(|k| {
                let (s, c) = (max - k as f64 * step).sin_cos();
                (c, s)
            })
            .collect();
        let (t_lo, t_hi) = ((min - mid).tan(), (max - mid).tan());
        let m = PER_BIN * n;
        let w = (t_hi - t_lo) / m as f64;
        let start = (0..m)
            .map(|i| {
                let angle = mid + (t_lo + (i as f64 + 0.5) * w).atan();
                ((max - angle) / step).floor().clamp(0.0, (n - 1) as f64) as u32
            })
            .collect();
        Some(Self {
            edges,
            t0: t_lo,
            inv_w: 1.0 / w,
            start,
        })
    }

    /// The bin of direction `(a, b)` (angle `atan2(b, a)`, within a half-turn of every edge), `k` with
    /// `max - (k+1) step < angle <= max - k step`; `t` is `tan(angle - mid)` (any value, even NaN, gives the right
    /// answer; a good one gives it fast).
    #[inline(always)]
    pub(super) fn bin(&self, a: f64, b: f64, t: f64) -> Bin {
        let i = ((t - self.t0) * self.inv_w) as usize;
        let k = self.start[i.min(self.start.len() - 1)] as usize;
        self.walk(a, b, k)
    }

    /// [`Bins::bin`] from bin `k`.
    #[inline(always)]
    fn walk(&self, a: f64, b: f64, mut k: usize) -> Bin {
        let n = self.edges.len() - 1;
        let margin = 1e-9 * (a.abs() + b.abs());
        // > 0: the direction is at a larger angle than edge k.
        let side = |k: usize| {
            let (c, s) = self.edges[k];
            c * b - s * a
        };
        for _ in 0..=n {
            let above = side(k);
            if above > margin {
                if k == 0 {
                    return Bin::Outside;
                }
                k -= 1;
                continue;
            }
            if above >= -margin {
                return Bin::Unsure;
            }
            let below = side(k + 1);
            if below < -margin {
                if k + 1 == n {
                    return Bin::Outside;
                }
                k += 1;
                continue;
            }
            if below <= margin {
                return Bin::Unsure;
            }
            return Bin::In(k);
        }
        Bin::Unsure
    }
}

/// Converts a [`Bin`] into eq. (1)'s answer for one coordinate, `None` when the formula must decide.
#[inline]
pub(super) fn settle(b: Bin, outside: Outside) -> Option<Result<usize, Outside>> {
    match b {
        Bin::In(k) => Some(Ok(k)),
        Bin::Outside => Some(Err(outside)),
        Bin::Unsure => None,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn any_start_walks_to_the_bin_and_edges_are_unsure() {
        let bins = Bins::new(0.5, 0.01, 100, 0.0).unwrap();
        let t = |angle: f64| angle.tan();
        // Angle 0.1975: bin floor((0.5 - 0.1975) / 0.01) = 30, a quarter bin from its edges.
        let (s, c) = 0.1975f64.sin_cos();
        assert_eq!(bins.bin(c, s, t(0.1975)), Bin::In(30));
        for start in [0, 29, 31, 99] {
            assert_eq!(bins.walk(c, s, start), Bin::In(30), "from bin {start}");
        }
        // A useless guess of the tangent only costs steps.
        for guess in [f64::NAN, -1e9, 1e9] {
            assert_eq!(bins.bin(c, s, guess), Bin::In(30), "t = {guess}");
        }
        for angle in [0.6, 0.5 - 1.0 - 0.001] {
            let (s, c) = f64::sin_cos(angle);
            assert_eq!(bins.bin(c, s, t(angle)), Bin::Outside, "angle {angle}");
            assert_eq!(bins.walk(c, s, 50), Bin::Outside, "angle {angle} from 50");
        }
        // Edge 20 (angle 0.3) and the outer edges are for the formula.
        for angle in [0.3, 0.5, 0.5 - 1.0] {
            let (s, c) = f64::sin_cos(angle);
            assert_eq!(bins.bin(c, s, t(angle)), Bin::Unsure, "angle {angle}");
        }
    }

    #[test]
    fn the_table_starts_within_a_bin() {
        let (max, step, n, mid) = (45f64.to_radians(), (90.0f64 / 512.0).to_radians(), 512, 0.0);
        let bins = Bins::new(max, step, n, mid).unwrap();
        for i in 0..2000 {
            let angle = max - (i as f64 + 0.37) / 2000.0 * n as f64 * step;
            let want = ((max - angle) / step).floor() as i64;
            let ti = (((angle - mid).tan() - bins.t0) * bins.inv_w) as usize;
            let got = bins.start[ti.min(bins.start.len() - 1)] as i64;
            assert!(
                (got - want).abs() <= 1,
                "angle {angle}: start {got}, bin {want}"
            );
        }
        assert!(Bins::new(max, step, n, -60f64.to_radians()).is_none());
    }
}
