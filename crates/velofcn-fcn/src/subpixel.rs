//! Transposed convolution as sub-pixel convolutions, without im2col or col2im.
//!
//! For output phase `(ry, rx)` (output pixels `(qy*sh + ry, qx*sw + rx)`), only kernel taps with
//! `ky = (ry + ph) mod sh (+ sh, + 2sh, ...)` contribute, and they read input row `qy + dy` with
//! `dy = (ry + ph - ky) / sh` (exact). So each phase is a stride-1 correlation over the input. The input is
//! copied once into a zero-bordered buffer `[cin, hp, wp]`; then for a tap, the input rows the phase needs are
//! one contiguous range of the flattened plane (a "wide" grid of `wp` columns whose extra columns are computed
//! and dropped), so each tap is a single GEMM `tmp[cout, len] += W_tap[cout, cin] * Xp[cin, start..start+len]`
//! on strided views with no copy. The phase result is then scattered into the output with bias and ReLU.

use crate::config::LayerShape;
use crate::gemm::{gemm, rm_mut, strided};
use faer::Par;

#[derive(Clone, Debug)]
struct Tap {
    /// `ky * kw + kx`.
    w_off: usize,
    /// Offset of the tap's first read inside one padded plane.
    x_start: usize,
}

#[derive(Clone, Debug)]
struct Phase {
    ry: usize,
    rx: usize,
    qy: usize,
    qx: usize,
    /// Wide-grid length, `(qy - 1) * wp + qx`.
    len: usize,
    taps: Vec<Tap>,
}

/// Precomputed plan of one transposed convolution for one image size.
#[derive(Clone, Debug)]
pub struct DeconvPlan {
    cin: usize,
    cout: usize,
    hi: usize,
    wi: usize,
    ho: usize,
    wo: usize,
    kk: usize,
    sh: usize,
    sw: usize,
    bt: usize,
    bl: usize,
    hp: usize,
    wp: usize,
    phases: Vec<Phase>,
}

/// Per-dimension taps of one output phase: `(k, d)` with input index `q + d`.
fn taps_1d(r: usize, k: usize, s: usize, p: usize, q: usize, n: usize) -> Vec<(usize, isize)> {
    (0..k)
        .filter(|&kk| (r + p + s * k - kk).is_multiple_of(s))
        .map(|kk| (kk, (r as isize + p as isize - kk as isize) / s as isize))
        // Drop taps that only ever read padding for this phase.
        .filter(|&(_, d)| q > 0 && (q as isize - 1 + d) >= 0 && d < n as isize)
        .collect()
}

impl DeconvPlan {
    /// Plans the deconv layer `s`.
    pub fn new(s: &LayerShape) -> Self {
        let sp = s.spec;
        let ([kh, kw], [sh, sw], [ph, pw]) = (sp.kernel, sp.stride, sp.padding);
        let count = |r: usize, o: usize, st: usize| if r < o { (o - r).div_ceil(st) } else { 0 };
        let mut raw = Vec::new();
        let (mut bt, mut bb, mut bl, mut br) = (0isize, 0isize, 0isize, 0isize);
        for ry in 0..sh {
            let qy = count(ry, s.ho, sh);
            let ty = taps_1d(ry, kh, sh, ph, qy, s.hi);
            for rx in 0..sw {
                let qx = count(rx, s.wo, sw);
                let tx = taps_1d(rx, kw, sw, pw, qx, s.wi);
                if qy == 0 || qx == 0 {
                    continue;
                }
                if !tx.is_empty() {
                    for &(_, dy) in &ty {
                        bt = bt.max(-dy);
                        bb = bb.max(qy as isize - 1 + dy - (s.hi as isize - 1));
                    }
                }
                if !ty.is_empty() {
                    for &(_, dx) in &tx {
                        bl = bl.max(-dx);
                        br = br.max(qx as isize - 1 + dx - (s.wi as isize - 1));
                    }
                }
                raw.push((ry, rx, qy, qx, ty.clone(), tx));
            }
        }
        let (bt, bl) = (bt as usize, bl as usize);
        let hp = bt + s.hi + bb as usize;
        let wp = bl + s.wi + br as usize;
        let phases = raw
            .into_iter()
            .map(|(ry, rx, qy, qx, ty, tx)| {
                let mut taps = Vec::new();
                for &(ky, dy) in &ty {
                    for &(kx, dx) in &tx {
                        let row = (dy + bt as isize) as usize;
                        let col = (dx + bl as isize) as usize;
                        taps.push(Tap {
                            w_off: ky * kw + kx,
                            x_start: row * wp + col,
                        });
                    }
                }
                Phase {
                    ry,
                    rx,
                    qy,
                    qx,
                    len: (qy - 1) * wp + qx,
                    taps,
                }
            })
            .collect();
        Self {
            cin: s.cin,
            cout: sp.out_channels,
            hi: s.hi,
            wi: s.wi,
            ho: s.ho,
            wo: s.wo,
            kk: kh * kw,
            sh,
            sw,
            bt,
            bl,
            hp,
            wp,
            phases,
        }
    }

