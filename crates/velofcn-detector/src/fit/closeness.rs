//! The L-shape closeness cost of the heading search, vectorised across points.
//!
//! The points are kept coordinate-major (`xs`, `ys`) and each of [`LANES`] lanes keeps its own extremes and its
//! own partial sum; the lanes are combined in one fixed order at the end. The result is therefore the same on
//! every build (IEEE add, multiply, min and max are exactly rounded and Rust never fuses them), and on x86-64 an
//! AVX2 build of the same code is picked at run time. It differs from a point-by-point sum only by rounding.

/// Points per step, one lane each.
const LANES: usize = 8;

/// The closeness cost of points `(xs[i], ys[i])` (relative to any origin) under a heading with
/// `(sin, cos) = (s, c)`: `sum_i min(a_i - min a, max a - a_i, b_i - min b, max b - b_i)` for `a` along and `b`
/// across the heading.
#[inline(always)]
fn closeness_impl(xs: &[f64], ys: &[f64], s: f64, c: f64) -> f64 {
    let n = xs.len().min(ys.len());
    let (xs, ys) = (&xs[..n], &ys[..n]);
    let (mut a0, mut a1) = ([f64::MAX; LANES], [f64::MIN; LANES]);
    let (mut b0, mut b1) = ([f64::MAX; LANES], [f64::MIN; LANES]);
    let rotate = |x: f64, y: f64| (c * x + s * y, -s * x + c * y);
    let main = n - n % LANES;
    for (cx, cy) in xs[..main]
        .chunks_exact(LANES)
        .zip(ys[..main].chunks_exact(LANES))
    {
        for j in 0..LANES {
            let (a, b) = rotate(cx[j], cy[j]);
            (a0[j], a1[j]) = (a0[j].min(a), a1[j].max(a));
            (b0[j], b1[j]) = (b0[j].min(b), b1[j].max(b));
        }
    }
    for (j, i) in (main..n).enumerate() {
        let (a, b) = rotate(xs[i], ys[i]);
        (a0[j], a1[j]) = (a0[j].min(a), a1[j].max(a));
        (b0[j], b1[j]) = (b0[j].min(b), b1[j].max(b));
    }
    let fold = |v: [f64; LANES], f: fn(f64, f64) -> f64| v.into_iter().reduce(f).unwrap_or(0.0);
    let (a0, a1) = (fold(a0, f64::min), fold(a1, f64::max));
    let (b0, b1) = (fold(b0, f64::min), fold(b1, f64::max));
    let cost = |x: f64, y: f64| {
        let (a, b) = rotate(x, y);
        (a - a0).min(a1 - a).min((b - b0).min(b1 - b))
    };
    let mut acc = [0.0f64; LANES];
    for (cx, cy) in xs[..main]
        .chunks_exact(LANES)
        .zip(ys[..main].chunks_exact(LANES))
    {
        for j in 0..LANES {
            acc[j] += cost(cx[j], cy[j]);
        }
    }
    for (j, i) in (main..n).enumerate() {
        acc[j] += cost(xs[i], ys[i]);
    }
    ((acc[0] + acc[4]) + (acc[1] + acc[5])) + ((acc[2] + acc[6]) + (acc[3] + acc[7]))
}

fn closeness_portable(xs: &[f64], ys: &[f64], s: f64, c: f64) -> f64 {
    closeness_impl(xs, ys, s, c)
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
fn closeness_avx2(xs: &[f64], ys: &[f64], s: f64, c: f64) -> f64 {
    closeness_impl(xs, ys, s, c)
}

/// The closeness cost of the points `(xs[i], ys[i])` under heading `yaw` (see [`closeness_impl`]); `avx2` must
/// be [`crate::index::has_avx2`]'s answer (a `false` always works).
pub(super) fn closeness(avx2: bool, xs: &[f64], ys: &[f64], yaw: f64) -> f64 {
    let (s, c) = yaw.sin_cos();
    #[cfg(target_arch = "x86_64")]
    if avx2 {
        // SAFETY: `avx2` is only true when the CPU was found to have AVX2 at run time.
        return unsafe { closeness_avx2(xs, ys, s, c) };
    }
    let _ = avx2;
    closeness_portable(xs, ys, s, c)
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    /// The cost point by point, as the module doc defines it.
    fn naive(xs: &[f64], ys: &[f64], yaw: f64) -> f64 {
        let (s, c) = yaw.sin_cos();
        let ab: Vec<(f64, f64)> = xs
            .iter()
            .zip(ys)
            .map(|(&x, &y)| (c * x + s * y, -s * x + c * y))
            .collect();
        let (mut a0, mut a1, mut b0, mut b1) = (f64::MAX, f64::MIN, f64::MAX, f64::MIN);
        for &(a, b) in &ab {
            (a0, a1, b0, b1) = (a0.min(a), a1.max(a), b0.min(b), b1.max(b));
        }
        ab.iter()
            .map(|&(a, b)| (a - a0).min(a1 - a).min((b - b0).min(b1 - b)))
            .sum()
    }

    proptest! {
        /// Lanes against the point-by-point sum, on every length (tails of 0 to 7 points), and the AVX2 build
        /// bit for bit against the portable one.
        #[test]
        fn lanes_match_the_naive_sum(
            pts in proptest::collection::vec((-3.0..3.0f64, -3.0..3.0f64), 1..70), yaw in -3.2..3.2f64,
        ) {
            let (xs, ys): (Vec<f64>, Vec<f64>) = pts.into_iter().unzip();
            let want = naive(&xs, &ys, yaw);
            let got = closeness(false, &xs, &ys, yaw);
            prop_assert!((got - want).abs() <= 1e-12 * (1.0 + want.abs()), "{} vs {}", got, want);
            if crate::index::has_avx2() {
                prop_assert_eq!(closeness(true, &xs, &ys, yaw).to_bits(), got.to_bits());
            }
        }
    }
}
