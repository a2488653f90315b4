//! Transposed convolution as sub-pixel convolutions, without im2col or col2im.
//!
//! For output phase `(ry, rx)` (output pixels `(qy*sh + ry, qx*sw + rx)`), only kernel taps with
//! `ky = (ry + ph) mod sh (+ sh, + 2sh, ...)` contribute, and they read input row `qy + dy` with
//! `dy = (ry + ph - ky) / sh` (exact). So each phase is a stride-1 correlation over the input. The input is
//! copied once into a zero-bordered buffer `[cin, hp, wp]`; then for a tap, the input rows the phase needs are
//! one contiguous range of the flattened plane (a "wide" grid of `wp` columns whose extra columns are computed
//! and dropped), so each tap is one GEMM `tmp[cout, n] += W_tap[cout, cin] * Xp[cin, start..start+n]` on a
//! strided view with no copy (`W_tap` comes from a tap-major repack of the weights). Phases are processed in
//! blocks of rows of about 1024 wide-grid columns, so both operands stay in L2. A block's `sw` column phases of
//! one row phase are computed together (the taps of all of them that read the same input shift as one GEMM,
//! `shifts` submodule) and then interleaved into whole output rows with bias and ReLU (contiguous stores; a strided
//! per-phase scatter only where the phases do not tile the row). Where every phase reads two input rows (the
//! network's kernel 4 over stride 2), the pairs of phase rows run in Winograd F(2, 2) form instead (`winograd`
//! submodule): 3 GEMMs where the direct form has 4.

use crate::config::LayerShape;
use faer::Par;

mod block;
mod gather;
pub(crate) mod out;
mod shifts;
mod winograd;

pub(crate) use out::OutPtr;

/// Target width (wide-grid columns) of one GEMM block.
const BLOCK_COLS: usize = 1024;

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
    taps: Vec<Tap>,
}

