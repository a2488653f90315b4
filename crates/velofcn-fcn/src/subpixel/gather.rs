//! The transposed conv forward for few output channels (deconv6a: 2 in training, their difference in inference):
//! one GEMM for all kernel taps, then a gather.
//!
//! With `cout` this small, a tap GEMM `[cout, cin] x [cin, n]` uses each input value for only `cout` FMAs and is
//! bound by reading the input. Instead `col[(t, co), j] = sum_ci W[t][co, ci] * xp[ci, j]` is one GEMM with
//! `kh*kw*cout` rows over the whole zero-bordered input (each input value feeds `kh*kw*cout` FMAs), and output
//! pixel `(qy*sh + ry, qx*sw + rx)` of channel `co` is `b[co] + sum` over the taps `t` of its phase of
//! `col[(t, co), x_start(t) + qy*wp + qx]` (the sub-pixel decomposition, read back from `col`).

use super::{DeconvPlan, Operands, OutPtr};
use crate::gemm::{gemm, rm, rm_mut};
use crate::simd::{act, add_assign, interleave_up_to_4};
use faer::Par;
use faer::reborrow::ReborrowMut;

/// Use the gather form for at most this many output channels...
const MAX_COUT: usize = 4;
/// ...when its `col` buffer has at most this many floats (it should stay in L2).
const MAX_COL: usize = 512 * 1024;
/// Columns of `xp` per GEMM.
const CHUNK: usize = 1024;

impl DeconvPlan {
    /// Whether the gather form suits this plan's shape (see the module doc).
    pub(super) fn gather_suits(&self) -> bool {
        self.cout <= MAX_COUT && self.gather_len() <= MAX_COL
    }

    /// Scratch of the gather form: `col` (`kh*kw*cout * hp*wp`) and one output row per worker (at most 2).
    pub(super) fn gather_len(&self) -> usize {
        self.kk * self.cout * self.hp * self.wp + 2 * self.wo
    }

    /// The gather form of [`DeconvPlan::forward`]; `tmp` holds at least [`DeconvPlan::gather_len`] floats.
    pub(super) fn forward_gather(
        &self,
        op: Operands<'_>,
        tmp: &mut [f32],
        out: &OutPtr<'_>,
        par: Par,
    ) {
        let Operands { xp, wt, b, relu } = op;
        let n = self.hp * self.wp;
        let m = self.kk * self.cout;
        let col = &mut tmp[..m * n];
        // In chunks of columns, so that faer's packed copy of each chunk of `xp` stays in L2; with `par` of
        // degree > 1 the two halves of the columns run as two rayon tasks (faer's own parallel GEMM allocates).
        let wm = rm(wt, m, self.cin);
        let xm = rm(xp, self.cin, n);
        let chunks = |mut dst: faer::MatMut<'_, f32>, j0: usize| {
            let mut j = 0;
            while j < dst.ncols() {
                let c = CHUNK.min(dst.ncols() - j);
                let rhs = xm.subcols(j0 + j, c);
                gemm(dst.rb_mut().subcols_mut(j, c), false, wm, rhs, Par::Seq);
                j += c;
            }
        };
        let colm = rm_mut(col, m, n);
        if par.degree() > 1 && n >= 2 * CHUNK {
            let half = n / 2;
            let (left, right) = colm.split_at_col_mut(half);
            rayon::join(|| chunks(left, 0), || chunks(right, half));
        } else {
            chunks(colm, 0);
        }
        let (col, acc) = tmp.split_at_mut(m * n);
        let col = &*col;
        // Output rows `oy` in `ys`, every channel.
        let rows = |ys: std::ops::Range<usize>, acc: &mut [f32]| {
            for (co, &bias) in b.iter().enumerate() {
                for oy in ys.clone() {
                    // SAFETY: each `(co, oy)` row is taken once, by the one worker whose rows `oy` cover it (the
                    // workers' ranges are disjoint), and `row` is dropped before the next one.
                    let row = unsafe { out.row(co, oy * self.wo, self.wo) };
                    self.gather_row(col, co, oy, bias, relu, acc, row);
                }
            }
        };
        // With `par` of degree > 1 the two halves of the rows run as two rayon tasks, each with its own `acc`.
        if par.degree() > 1 && self.ho >= 2 {
            let (a0, a1) = acc.split_at_mut(self.wo);
            let half = self.ho / 2;
            rayon::join(
                || rows(0..half, a0),
                || rows(half..self.ho, &mut a1[..self.wo]),
            );
        } else {
            rows(0..self.ho, acc);
        }
    }

    /// Output row `oy` of channel `co` into `row`: `bias` plus its phase's taps read back from `col`, then the
    /// activation; `acc` (at least `wo` floats) holds the per-phase sums of the interleaving path.
    #[allow(clippy::too_many_arguments)]
    fn gather_row(
        &self,
        col: &[f32],
        co: usize,
        oy: usize,
        bias: f32,
        relu: bool,
        acc: &mut [f32],
        row: &mut [f32],
    ) {
        let n = self.hp * self.wp;
        let (qy, ry) = (oy / self.sh, oy % self.sh);
        let (lo, hi) = self.by_ry[ry];
        let phs = &self.phases[lo..hi];
        let tap_row = |tap: &super::Tap, len: usize| {
            let start = (tap.w_off * self.cout + co) * n + tap.x_start + qy * self.wp;
            &col[start..start + len]
        };
        if self.interleave && self.sw <= 4 && qy < phs[0].qy {
            // Each column phase's sum of taps with contiguous adds, then one interleaving store.
            let q = self.wo / self.sw;
            let acc = &mut acc[..self.sw * q];
            for (ph, a) in phs.iter().zip(acc.chunks_exact_mut(q)) {
                a.fill(0.0);
                for tap in &ph.taps {
                    add_assign(a, tap_row(tap, q));
                }
            }
            let a = |r: usize| &acc[r * q..(r + 1) * q];
            if interleave_up_to_4(self.sw, a, bias, relu, row) {
                return;
            }
        }
        row.fill(bias);
        for ph in phs {
            if qy >= ph.qy {
                continue;
            }
            for tap in &ph.taps {
                let src = tap_row(tap, ph.qx);
                for (o, &v) in row[ph.rx..].iter_mut().step_by(self.sw).zip(src) {
                    *o += v;
                }
            }
        }
        if relu {
            row.iter_mut().for_each(|v| *v = act(*v, true));
        }
    }
}
