//! Winograd F(2, 2) along the phase rows: 3 tap GEMMs per pair of output rows where the direct form has 4.
//!
//! Every phase of the network's transposed convolutions (kernel 4 over stride 2 in y) reads two input rows,
//! `r0 + qy` and `r0 + qy + 1` of the zero-bordered input, with weights `Wa` and `Wb` (one `[cout, cin]` block
//! per column tap). For the phase rows `qy = 2i, 2i + 1` and the input rows `d0, d1, d2 = r0 + 2i + (0, 1, 2)`:
//!
//! ```text
//! m0 = Wa (d0 - d1)    m1 = (Wa + Wb) d1    m2 = Wb (d2 - d1)
//! y(2i) = m0 + m1 = Wa d0 + Wb d1          y(2i + 1) = m1 + m2 = Wa d1 + Wb d2
//! ```
//!
//! So a block of tile rows `i` is three transformed inputs `V_u[cin, tile rows x wp]` (whole padded rows, one per
//! tile row: the column taps stay shifts of one wide grid, as in the direct form), three GEMMs per column shift
//! into `m_u[(rx, co), n]` (the shift's column phases stacked, as in `shifts`), and then the two output rows per
//! tile. The transforms are additions of whole rows; the GEMMs do 3/4 of the direct form's multiply-adds.
//! Rounding differs from the direct sum by a few ulps of the operands (the differences `d0 - d1`).

use super::{DeconvPlan, Operands, OutPtr, for_each_share};
use crate::gemm::{gemm, rm, rm_mut, strided};
use crate::simd::{add_assign, interleave_phases};
use faer::Par;

/// Target width (wide-grid columns) of one GEMM of a block.
const BLOCK_COLS: usize = 512;

/// The column taps of one input column shift for a contiguous range of column phases of one row phase.
#[derive(Clone, Debug)]
pub(super) struct WinoGroup {
    /// First column phase (index into the row phase's phases, `rx` order).
    rx_lo: usize,
    /// Number of column phases.
    count: usize,
    /// Padded column of the shift's first read.
    col: usize,
    /// First `[cout, cin]` block of the group in the packed weights: `U_u` of phase `rx_lo + i` is block
    /// `pos + u * count + i`.
    pos: usize,
    /// Kernel taps `(Wa, Wb)` (`ky * kw + kx`, reading padded rows `r0` and `r0 + 1`) of each phase.
    taps: Vec<(usize, usize)>,
}

/// One row phase in Winograd form.
#[derive(Clone, Debug)]
pub(super) struct WinoRow {
    /// Index of the row phase's first phase in the plan's phases.
    first: usize,
    /// Padded row read by the `Wa` taps for phase row 0.
    r0: usize,
    groups: Vec<WinoGroup>,
}