/// The read-only operands of one forward: the zero-bordered input, the packed weights, the bias, and whether a
/// ReLU follows.
#[derive(Clone, Copy)]
struct Operands<'a> {
    xp: &'a [f32],
    wt: &'a [f32],
    b: &'a [f32],
    relu: bool,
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
    /// `phases[by_ry[ry].0..by_ry[ry].1]` are the phases of output row phase `ry` (rx ascending).
    by_ry: Vec<(usize, usize)>,
    /// Every row phase has all `sw` column phases, each `wo / sw` wide: a block's phases are interleaved
    /// into whole output rows with contiguous stores.
    interleave: bool,
    /// [`DeconvPlan::forward`] uses the gather form of [`gather`] (few output channels).
    gather: bool,
    /// Per row phase, the tap GEMMs grouped by input shift (`subpixel::shifts`); empty when not used.
    shifts: Vec<Vec<shifts::ShiftGroup>>,
    /// Per row phase, the Winograd form (`subpixel::winograd`); empty when not used. It takes precedence over
    /// `shifts`.
    wino: Vec<winograd::WinoRow>,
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
                    taps,
                }
            })
            .collect::<Vec<Phase>>();
        let by_ry = (0..sh)
            .map(|ry| {
                let lo = phases
                    .iter()
                    .position(|p| p.ry >= ry)
                    .unwrap_or(phases.len());
                let hi = phases
                    .iter()
                    .position(|p| p.ry > ry)
                    .unwrap_or(phases.len());
                (lo, hi)
            })
            .collect();
        let interleave = s.wo.is_multiple_of(sw)
            && phases.len() == sh * sw
            && phases.iter().all(|p| p.qx * sw == s.wo);
        let mut plan = Self {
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
            by_ry,
            interleave,
            gather: false,
            shifts: Vec::new(),
            wino: Vec::new(),
        };
        plan.gather = plan.gather_suits();
        plan.shifts = plan.plan_shifts();
        plan.wino = plan.plan_winograd();
        plan
    }

    /// The same plan with the gather form forced on or off (tests run both forms on every shape).
    #[cfg(test)]
    pub(crate) fn with_gather(mut self, on: bool) -> Self {
        self.gather = on;
        self.shifts = self.plan_shifts();
        self.wino = self.plan_winograd();
        self
    }

    /// The same plan without the Winograd form (tests run both forms).
    #[cfg(test)]
    pub(crate) fn without_winograd(mut self) -> Self {
        self.wino.clear();
        self
    }

    /// Whether the plan runs in Winograd form.
    #[cfg(test)]
    pub(crate) fn uses_winograd(&self) -> bool {
        !self.wino.is_empty()
    }

    /// The same plan without the shift-grouped tap GEMMs (tests run both forms).
    #[cfg(test)]
    pub(crate) fn without_shifts(mut self) -> Self {
        self.shifts.clear();
        self.wino.clear();
        self
    }

    /// Length of the zero-bordered input buffer for one image, `cin * hp * wp`.
    pub fn padded_len(&self) -> usize {
        self.cin * self.hp * self.wp
    }

    /// Rows of a phase processed by one GEMM block: about [`BLOCK_COLS`] wide-grid columns, so that the
    /// block's operands stay in L2.
    fn block_rows(&self) -> usize {
        (BLOCK_COLS / self.wp).max(1)
    }

    /// Scratch of one phase's block, `[cout, block len]`.
    fn slot(&self) -> usize {
        let qx = self.phases.iter().map(|p| p.qx).max().unwrap_or(0);
        self.cout * ((self.block_rows() - 1) * self.wp + qx)
    }

    /// Scratch for one worker: one slot per column phase of a row phase.
    fn worker_slot(&self) -> usize {
        self.sw * self.slot()
    }

    /// Length of the scratch buffer for up to `workers` parallel workers.
    pub fn tmp_len(&self, workers: usize) -> usize {
        if self.gather {
            return self.gather_len();
        }
        if !self.wino.is_empty() {
            return workers.max(1) * self.wino_worker_slot();
        }
        workers.max(1) * self.worker_slot()
    }

    /// Length of the packed weight buffer: `cin * cout * kh * kw` tap-major, or 3 blocks per 2 taps in
    /// Winograd form.
    pub fn packed_len(&self) -> usize {
        if !self.wino.is_empty() {
            return self.wino_blocks() * self.cin * self.cout;
        }
        self.cin * self.cout * self.kk
    }

    /// Repacks ONNX ConvTranspose weights `[cin, cout, kh, kw]` into `[cout, cin]` blocks, one per kernel tap, so
    /// that each tap's GEMM operand is a contiguous row-major matrix: tap-major `[kh*kw, cout, cin]`, or in
    /// shift-group order when the plan groups its taps by input shift.
    pub fn pack_weights(&self, w: &[f32], wt: &mut [f32]) {
        self.pack_weights_pair(w, &[], wt);
    }

    /// [`DeconvPlan::pack_weights`] for a plan of two layers with concatenated output channels: `wa` is
    /// `[cin, ca, kh, kw]`, `wb` is `[cin, cout - ca, kh, kw]`; output channel `co < ca` is `wa`'s `co`.
    ///
    /// # Panics
    /// When the lengths do not add up to the plan's (an internal invariant).
    pub fn pack_weights_pair(&self, wa: &[f32], wb: &[f32], wt: &mut [f32]) {
        let (cin, cout, kk) = (self.cin, self.cout, self.kk);
        assert_eq!(wa.len() + wb.len(), cin * cout * kk);
        assert_eq!(wt.len(), self.packed_len());
        assert_eq!(wa.len() % (cin * kk).max(1), 0);
        let ca = wa.len() / (cin * kk).max(1);
        if !self.wino.is_empty() {
            self.pack_winograd(wa, wb, ca, wt);
            return;
        }
        if !self.shifts.is_empty() {
            self.pack_shifts(wa, wb, ca, wt);
            return;
        }
        for (t, block) in wt.chunks_exact_mut(cout * cin).enumerate() {
            self.pack_tap(wa, wb, ca, t, block);
        }
    }

    /// Kernel tap `t`'s `[cout, cin]` block of the packed weights: output channel `co < ca` from `wa`
    /// (`[cin, ca, kh, kw]`), the others from `wb` (`[cin, cout - ca, kh, kw]`).
    fn pack_tap(&self, wa: &[f32], wb: &[f32], ca: usize, t: usize, block: &mut [f32]) {
        let (cin, cout, kk) = (self.cin, self.cout, self.kk);
        for (co, row) in block.chunks_exact_mut(cin).enumerate() {
            let (w, c, k) = if co < ca {
                (wa, ca, co)
            } else {
                (wb, cout - ca, co - ca)
            };
            for (ci, v) in row.iter_mut().enumerate() {
                *v = w[(ci * c + k) * kk + t];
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
    /// Work is cut into blocks of phase rows (GEMMs on L2-sized operands, then an immediate scatter); with `par`
    /// of degree > 1 the blocks are split over that many rayon tasks (as many as `tmp` has slots for), each
    /// running its GEMMs sequentially.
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
        self.forward_pair(xp, wt, b, relu, tmp, y, &mut [], par);
    }

    /// [`DeconvPlan::forward`] with the output channels split over two buffers: the first
    /// `ya.len() / (ho*wo)` channels go to `ya`, the rest to `yb` (two layers with the same input and geometry,
    /// planned as one with their output channels concatenated, like deconv5a and deconv5b).
    ///
    /// # Panics
    /// When buffer lengths do not match the plan (an internal invariant).
    #[allow(clippy::too_many_arguments)]
    pub fn forward_pair(
        &self,
        xp: &[f32],
        wt: &[f32],
        b: &[f32],
        relu: bool,
        tmp: &mut [f32],
        ya: &mut [f32],
        yb: &mut [f32],
        par: Par,
    ) {
        let plane = self.ho * self.wo;
        assert_eq!(xp.len(), self.padded_len());
        assert_eq!(wt.len(), self.packed_len());
        assert!(ya.len() + yb.len() == self.cout * plane && ya.len().is_multiple_of(plane.max(1)));
        assert_eq!(b.len(), self.cout);
        let out = OutPtr::new(ya, yb, plane);
        let out = &out;
        let op = Operands { xp, wt, b, relu };
        if self.gather {
            self.forward_gather(op, tmp, out, par);
            return;
        }
        if !self.wino.is_empty() {
            self.forward_winograd(op, tmp, out, par);
            return;
        }
        let max_qy = self.phases.iter().map(|p| p.qy).max().unwrap_or(0);
        let wslot = self.worker_slot();
        for_each_share(max_qy, self.block_rows(), wslot, tmp, par, |q0, n, t| {
            for &(lo, hi) in &self.by_ry {
                self.row_block(&self.phases[lo..hi], q0, n, op, t, out);
            }
        });
    }
}

/// Splits rows `0..total` into equal shares, one per worker (at most `par`'s degree, and as many as `tmp` has
/// slots of `wslot` floats for), cuts each share into equal blocks of at most `block` rows, and calls
/// `f(first, rows, slot)` for each block on its worker, with the worker's own slot of `tmp`. Equal shares, not
/// whole blocks of `block` (which would give one worker 21 of deconv6b's 32 rows and the other 11); the shares
/// are disjoint, which is the contract of the forwards' writes through `OutPtr`.
fn for_each_share(
    total: usize,
    block: usize,
    wslot: usize,
    tmp: &mut [f32],
    par: Par,
    f: impl Fn(usize, usize, &mut [f32]) + Sync,
) {
    use rayon::prelude::*;
    let workers = par.degree().clamp(1, (tmp.len() / wslot.max(1)).max(1));
    let share = |w: usize| w * total / workers;
    let work = |(w, t): (usize, &mut [f32])| {
        let (lo, hi) = (share(w), share(w + 1));
        if hi == lo {
            return;
        }
        let rows = (hi - lo).div_ceil((hi - lo).div_ceil(block.max(1)));
        for first in (lo..hi).step_by(rows) {
            f(first, rows.min(hi - first), &mut *t);
        }
    };
    if workers > 1 {
        tmp.par_chunks_mut(wslot)
            .take(workers)
            .enumerate()
            .for_each(work);
    } else {
        work((0, &mut tmp[..wslot]));
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::ConvSpec;
    use crate::reference::{deconv, noise};

    /// The network's transposed-conv geometries with few channels: deconv4 (8 x 32 up 2 x 2, kernel 4 x 4),
    /// deconv5 (16 x 64) and deconv6b (32 x 128 up 2 x 4, kernel 4 x 8). deconv6b's 32 phase rows go in blocks
    /// of 7 (direct form) or 3 tile rows (Winograd form), so the workers' shares are several blocks each and
    /// do not fall on block edges. Both forms on every worker count give the direct transposed convolution.
    #[test]
    fn forward_on_any_worker_count_equals_the_direct_deconv() {
        let geometries = [
            ([4, 4], [2, 2], [1, 1], [8, 32]),
            ([4, 4], [2, 2], [1, 1], [16, 64]),
            ([4, 8], [2, 4], [1, 2], [32, 128]),
        ];
        for (kernel, stride, padding, [hi, wi]) in geometries {
            let spec = ConvSpec {
                out_channels: 3,
                kernel,
                stride,
                padding,
            };
            let (ho, wo) = (hi * stride[0], wi * stride[1]);
            let s = LayerShape {
                spec,
                cin: 4,
                hi,
                wi,
                ho,
                wo,
            };
            let (x, w, b) = (
                noise(s.cin * s.hi * s.wi, 1),
                noise(s.weight_len(), 2),
                noise(3, 3),
            );
            let want = deconv(&s, &x, &w, &b);
            let plan = DeconvPlan::new(&s).with_gather(false);
            assert!(plan.uses_winograd(), "{s:?}");
            for plan in [plan.clone(), plan.without_winograd()] {
                let mut xp = vec![0.0; plan.padded_len()];
                plan.pad_in(&x, 0, &mut xp);
                let mut wt = vec![0.0; plan.packed_len()];
                plan.pack_weights(&w, &mut wt);
                for workers in [1, 2, 3, 5] {
                    let mut tmp = vec![f32::NAN; plan.tmp_len(workers)];
                    let mut y = vec![f32::NAN; want.len()];
                    plan.forward(&xp, &wt, &b, false, &mut tmp, &mut y, Par::rayon(workers));
                    for (i, (a, e)) in y.iter().zip(&want).enumerate() {
                        assert!(
                            (a - e).abs() <= 1e-5 * (1.0 + e.abs()),
                            "{hi}x{wi}, winograd {}, {workers} workers, at {i}: {a} vs {e}",
                            plan.uses_winograd()
                        );
                    }
                }
            }
        }
    }
}
