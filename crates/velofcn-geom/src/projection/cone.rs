//! The azimuth pre-check of the projector.

/// A pre-check of eq. (1)'s azimuth without `atan2`: the unit vectors of the first and last accepted azimuth
/// (`theta_max - cols delta_theta` and `theta_max`). Where those span under 180 degrees the accepted directions form
/// a convex cone, so a point whose cross product with either edge has the outer sign by more than `1e-9 (|x| + |y|)`
/// (an angle of about 1e-9 rad, a million times the rounding of `atan2` and of the column formula) is certainly
/// outside it, and is rejected before the trigonometry. Points closer to the edges take the exact path, so the
/// answers are those of eq. (1) alone. With the default 90 degrees of a 360-degree scan, this skips three points
/// in four.
#[derive(Debug, Clone, Copy)]
pub(super) struct Cone {
    /// `(cos, sin)` of the first (rightmost) and the last (leftmost) accepted azimuth.
    lo: (f64, f64),
    hi: (f64, f64),
}

impl Cone {
    pub(super) fn new(theta_lo: f64, theta_hi: f64) -> Option<Self> {
        (theta_hi - theta_lo < std::f64::consts::PI - 1e-6).then(|| {
            let (s0, c0) = theta_lo.sin_cos();
            let (s1, c1) = theta_hi.sin_cos();
            Self {
                lo: (c0, s0),
                hi: (c1, s1),
            }
        })
    }

    /// Whether `(x, y)` is certainly outside the cone.
    #[inline]
    pub(super) fn surely_outside(&self, x: f64, y: f64) -> bool {
        let margin = 1e-9 * (x.abs() + y.abs());
        // Left of the low edge: cross(lo, p) >= 0; right of the high edge: cross(p, hi) >= 0.
        let left_of_lo = self.lo.0 * y - self.lo.1 * x;
        let right_of_hi = x * self.hi.1 - y * self.hi.0;
        left_of_lo < -margin || right_of_hi < -margin
    }
}
