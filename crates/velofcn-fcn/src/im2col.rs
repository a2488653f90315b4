//! Convolution geometry ([`ConvGeom`]) and the plain im2col / col2im pair, which the backward passes of
//! [`crate::layers`] are built on (the forwards use [`crate::conv`] and [`crate::subpixel`] instead).
//!
//! A conv over a `[cin, hi, wi]` image with kernel `kh x kw`, stride `(sh, sw)` and padding `(ph, pw)` reads
//! input pixel `(oy*sh + ky - ph, ox*sw + kx - pw)` for output pixel `(oy, ox)` and tap `(ky, kx)`. `im2col`
//! gathers these into a `[cin*kh*kw, ho*wo]` row-major matrix (row `(ci*kh + ky)*kw + kx`), padding reads as 0.
//! `col2im_add` is its exact adjoint (scatter-add), which is also the forward of a transposed convolution.

use crate::config::LayerShape;

/// Geometry of a (forward-direction) convolution.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct ConvGeom {
    /// Input channels.
    pub cin: usize,
    /// Input rows.
    pub hi: usize,
    /// Input cols.
    pub wi: usize,
    /// Output channels.
    pub cout: usize,
    /// Output rows.
    pub ho: usize,
    /// Output cols.
    pub wo: usize,
    /// Kernel rows.
    pub kh: usize,
    /// Kernel cols.
    pub kw: usize,
    /// Row stride.
    pub sh: usize,
    /// Col stride.
    pub sw: usize,
    /// Row padding.
    pub ph: usize,
    /// Col padding.
    pub pw: usize,
}

impl ConvGeom {
    /// The geometry of a conv layer.
    pub fn conv(s: &LayerShape) -> Self {
        Self::with_sides(s, [s.cin, s.hi, s.wi], [s.cout(), s.ho, s.wo])
    }

    /// The conv whose adjoint is this transposed conv: its input is the deconv's output and vice versa.
    pub fn deconv_adjoint(s: &LayerShape) -> Self {
        Self::with_sides(s, [s.cout(), s.ho, s.wo], [s.cin, s.hi, s.wi])
    }

    /// `s`'s kernel, stride and padding between an input `[cin, hi, wi]` and an output `[cout, ho, wo]`.
    fn with_sides(s: &LayerShape, [cin, hi, wi]: [usize; 3], [cout, ho, wo]: [usize; 3]) -> Self {
        let ([kh, kw], [sh, sw], [ph, pw]) = (s.spec.kernel, s.spec.stride, s.spec.padding);
        Self {
            cin,
            hi,
            wi,
            cout,
            ho,
            wo,
            kh,
            kw,
            sh,
            sw,
            ph,
            pw,
        }
    }

    /// Rows of the im2col matrix, `cin * kh * kw`.
    pub fn col_rows(&self) -> usize {
        self.cin * self.kh * self.kw
    }

    /// Columns of the im2col matrix, `ho * wo`.
    pub fn col_cols(&self) -> usize {
        self.ho * self.wo
    }

    /// Output columns `[lo, hi)` whose input column `ox*sw + kx - pw` lies inside `0..wi`.
    fn valid_cols(&self, kx: usize) -> (usize, usize) {
        let lo = if kx >= self.pw {
            0
        } else {
            (self.pw - kx).div_ceil(self.sw)
        };
        let hi = (self.wi + self.pw)
            .saturating_sub(kx)
            .div_ceil(self.sw)
            .min(self.wo);
        (lo.min(hi), hi)
    }

    /// Input row for output row `oy` and tap `ky`, if inside the image.
    fn in_row(&self, oy: usize, ky: usize) -> Option<usize> {
        (oy * self.sh + ky)
            .checked_sub(self.ph)
            .filter(|&r| r < self.hi)
    }
}

/// Gathers `x` (`[cin, hi, wi]`) into `col` (`[cin*kh*kw, ho*wo]`). Channel `c` is multiplied by `scale[c]`
/// when `scale` is non-empty.
///
/// # Panics
/// When the slice lengths do not match `g` (an internal invariant).
pub fn im2col(g: &ConvGeom, x: &[f32], scale: &[f32], col: &mut [f32]) {
    im2col_rows(g, x, scale, 0, g.ho, col);
}