    /// Length of the zero-bordered input buffer for one image, `cin * hp * wp`.
    pub fn padded_len(&self) -> usize {
        self.cin * self.hp * self.wp
    }

    /// Length of the per-phase scratch buffer.
    pub fn tmp_len(&self) -> usize {
        self.cout * self.phases.iter().map(|p| p.len).max().unwrap_or(0)
    }

    /// Copies `src` (`[c, hi, wi]`, one image) into channels `c0..c0+c` of the padded buffer `xp`. The border of
    /// `xp` is never written, so a buffer zeroed once stays valid.
    pub fn pad_in(&self, src: &[f32], c0: usize, xp: &mut [f32]) {
        let plane = self.hi * self.wi;
        let pplane = self.hp * self.wp;
        for (c, s) in src.chunks_exact(plane).enumerate() {
            let dst = &mut xp[(c0 + c) * pplane..(c0 + c + 1) * pplane];
            for (y, row) in s.chunks_exact(self.wi).enumerate() {
                let o = (y + self.bt) * self.wp + self.bl;
                dst[o..o + self.wi].copy_from_slice(row);
            }
        }
    }

    /// One image: `y[cout, ho, wo] = act(deconv(xp) + bias)`, `w` in ONNX ConvTranspose layout
    /// `[cin, cout, kh, kw]`.
    ///
    /// # Panics
    /// When buffer lengths do not match the plan (an internal invariant).
    #[allow(clippy::too_many_arguments)]
    pub fn forward(
        &self,
        xp: &[f32],
        w: &[f32],
        b: &[f32],
        relu: bool,
        tmp: &mut [f32],
        y: &mut [f32],
        par: Par,
    ) {
        assert_eq!(xp.len(), self.padded_len());
        assert_eq!(w.len(), self.cin * self.cout * self.kk);
        assert_eq!(y.len(), self.cout * self.ho * self.wo);
        let pplane = self.hp * self.wp;
        for ph in &self.phases {
            let t = &mut tmp[..self.cout * ph.len];
            if ph.taps.is_empty() {
                t.fill(0.0);
            }
            for (i, tap) in ph.taps.iter().enumerate() {
                let lhs = strided(
                    w,
                    tap.w_off,
                    self.cout,
                    self.cin,
                    self.kk,
                    self.cout * self.kk,
                );
                let rhs = strided(xp, tap.x_start, self.cin, ph.len, pplane, 1);
                gemm(rm_mut(t, self.cout, ph.len), i > 0, lhs, rhs, par);
            }
            self.scatter(ph, t, b, relu, y);
        }
    }

    fn scatter(&self, ph: &Phase, t: &[f32], b: &[f32], relu: bool, y: &mut [f32]) {
        let plane = self.ho * self.wo;
        for (co, (yc, tc)) in y
            .chunks_exact_mut(plane)
            .zip(t.chunks_exact(ph.len))
            .enumerate()
        {
            let bias = b[co];
            for qy in 0..ph.qy {
                let src = &tc[qy * self.wp..qy * self.wp + ph.qx];
                let row = &mut yc[(qy * self.sh + ph.ry) * self.wo..][ph.rx..];
                for (o, &v) in row.iter_mut().step_by(self.sw).zip(src) {
                    let v = v + bias;
                    *o = if relu && v < 0.0 { 0.0 } else { v };
                }
            }
        }
    }
}
