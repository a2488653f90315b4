//! Naive direct definitions used as test oracles (f64 accumulation), and the proptest strategy of layer
//! shapes the kernels' tests draw from.

use crate::config::{ConvSpec, LayerShape};
use proptest::prelude::*;
use std::ops::Range;

/// Direct conv: `y[co, oy, ox] = b[co] + sum W[co, ci, ky, kx] x[ci, oy*sh+ky-ph, ox*sw+kx-pw]`.
pub(crate) fn conv(s: &LayerShape, x: &[f32], w: &[f32], b: &[f32]) -> Vec<f32> {
    direct(s, x, w, b, false)
}

/// Direct transposed conv: input pixel `(iy, ix)` adds `W[ci, co, ky, kx] x[ci, iy, ix]` to output pixel
/// `(iy*sh + ky - ph, ix*sw + kx - pw)` when inside the output.
pub(crate) fn deconv(s: &LayerShape, x: &[f32], w: &[f32], b: &[f32]) -> Vec<f32> {
    direct(s, x, w, b, true)
}

/// Both definitions: `y[co, o] = b[co] + sum W(ci, co)[tap] x[ci, i]` over the pairs `(tap, i, o)` of
/// [`each_tap`], with `W(ci, co)` the `kh*kw` taps of ONNX's `[cout, cin, ..]` (conv) or `[cin, cout, ..]`
/// (transposed conv) weights.
fn direct(s: &LayerShape, x: &[f32], w: &[f32], b: &[f32], deconv: bool) -> Vec<f32> {
    let (cin, cout) = (s.cin, s.cout());
    let (pi, po) = (s.hi * s.wi, s.ho * s.wo);
    let kk = s.spec.kernel[0] * s.spec.kernel[1];
    let mut y: Vec<f64> = b
        .iter()
        .flat_map(|&v| std::iter::repeat_n(v as f64, po))
        .collect();
    for co in 0..cout {
        for ci in 0..cin {
            let pair = if deconv {
                ci * cout + co
            } else {
                co * cin + ci
            };
            let wc = &w[pair * kk..][..kk];
            each_tap(s, deconv, |t, i, o| {
                y[co * po + o] += wc[t] as f64 * x[ci * pi + i] as f64;
            });
        }
    }
    y.into_iter().map(|v| v as f32).collect()
}

/// Calls `f(tap, i, o)` for every kernel tap `tap = ky*kw + kx` and every pair of an input pixel `i` and an
/// output pixel `o` (flat indices in their planes) that the tap connects. The strided side `(sy, sx)` (a conv's
/// output, a transposed conv's input) meets the other side at `(sy*sh + ky - ph, sx*sw + kx - pw)`.
pub(crate) fn each_tap(s: &LayerShape, deconv: bool, mut f: impl FnMut(usize, usize, usize)) {
    let ([kh, kw], [sh, sw], [ph, pw]) = (s.spec.kernel, s.spec.stride, s.spec.padding);
    let (input, output) = ([s.hi, s.wi], [s.ho, s.wo]);
    let (small, big) = if deconv {
        (input, output)
    } else {
        (output, input)
    };
    for ky in 0..kh {
        for kx in 0..kw {
            for sy in 0..small[0] {
                for sx in 0..small[1] {
                    let by = (sy * sh + ky) as isize - ph as isize;
                    let bx = (sx * sw + kx) as isize - pw as isize;
                    if by < 0 || bx < 0 || by as usize >= big[0] || bx as usize >= big[1] {
                        continue;
                    }
                    let (si, bi) = (sy * small[1] + sx, by as usize * big[1] + bx as usize);
                    let (i, o) = if deconv { (si, bi) } else { (bi, si) };
                    f(ky * kw + kx, i, o);
                }
            }
        }
    }
}

/// The layer `[cin, hi, wi] -> [cout, ho, wo]` with this kernel, stride and padding (rows, cols), a transposed
/// conv when `deconv`, its output size as [`crate::FcnConfig::shapes`] computes it; `None` when the kernel does not
/// fit.
pub(crate) fn layer_shape(
    deconv: bool,
    [cin, cout]: [usize; 2],
    kernel: [usize; 2],
    stride: [usize; 2],
    padding: [usize; 2],
    [hi, wi]: [usize; 2],
) -> Option<LayerShape> {
    let out = if deconv {
        crate::config::deconv_out
    } else {
        crate::config::conv_out
    };
    let spec = ConvSpec {
        out_channels: cout,
        kernel,
        stride,
        padding,
    };
    let ho = out(hi, kernel[0], stride[0], padding[0])?;
    let wo = out(wi, kernel[1], stride[1], padding[1])?;
    Some(LayerShape {
        spec,
        cin,
        hi,
        wi,
        ho,
        wo,
    })
}

/// Conv shapes `[cin, hi, wi] -> [cout, ho, wo]` with each size and the kernel, stride and padding (rows,
/// cols) drawn from the given ranges, keeping those whose kernel fits the padded input.
pub(crate) fn conv_shapes(
    [cin, cout, hi, wi]: [Range<usize>; 4],
    [kh, kw]: [Range<usize>; 2],
    [sh, sw]: [Range<usize>; 2],
    [ph, pw]: [Range<usize>; 2],
) -> impl Strategy<Value = LayerShape> {
    ((cin, cout, hi, wi), (kh, kw, sh, sw, ph, pw)).prop_filter_map(
        "kernel larger than padded input",
        |((cin, cout, hi, wi), (kh, kw, sh, sw, ph, pw))| {
            layer_shape(false, [cin, cout], [kh, kw], [sh, sw], [ph, pw], [hi, wi])
        },
    )
}

/// Deterministic pseudo-random values in [-1, 1).
pub(crate) fn noise(n: usize, seed: u64) -> Vec<f32> {
    let mut s = seed
        .wrapping_mul(6364136223846793005)
        .wrapping_add(1442695040888963407);
    (0..n)
        .map(|_| {
            s = s
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            ((s >> 40) as f32 / (1u64 << 24) as f32) * 2.0 - 1.0
        })
        .collect()
}