impl DeconvPlan {
    /// The Winograd form of every row phase, or none when a phase does not fit it: the plan must interleave
    /// (all column phases, equal widths), not gather, have an even number of phase rows, and every phase of a
    /// row phase must read exactly rows `r0` and `r0 + 1` at each of its column shifts, with contiguous phases
    /// per shift.
    pub(super) fn plan_winograd(&self) -> Vec<WinoRow> {
        if !self.interleave || self.gather {
            return Vec::new();
        }
        let mut pos = 0;
        let mut rows = Vec::new();
        for &(lo, hi) in &self.by_ry {
            let phs = &self.phases[lo..hi];
            if phs.is_empty() || phs.iter().any(|p| p.qy % 2 != 0 || p.taps.is_empty()) {
                return Vec::new();
            }
            let r0 = phs[0].taps.iter().map(|t| t.x_start / self.wp).min();
            let Some(r0) = r0 else { return Vec::new() };
            let mut cols: Vec<usize> = phs
                .iter()
                .flat_map(|p| p.taps.iter().map(|t| t.x_start % self.wp))
                .collect();
            cols.sort_unstable();
            cols.dedup();
            let mut groups = Vec::new();
            let mut used = 0;
            for col in cols {
                let at = |p: &super::Phase, r: usize| {
                    p.taps
                        .iter()
                        .find(|t| t.x_start == r * self.wp + col)
                        .map(|t| t.w_off)
                };
                let mut using = Vec::new();
                for (i, p) in phs.iter().enumerate() {
                    match (at(p, r0), at(p, r0 + 1)) {
                        (Some(a), Some(b)) => using.push((i, (a, b))),
                        (None, None) => {}
                        _ => return Vec::new(),
                    }
                }
                if !using.windows(2).all(|w| w[1].0 == w[0].0 + 1) {
                    return Vec::new();
                }
                used += 2 * using.len();
                groups.push(WinoGroup {
                    rx_lo: using[0].0,
                    count: using.len(),
                    col,
                    pos,
                    taps: using.iter().map(|u| u.1).collect(),
                });
                pos += 3 * using.len();
            }
            // Every tap of the row phase is in a group (no third row, no odd tap).
            if used != phs.iter().map(|p| p.taps.len()).sum::<usize>() {
                return Vec::new();
            }
            rows.push(WinoRow {
                first: lo,
                r0,
                groups,
            });
        }
        rows
    }

    /// Number of `[cout, cin]` blocks of the Winograd weights.
    pub(super) fn wino_blocks(&self) -> usize {
        self.wino
            .iter()
            .flat_map(|r| &r.groups)
            .map(|g| 3 * g.count)
            .sum()
    }

    /// Tile rows (pairs of phase rows) of one block.
    fn wino_tile_rows(&self) -> usize {
        (BLOCK_COLS / self.wp).max(1)
    }

    /// Scratch of one worker: `V_u` then `m_u`, three of each.
    pub(super) fn wino_worker_slot(&self) -> usize {
        let nt = self.wino_tile_rows();
        let qx = self.phases.iter().map(|p| p.qx).max().unwrap_or(0);
        3 * self.cin * nt * self.wp + 3 * self.sw * self.cout * ((nt - 1) * self.wp + qx)
    }

    /// [`DeconvPlan::pack_weights_pair`] in Winograd form: `U_0 = Wa`, `U_1 = Wa + Wb`, `U_2 = Wb`.
    pub(super) fn pack_winograd(&self, wa: &[f32], wb: &[f32], ca: usize, wt: &mut [f32]) {
        let size = self.cout * self.cin;
        for g in self.wino.iter().flat_map(|r| &r.groups) {
            for (i, &(ta, tb)) in g.taps.iter().enumerate() {
                let at = |u: usize| (g.pos + u * g.count + i) * size;
                let (lo, hi) = wt.split_at_mut(at(1));
                let (u1, u2) = hi.split_at_mut(at(2) - at(1));
                let (u0, u1, u2) = (&mut lo[at(0)..][..size], &mut u1[..size], &mut u2[..size]);
                self.pack_tap(wa, wb, ca, ta, u0);
                self.pack_tap(wa, wb, ca, tb, u2);
                u1.copy_from_slice(u0);
                add_assign(u1, u2);
            }
        }
    }

    /// [`DeconvPlan::forward_pair`]'s blocks in Winograd form: each worker takes an equal share of the tile rows
    /// of every row phase (`for_each_share`: disjoint phase rows, the contract of the writes through `out`).
    pub(super) fn forward_winograd(
        &self,
        op: Operands<'_>,
        tmp: &mut [f32],
        out: &OutPtr<'_>,
        par: Par,
    ) {
        let tiles = self.phases.iter().map(|p| p.qy).max().unwrap_or(0) / 2;
        let wslot = self.wino_worker_slot();
        for_each_share(
            tiles,
            self.wino_tile_rows(),
            wslot,
            tmp,
            par,
            |i0, nt, t| {
                for row in &self.wino {
                    self.wino_block(row, i0, nt, op, t, out);
                }
            },
        );
    }

