//! Tap GEMMs grouped by input shift, when every row phase has all its column phases.
//!
//! Tap `(ky, kx)` of phase `(ry, rx)` reads the zero-bordered input at a shift `x_start` that depends only on
//! `(dy, dx)`, and the column phases of one row phase that use a shift are a contiguous range of `rx` (1-D taps
//! of one shift cover an interval of phases). So with phase `rx`'s output block at `t[rx*cout*n..]`, the taps of
//! one shift for phases `rx_lo..rx_hi` form ONE GEMM `t[(rx, co), j] += W[(rx, co), ci] * xp[ci, x_start + j]`
//! with `(rx_hi - rx_lo)*cout` rows: the same multiply-adds as one GEMM per tap, but faer packs each input
//! block once per shift instead of once per tap and reuses it for more output rows (deconv6b: 6 GEMMs of 96 or
//! 48 rows per row phase instead of 16 of 24).

use super::DeconvPlan;
use crate::gemm::{gemm, rm, rm_mut, strided};
use faer::Par;

/// The taps of one input shift for a contiguous range of column phases of one row phase.
#[derive(Clone, Debug)]
pub(super) struct ShiftGroup {
    /// First column phase (index into the row phase's phases, `rx` order).
    rx_lo: usize,
    /// Number of column phases.
    count: usize,
    /// Offset of the shift's first read inside one padded plane.
    x_start: usize,
    /// First `[cout, cin]` block of the group in the packed weights; phase `rx_lo + i` uses block `pos + i`.
    pos: usize,
    /// Kernel tap `ky*kw + kx` of each phase of the group.
    w_offs: Vec<usize>,
}

impl DeconvPlan {
    /// Shift groups per row phase, or none when the plan is not in interleave form (a phase missing or of
    /// another width), uses the gather form, or a shift's phases are not contiguous.
    pub(super) fn plan_shifts(&self) -> Vec<Vec<ShiftGroup>> {
        if !self.interleave || self.gather {
            return Vec::new();
        }
        let mut pos = 0;
        let mut all = Vec::new();
        for &(lo, hi) in &self.by_ry {
            let phs = &self.phases[lo..hi];
            let mut starts: Vec<usize> = phs
                .iter()
                .flat_map(|p| p.taps.iter().map(|t| t.x_start))
                .collect();
            starts.sort_unstable();
            starts.dedup();
            let mut groups = Vec::new();
            for x in starts {
                let using: Vec<(usize, usize)> = phs
                    .iter()
                    .enumerate()
                    .filter_map(|(i, p)| {
                        p.taps.iter().find(|t| t.x_start == x).map(|t| (i, t.w_off))
                    })
                    .collect();
                let contiguous = using.windows(2).all(|w| w[1].0 == w[0].0 + 1);
                // Two taps of one phase with one shift cannot happen (the shift fixes (dy, dx), hence (ky, kx)).
                if !contiguous {
                    return Vec::new();
                }
                groups.push(ShiftGroup {
                    rx_lo: using[0].0,
                    count: using.len(),
                    x_start: x,
                    pos,
                    w_offs: using.iter().map(|u| u.1).collect(),
                });
                pos += using.len();
            }
            all.push(groups);
        }
        if pos > self.kk {
            return Vec::new();
        }
        all
    }

    /// [`DeconvPlan::pack_weights_pair`] in shift-group order: block `g.pos + i` is kernel tap `g.w_offs[i]`.
    pub(super) fn pack_shifts(&self, wa: &[f32], wb: &[f32], ca: usize, wt: &mut [f32]) {
        let size = self.cout * self.cin;
        wt.fill(0.0);
        for g in self.shifts.iter().flatten() {
            for (i, &t) in g.w_offs.iter().enumerate() {
                let block = &mut wt[(g.pos + i) * size..(g.pos + i + 1) * size];
                self.pack_tap(wa, wb, ca, t, block);
            }
        }
    }

    /// All tap GEMMs of rows `q0..` (`n` wide-grid columns) of row phase `ry` into `t`
    /// (`[sw, cout, n]`, phase `rx` at `rx*cout*n`).
    pub(super) fn gemms_shifted(
        &self,
        ry: usize,
        q0: usize,
        n: usize,
        xp: &[f32],
        wt: &[f32],
        t: &mut [f32],
    ) {
        t.fill(0.0);
        let (cout, cin) = (self.cout, self.cin);
        let pplane = self.hp * self.wp;
        for g in &self.shifts[ry] {
            let m = g.count * cout;
            let dst = &mut t[g.rx_lo * cout * n..(g.rx_lo + g.count) * cout * n];
            let lhs = rm(
                &wt[g.pos * cout * cin..(g.pos + g.count) * cout * cin],
                m,
                cin,
            );
            let rhs = strided(xp, g.x_start + q0 * self.wp, cin, n, pplane, 1);
            gemm(rm_mut(dst, m, n), true, lhs, rhs, Par::Seq);
        }
    }
}
