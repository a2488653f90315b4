//! One block of phase rows of [`DeconvPlan::forward_pair`]'s tap-GEMM form: the GEMMs of the block's phases
//! into the worker's scratch, then their scatter (or interleave) into the output with bias and ReLU.

use super::{DeconvPlan, Operands, OutPtr, Phase};
use crate::gemm::{gemm, rm, rm_mut, strided};
use crate::simd::{act, interleave_phases};
use faer::Par;

impl DeconvPlan {
    /// Rows `q0..q0 + rows` of the phases of one row phase (`phs`, column phases ascending): their GEMMs, each
    /// into its own slot of `t`, then the scatter into the output with bias and ReLU.
    pub(super) fn row_block(
        &self,
        phs: &[Phase],
        q0: usize,
        rows: usize,
        op: Operands<'_>,
        t: &mut [f32],
        out: &OutPtr<'_>,
    ) {
        let Operands { xp, wt, b, relu } = op;
        let slot = self.slot();
        let Some(first) = phs.first() else { return };
        if q0 >= first.qy {
            return;
        }
        let q1 = (q0 + rows).min(first.qy);
        if !self.shifts.is_empty() {
            // Phase rx's block is `t[rx*cout*n..]`, so consecutive phases' rows have one stride.
            let n = (q1 - q0 - 1) * self.wp + first.qx;
            self.gemms_shifted(first.ry, q0, n, xp, wt, &mut t[..self.sw * self.cout * n]);
        } else {
            for (ph, ts) in phs.iter().zip(t.chunks_exact_mut(slot)) {
                self.gemms(ph, q0, q1, xp, wt, ts);
            }
        }
        let slot = if self.shifts.is_empty() {
            slot
        } else {
            self.cout * ((q1 - q0 - 1) * self.wp + first.qx)
        };
        if !self.interleave {
            for (ph, ts) in phs.iter().zip(t.chunks_exact(slot)) {
                let n = (q1 - q0 - 1) * self.wp + ph.qx;
                for (co, tc) in ts[..self.cout * n].chunks_exact(n).enumerate() {
                    let bias = b[co];
                    for qy in q0..q1 {
                        let src = &tc[(qy - q0) * self.wp..(qy - q0) * self.wp + ph.qx];
                        let base = (qy * self.sh + ph.ry) * self.wo + ph.rx;
                        for (qx, &v) in src.iter().enumerate() {
                            // SAFETY: element `(co, (qy*sh + ry)*wo + qx*sw + rx)` belongs to this phase and
                            // phase row `qy`, which only this worker handles (`forward_pair` gives each worker
                            // its own blocks of `qy`); no row slice is alive here.
                            unsafe { out.write(co, base + qx * self.sw, act(v + bias, relu)) };
                        }
                    }
                }
            }
            return;
        }
        // All column phases present, each `qx = wo / sw` wide: output row `qy*sh + ry` is the interleave of
        // the phases' rows `qy`.
        let qx = first.qx;
        let n = (q1 - q0 - 1) * self.wp + qx;
        for (co, &bias) in b.iter().enumerate() {
            for qy in q0..q1 {
                let off = co * n + (qy - q0) * self.wp;
                // SAFETY: output row `qy*sh + ry` of channel `co` is made of this row phase's phases at phase
                // row `qy`, which only this worker handles (`forward_pair` gives each worker its own blocks of
                // `qy`), and `dst` is dropped before the next row is taken.
                let dst = unsafe { out.row(co, (qy * self.sh + first.ry) * self.wo, self.wo) };
                let src = |rx: usize| &t[rx * slot + off..rx * slot + off + qx];
                interleave_phases(self.sw, src, bias, relu, dst);
            }
        }
    }

    /// The tap GEMMs of rows `q0..q1` of one phase into `t` (`[cout, (q1-q0-1)*wp + qx]`, wide grid).
    fn gemms(&self, ph: &Phase, q0: usize, q1: usize, xp: &[f32], wt: &[f32], t: &mut [f32]) {
        let n = (q1 - q0 - 1) * self.wp + ph.qx;
        let t = &mut t[..self.cout * n];
        if ph.taps.is_empty() {
            t.fill(0.0);
        }
        let pplane = self.hp * self.wp;
        let wtap = self.cout * self.cin;
        for (i, tap) in ph.taps.iter().enumerate() {
            let lhs = rm(&wt[tap.w_off * wtap..], self.cout, self.cin);
            let rhs = strided(xp, tap.x_start + q0 * self.wp, self.cin, n, pplane, 1);
            gemm(rm_mut(t, self.cout, n), i > 0, lhs, rhs, Par::Seq);
        }
    }
}
