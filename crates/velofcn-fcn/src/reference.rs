//! Naive direct definitions used as test oracles (f64 accumulation).

use crate::config::{ConvSpec, LayerShape};

/// Direct conv: `y[co, oy, ox] = b[co] + sum W[co, ci, ky, kx] x[ci, oy*sh+ky-ph, ox*sw+kx-pw]`.
pub(crate) fn conv(s: &LayerShape, x: &[f32], w: &[f32], b: &[f32]) -> Vec<f32> {
    let ConvSpec {
        kernel: [kh, kw],
        stride: [sh, sw],
        padding: [ph, pw],
        ..
    } = s.spec;
    let cout = s.cout();
    let mut y = vec![0.0; cout * s.ho * s.wo];
    for co in 0..cout {
        for oy in 0..s.ho {
            for ox in 0..s.wo {
                let mut acc = b[co] as f64;
                for ci in 0..s.cin {
                    for ky in 0..kh {
                        for kx in 0..kw {
                            let iy = (oy * sh + ky) as isize - ph as isize;
                            let ix = (ox * sw + kx) as isize - pw as isize;
                            if iy < 0 || ix < 0 || iy as usize >= s.hi || ix as usize >= s.wi {
                                continue;
                            }
                            let xv = x[(ci * s.hi + iy as usize) * s.wi + ix as usize] as f64;
                            acc += w[((co * s.cin + ci) * kh + ky) * kw + kx] as f64 * xv;
                        }
                    }
                }
                y[(co * s.ho + oy) * s.wo + ox] = acc as f32;
            }
        }
    }
    y
}

/// Direct transposed conv: input pixel `(iy, ix)` adds `W[ci, co, ky, kx] x[ci, iy, ix]` to output pixel
/// `(iy*sh + ky - ph, ix*sw + kx - pw)` when inside the output.
pub(crate) fn deconv(s: &LayerShape, x: &[f32], w: &[f32], b: &[f32]) -> Vec<f32> {
    let ConvSpec {
        kernel: [kh, kw],
        stride: [sh, sw],
        padding: [ph, pw],
        ..
    } = s.spec;
    let cout = s.cout();
    let mut y: Vec<f64> = (0..cout * s.ho * s.wo)
        .map(|i| b[i / (s.ho * s.wo)] as f64)
        .collect();
    for ci in 0..s.cin {
        for iy in 0..s.hi {
            for ix in 0..s.wi {
                let xv = x[(ci * s.hi + iy) * s.wi + ix] as f64;
                for co in 0..cout {
                    for ky in 0..kh {
                        for kx in 0..kw {
                            let oy = (iy * sh + ky) as isize - ph as isize;
                            let ox = (ix * sw + kx) as isize - pw as isize;
                            if oy < 0 || ox < 0 || oy as usize >= s.ho || ox as usize >= s.wo {
                                continue;
                            }
                            y[(co * s.ho + oy as usize) * s.wo + ox as usize] +=
                                w[((ci * cout + co) * kh + ky) * kw + kx] as f64 * xv;
                        }
                    }
                }
            }
        }
    }
    y.into_iter().map(|v| v as f32).collect()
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