/// [`im2col`] restricted to output rows `oy0..oy1`: `col` is `[cin*kh*kw, (oy1 - oy0) * wo]`.
///
/// # Panics
/// When the slice lengths do not match `g` or the row range is outside `0..ho` (an internal invariant).
pub fn im2col_rows(
    g: &ConvGeom,
    x: &[f32],
    scale: &[f32],
    oy0: usize,
    oy1: usize,
    col: &mut [f32],
) {
    assert!(oy0 <= oy1 && oy1 <= g.ho);
    let p = (oy1 - oy0) * g.wo;
    assert!(x.len() == g.cin * g.hi * g.wi && col.len() == g.col_rows() * p);
    assert!(scale.is_empty() || scale.len() == g.cin);
    for ci in 0..g.cin {
        let s = if scale.is_empty() { 1.0 } else { scale[ci] };
        let plane = &x[ci * g.hi * g.wi..(ci + 1) * g.hi * g.wi];
        for ky in 0..g.kh {
            for kx in 0..g.kw {
                let row = (ci * g.kh + ky) * g.kw + kx;
                let dst = &mut col[row * p..(row + 1) * p];
                let (lo, hi) = g.valid_cols(kx);
                for oy in oy0..oy1 {
                    let d = &mut dst[(oy - oy0) * g.wo..(oy - oy0 + 1) * g.wo];
                    let Some(iy) = g.in_row(oy, ky) else {
                        d.fill(0.0);
                        continue;
                    };
                    let src = &plane[iy * g.wi..(iy + 1) * g.wi];
                    d[..lo].fill(0.0);
                    d[hi..].fill(0.0);
                    if lo == hi {
                        continue;
                    }
                    let x0 = lo * g.sw + kx - g.pw;
                    crate::simd::gather_scaled(&mut d[lo..hi], &src[x0..], g.sw, s);
                }
            }
        }
    }
}

/// Adjoint of [`im2col`] without scale: `x += col2im(col)`.
///
/// # Panics
/// When the slice lengths do not match `g` (an internal invariant).
pub fn col2im_add(g: &ConvGeom, col: &[f32], x: &mut [f32]) {
    assert!(x.len() == g.cin * g.hi * g.wi && col.len() == g.col_rows() * g.col_cols());
    let p = g.col_cols();
    for ci in 0..g.cin {
        let plane = &mut x[ci * g.hi * g.wi..(ci + 1) * g.hi * g.wi];
        for ky in 0..g.kh {
            for kx in 0..g.kw {
                let row = (ci * g.kh + ky) * g.kw + kx;
                let src = &col[row * p..(row + 1) * p];
                let (lo, hi) = g.valid_cols(kx);
                if lo == hi {
                    continue;
                }
                for oy in 0..g.ho {
                    let Some(iy) = g.in_row(oy, ky) else { continue };
                    let s = &src[oy * g.wo + lo..oy * g.wo + hi];
                    let x0 = lo * g.sw + kx - g.pw;
                    let d = &mut plane[iy * g.wi + x0..(iy + 1) * g.wi];
                    for (o, &v) in d.iter_mut().step_by(g.sw).zip(s) {
                        *o += v;
                    }
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::reference;
    use proptest::prelude::*;

    fn geom() -> impl Strategy<Value = ConvGeom> {
        let shapes = reference::conv_shapes(
            [1..4, 1..2, 1..9, 1..9],
            [1..5, 1..5],
            [1..4, 1..4],
            [0..3, 0..3],
        );
        shapes.prop_map(|s| ConvGeom::conv(&s))
    }

    proptest! {
        /// im2col against the definition, and col2im as its adjoint: <im2col(x), c> == <x, col2im(c)>.
        #[test]
        fn im2col_matches_definition_and_adjoint(g in geom(), seed in 0u64..1000) {
            let n = g.cin * g.hi * g.wi;
            let x: Vec<f32> = (0..n).map(|i| ((i as u64 * 2654435761 + seed) % 97) as f32 - 48.0).collect();
            let mut col = vec![f32::NAN; g.col_rows() * g.col_cols()];
            im2col(&g, &x, &[], &mut col);
            for ci in 0..g.cin { for ky in 0..g.kh { for kx in 0..g.kw { for oy in 0..g.ho { for ox in 0..g.wo {
                let iy = (oy * g.sh + ky) as isize - g.ph as isize;
                let ix = (ox * g.sw + kx) as isize - g.pw as isize;
                let want = if iy >= 0 && ix >= 0 && (iy as usize) < g.hi && (ix as usize) < g.wi {
                    x[(ci * g.hi + iy as usize) * g.wi + ix as usize]
                } else { 0.0 };
                let got = col[((ci * g.kh + ky) * g.kw + kx) * g.col_cols() + oy * g.wo + ox];
                prop_assert_eq!(got, want);
            }}}}}
            let c: Vec<f32> = (0..col.len()).map(|i| ((i * 7 + 3) % 11) as f32 - 5.0).collect();
            let mut xt = vec![0.0f32; n];
            col2im_add(&g, &c, &mut xt);
            let lhs: f64 = col.iter().zip(&c).map(|(a, b)| (*a as f64) * (*b as f64)).sum();
            let rhs: f64 = x.iter().zip(&xt).map(|(a, b)| (*a as f64) * (*b as f64)).sum();
            prop_assert_eq!(lhs, rhs);
        }
    }
}
