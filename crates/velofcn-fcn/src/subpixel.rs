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
use crate::gemm::{gemm, rm, rm_mut, strided};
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

    /// Length of the per-phase scratch buffer: one `[cout, len]` slot per phase.
    pub fn tmp_len(&self) -> usize {
        self.phases.len() * self.slot()
    }

    fn slot(&self) -> usize {
        self.cout * self.phases.iter().map(|p| p.len).max().unwrap_or(0)
    }

    /// Length of the tap-major weight buffer, `cin * cout * kh * kw`.
    pub fn packed_len(&self) -> usize {
        self.cin * self.cout * self.kk
    }

    /// Repacks ONNX ConvTranspose weights `[cin, cout, kh, kw]` into tap-major `[kh*kw, cout, cin]`, so that each
    /// tap's GEMM operand is a contiguous row-major matrix.
    pub fn pack_weights(&self, w: &[f32], wt: &mut [f32]) {
        assert_eq!(w.len(), self.packed_len());
        let (cin, cout, kk) = (self.cin, self.cout, self.kk);
        for (t, wt_t) in wt.chunks_exact_mut(cout * cin).enumerate() {
            for (co, row) in wt_t.chunks_exact_mut(cin).enumerate() {
                for (ci, v) in row.iter_mut().enumerate() {
                    *v = w[(ci * cout + co) * kk + t];
                }
            }
        }
    }

    /// Copies `src` (`[c, hi, wi]`, one image) into channels `c0..c0+c` of the padded buffer `xp`. The border of
    /// `xp` is never written, so a buffer zeroed once stays valid.
    pub fn pad_in(&self, src: &[f32], c0: usize, xp: &mut [f32]) {
        let plane = self.hi * self.wi;
        let pplane = self.hp * self.wp;
        let dst = &mut xp[c0 * pplane..(c0 + src.len() / plane) * pplane];
        for (s, d) in src.chunks_exact(plane).zip(dst.chunks_exact_mut(pplane)) {
            for (y, row) in s.chunks_exact(self.wi).enumerate() {
                let o = (y + self.bt) * self.wp + self.bl;
                d[o..o + self.wi].copy_from_slice(row);
            }
        }
    }

    /// One image: `y[cout, ho, wo] = act(deconv(xp) + bias)` with `wt` from [`DeconvPlan::pack_weights`].
    /// With `par` of degree > 1 the phases are spread over rayon threads (each GEMM then runs sequentially)
    /// and the scatter is split by output channel.
    ///
    /// # Panics
    /// When buffer lengths do not match the plan (an internal invariant).
    #[allow(clippy::too_many_arguments)]
    pub fn forward(
        &self,
        xp: &[f32],
        wt: &[f32],
        b: &[f32],
        relu: bool,
        tmp: &mut [f32],
        y: &mut [f32],
        par: Par,
    ) {
        use rayon::prelude::*;
        assert_eq!(xp.len(), self.padded_len());
        assert_eq!(wt.len(), self.packed_len());
        assert_eq!(y.len(), self.cout * self.ho * self.wo);
        let slot = self.slot();
        let tmp = &mut tmp[..self.phases.len() * slot];
        let parallel = par.degree() > 1;
        let gemm_par = if parallel && self.phases.len() < 2 {
            par
        } else {
            Par::Seq
        };
        let run = |(ph, t): (&Phase, &mut [f32])| self.phase_gemms(ph, xp, wt, t, gemm_par);
        if parallel {
            self.phases
                .par_iter()
                .zip(tmp.par_chunks_mut(slot))
                .for_each(run);
        } else {
            self.phases.iter().zip(tmp.chunks_mut(slot)).for_each(run);
        }
        let plane = self.ho * self.wo;
        let tmp = &*tmp;
        let scatter = |(co, yc): (usize, &mut [f32])| {
            for (ph, t) in self.phases.iter().zip(tmp.chunks(slot)) {
                self.scatter(ph, &t[co * ph.len..(co + 1) * ph.len], b[co], relu, yc);
            }
        };
        if parallel {
            y.par_chunks_mut(plane).enumerate().for_each(scatter);
        } else {
            y.chunks_mut(plane).enumerate().for_each(scatter);
        }
    }

    fn phase_gemms(&self, ph: &Phase, xp: &[f32], wt: &[f32], t: &mut [f32], par: Par) {
        let t = &mut t[..self.cout * ph.len];
        if ph.taps.is_empty() {
            t.fill(0.0);
        }
        let pplane = self.hp * self.wp;
        let wtap = self.cout * self.cin;
        for (i, tap) in ph.taps.iter().enumerate() {
            let lhs = rm(&wt[tap.w_off * wtap..], self.cout, self.cin);
            let rhs = strided(xp, tap.x_start, self.cin, ph.len, pplane, 1);
            gemm(rm_mut(t, self.cout, ph.len), i > 0, lhs, rhs, par);
        }
    }

    /// Writes one channel of one phase: `yc[(qy*sh + ry)*wo + qx*sw + rx] = act(tc[qy*wp + qx] + bias)`.
    fn scatter(&self, ph: &Phase, tc: &[f32], bias: f32, relu: bool, yc: &mut [f32]) {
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