    /// Tile rows `i0..i0 + nt` of one row phase.
    fn wino_block(
        &self,
        row: &WinoRow,
        i0: usize,
        nt: usize,
        op: Operands<'_>,
        t: &mut [f32],
        out: &OutPtr<'_>,
    ) {
        let Operands { xp, wt, b, relu } = op;
        let (cin, cout, wp) = (self.cin, self.cout, self.wp);
        let first = &self.phases[row.first];
        // Row phases may differ in length (odd `ho`): this one has `qy / 2` tile rows.
        let nt = nt.min((first.qy / 2).saturating_sub(i0));
        if nt == 0 {
            return;
        }
        let span = nt * wp;
        let (v, m) = t.split_at_mut(3 * cin * span);
        let pplane = self.hp * wp;
        // V_u[ci, k*wp + c] from padded rows d0, d1, d2 = r0 + 2(i0 + k) + (0, 1, 2).
        for ci in 0..cin {
            let plane = &xp[ci * pplane..(ci + 1) * pplane];
            for k in 0..nt {
                let r = row.r0 + 2 * (i0 + k);
                let d = |j: usize| &plane[(r + j) * wp..(r + j + 1) * wp];
                let at = |u: usize| (u * cin + ci) * span + k * wp;
                let (v0, rest) = v.split_at_mut(at(1));
                let (v1, v2) = rest.split_at_mut(at(2) - at(1));
                let (v0, v1, v2) = (&mut v0[at(0)..][..wp], &mut v1[..wp], &mut v2[..wp]);
                for (((a, bb), c), (x0, (x1, x2))) in v0
                    .iter_mut()
                    .zip(v1)
                    .zip(v2)
                    .zip(d(0).iter().zip(d(1).iter().zip(d(2))))
                {
                    *a = x0 - x1;
                    *bb = *x1;
                    *c = x2 - x1;
                }
            }
        }
        // The GEMMs run over V's own wide grid, `nt` tile rows of `wp`: m_u is `[(rx, co), (nt - 1)*wp + qx]`,
        // tile row k at column `k*wp`.
        let nv = (nt - 1) * wp + first.qx;
        let mlen = self.sw * cout * nv;
        let m = &mut m[..3 * mlen];
        m.fill(0.0);
        let size = cout * cin;
        for g in &row.groups {
            let rows = g.count * cout;
            for u in 0..3 {
                let dst = &mut m[u * mlen + g.rx_lo * cout * nv..][..rows * nv];
                let lhs = rm(&wt[(g.pos + u * g.count) * size..], rows, cin);
                let rhs = strided(
                    &v[u * cin * span..(u + 1) * cin * span],
                    g.col,
                    cin,
                    nv,
                    span,
                    1,
                );
                gemm(rm_mut(dst, rows, nv), true, lhs, rhs, Par::Seq);
            }
        }
        let (m0, rest) = m.split_at_mut(mlen);
        let (m1, m2) = rest.split_at_mut(mlen);
        add_assign(m0, m1);
        add_assign(m2, m1);
        let qx = first.qx;
        for (co, &bias) in b.iter().enumerate() {
            for k in 0..nt {
                for (half, mh) in [(0, &*m0), (1, &*m2)] {
                    let qy = 2 * (i0 + k) + half;
                    let off = co * nv + k * wp;
                    // SAFETY: output row `qy*sh + ry` of channel `co` is made of this row phase's phases at
                    // phase row `qy`, which only this worker handles (`forward_winograd` gives each worker its
                    // own tile rows), and `dst` is dropped before the next row is taken.
                    let dst = unsafe { out.row(co, (qy * self.sh + first.ry) * self.wo, self.wo) };
                    let src = |rx: usize| &mh[rx * cout * nv + off..][..qx];
                    interleave_phases(self.sw, src, bias, relu, dst);
                }
            }
        }
    }
}
