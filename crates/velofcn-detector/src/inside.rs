//! Hot-path forms of the geometry the NMS runs per candidate, each giving exactly the answer of the
//! `velofcn_geom` call it stands for (tested against it), without its trigonometry where that can be avoided.

use nalgebra::Vector3;
use velofcn_geom::Box3;

/// [`Box3::contains`] for many points against one box: the box's sine and cosine are computed once, and each
/// test then performs the very operations of `contains`, so it returns the same answers.
#[derive(Debug, Clone, Copy)]
pub(crate) struct InsideTest {
    center: Vector3<f64>,
    s: f64,
    c: f64,
    half: [f64; 3],
}

impl InsideTest {
    /// The test of `b.contains(p, margin)`.
    pub(crate) fn new(b: &Box3, margin: f64) -> Self {
        let (s, c) = b.yaw.sin_cos();
        Self {
            center: b.center,
            s,
            c,
            half: [
                b.length / 2.0 + margin,
                b.width / 2.0 + margin,
                b.height / 2.0 + margin,
            ],
        }
    }

    /// Whether `p` is inside (as [`Box3::contains`]).
    #[inline]
    pub(crate) fn contains(&self, p: &Vector3<f64>) -> bool {
        let d = p - self.center;
        let (s, c) = (self.s, self.c);
        let a = c * d.x + s * d.y;
        let b = -s * d.x + c * d.y;
        a.abs() <= self.half[0] && b.abs() <= self.half[1] && d.z.abs() <= self.half[2]
    }
}

/// The extent gate of the detector: whether the box [`Box3::from_corners`] fits to the flat corners `v` (x, y, z
/// per corner) has length, width and height all `>= min_extent`.
///
/// `from_corners` takes the heading `(cos, sin)` from `atan2` and `sin_cos` of the summed edge vector `h`; in
/// exact arithmetic that is `h / |h|`, so length and width are `|L . h| / (4 |h|)` and `|W x h| / (4 |h|)` for
/// the summed length and width edges `L`, `W`, and the height is the mean top minus the mean bottom z. These are
/// computed here without trigonometry, square roots or divisions. Both computations round at the level of
/// 1e-15 of the coordinates' magnitude, so where every extent clears the threshold by more than 1e-9 of 64 times
/// that magnitude (or one extent falls below it by as much), the answer is certain; only the rare case in
/// between, and a vanishing `h`, call `from_corners` itself.
pub(crate) fn extents_at_least(v: &[f64; 24], min_extent: f64) -> bool {
    let p = |i: usize, a: usize| v[3 * i + a];
    let edge = |i: usize, j: usize| [p(i, 0) - p(j, 0), p(i, 1) - p(j, 1)];
    let len_edges = [edge(0, 1), edge(3, 2), edge(4, 5), edge(7, 6)];
    let wid_edges = [edge(0, 3), edge(1, 2), edge(4, 7), edge(5, 6)];
    let (mut l, mut w) = ([0.0f64; 2], [0.0f64; 2]);
    for (e, f) in len_edges.iter().zip(&wid_edges) {
        l = [l[0] + e[0], l[1] + e[1]];
        w = [w[0] + f[0], w[1] + f[1]];
    }
    // Every sum below adds at most 16 terms of magnitude <= 2 max|v|, so `64 max|v|` bounds the magnitudes that
    // set the rounding. Four running maxima keep the dependency chains short.
    // (A plain compare-and-select: the coordinates are finite, so `f64::max`'s NaN handling is not needed.)
    let mut big = [0.0f64; 4];
    for chunk in v.chunks_exact(4) {
        for (b, x) in big.iter_mut().zip(chunk) {
            let a = x.abs();
            *b = if a > *b { a } else { *b };
        }
    }
    let pick = |a: f64, b: f64| if a > b { a } else { b };
    let scale = 64.0 * pick(pick(big[0], big[1]), pick(big[2], big[3]));
    let h = [l[0] + w[1], l[1] - w[0]];
    let (mut top, mut bottom) = (0.0, 0.0);
    for i in 0..4 {
        bottom += p(i, 2);
        top += p(i + 4, 2);
    }
    // In exact arithmetic length = |L . h| / (4 |h|): compare `|L . h| / 4` with `t |h|` through squares, so no
    // square root or division is needed; squaring keeps the rounding at ~1e-15 relative.
    let hn2 = h[0] * h[0] + h[1] * h[1];
    let tol = 1.0e-9 * (scale + min_extent.abs());
    if hn2 > 1.0e-200 * scale * scale && hn2.is_finite() && tol.is_finite() {
        let length = (l[0] * h[0] + l[1] * h[1]).abs() / 4.0;
        let width = (-w[0] * h[1] + w[1] * h[0]).abs() / 4.0;
        let height = (top - bottom).abs() / 4.0;
        let (hi, lo) = (min_extent + tol, min_extent - tol);
        let least2 = (length * length).min(width * width);
        if least2 > hi * hi * hn2 && height > hi {
            return true;
        }
        if lo > 0.0 && (least2 < lo * lo * hn2 || height < lo) {
            return false;
        }
    }
    let corners = std::array::from_fn(|i| Vector3::new(p(i, 0), p(i, 1), p(i, 2)));
    let b = Box3::from_corners(&corners);
    b.length.min(b.width).min(b.height) >= min_extent
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    fn flat(b: &Box3, noise: &[f64]) -> [f64; 24] {
        let c = b.corners();
        std::array::from_fn(|k| c[k / 3][k % 3] + noise[k])
    }

    proptest! {
        #[test]
        fn extent_gate_agrees_with_from_corners(
            cx in -60.0..60.0f64, cy in -60.0..60.0f64, cz in -3.0..1.0f64,
            l in 0.0..6.0f64, w in 0.0..3.0f64, h in 0.0..2.5f64, yaw in -4.0..4.0f64,
            sigma in prop_oneof![Just(0.0), 0.0..0.05f64, 0.0..1.0f64],
            noise in proptest::collection::vec(-1.0..1.0f64, 24),
            min_extent in prop_oneof![Just(0.5), 0.0..3.0f64],
        ) {
            let b = Box3::new(Vector3::new(cx, cy, cz), l, w, h, yaw);
            let scaled: Vec<f64> = noise.iter().map(|n| n * sigma).collect();
            let v = flat(&b, &scaled);
            let corners = std::array::from_fn(|i| Vector3::new(v[3 * i], v[3 * i + 1], v[3 * i + 2]));
            let f = Box3::from_corners(&corners);
            prop_assert_eq!(extents_at_least(&v, min_extent), f.length.min(f.width).min(f.height) >= min_extent);
            // A threshold exactly at a fitted extent: the undecided band must fall back to the exact fit.
            for t in [f.length, f.width, f.height] {
                prop_assert_eq!(extents_at_least(&v, t), f.length.min(f.width).min(f.height) >= t);
            }
        }

        #[test]
        fn inside_test_agrees_with_contains(
            yaw in -4.0..4.0f64, l in 0.0..6.0f64, w in 0.0..3.0f64, h in 0.0..2.5f64,
            px in -5.0..5.0f64, py in -5.0..5.0f64, pz in -2.0..2.0f64, margin in -0.3..0.3f64,
        ) {
            let b = Box3::new(Vector3::new(1.0, -2.0, -0.5), l, w, h, yaw);
            let p = Vector3::new(px, py, pz);
            prop_assert_eq!(InsideTest::new(&b, margin).contains(&p), b.contains(&p, margin));
            // Points on the boundary.
            for q in b.corners() {
                prop_assert_eq!(InsideTest::new(&b, margin).contains(&q), b.contains(&q, margin));
            }
        }
    }

    #[test]
    fn degenerate_corners_fall_back_to_the_fit() {
        let point = [1.5; 24];
        assert!(extents_at_least(&point, 0.0));
        assert!(!extents_at_least(&point, 0.5));
        let b = Box3::new(Vector3::new(3.0, 1.0, 0.0), 4.0, 1.8, 1.5, 0.3);
        let v = flat(&b, &[0.0; 24]);
        assert!(extents_at_least(&v, 1.5 - 1e-12));
        assert!(!extents_at_least(&v, 1.5 + 1e-6));
    }
}
