//! Strided convolution forward without a strided gather: space-to-depth, then an im2col made of contiguous row
//! copies, then one GEMM per block of output rows.
//!
//! Tap `ky` of a conv with stride `sh` and padding `ph` reads input row `oy*sh + ky - ph = (oy + dy)*sh + ry`
//! with `ry = (ky - ph) mod sh` and `dy = floor((ky - ph) / sh)` (columns alike). So after the input is
//! rearranged once into zero-bordered phase planes `Z[ci, ry, rx][qz, qx] = x[ci][qz*sh + ry][qx*sw + rx]`
//! (space-to-depth), every row of the im2col matrix is, for each output row, a contiguous run of `wo` values of
//! one phase plane: the im2col is `cin*kh*kw*ho` `memcpy`s instead of a strided gather. The GEMM
//! `y[cout, n] = W[cout, cin*kh*kw] * col[.., n]` of each block of output rows writes straight into the output,
//! then bias and ReLU are applied to the block while it is in cache.

use crate::config::LayerShape;
use crate::gemm::{gemm, rm, rm_mut};
use crate::simd::{act, gather_scaled};
use faer::Par;
use faer::reborrow::ReborrowMut;

/// Target size (floats) of one block's im2col matrix, so that it and faer's packed copy of it stay in L2.
const BLOCK_FLOATS: usize = 96 * 1024;

/// Precomputed plan of one convolution for one image size.
#[derive(Clone, Debug)]
pub struct ConvPlan {
    cin: usize,
    cout: usize,
    hi: usize,
    wi: usize,
    ho: usize,
    wo: usize,
    sh: usize,
    sw: usize,
    /// Phase plane rows / cols; plane row `i` holds `qz = i + zr0`, plane col `j` holds `qx = j + zc0`.
    hz: usize,
    wz: usize,
    zr0: isize,
    zc0: isize,
    /// Per im2col row `(ci*kh + ky)*kw + kx`: offset in the phase buffer of its value for output pixel (0, 0).
    offs: Vec<usize>,
    /// Output rows per GEMM block.
    block_rows: usize,
}

/// `(r, d)` with `t = d*s + r`, `0 <= r < s`.
fn split(t: isize, s: usize) -> (usize, isize) {
    let s = s as isize;
    (t.rem_euclid(s) as usize, t.div_euclid(s))
}

impl ConvPlan {
    /// Plans the conv layer `s`.
    pub fn new(s: &LayerShape) -> Self {
        let sp = s.spec;
        let ([kh, kw], [sh, sw], [ph, pw]) = (sp.kernel, sp.stride, sp.padding);
        let dy: Vec<(usize, isize)> = (0..kh)
            .map(|k| split(k as isize - ph as isize, sh))
            .collect();
        let dx: Vec<(usize, isize)> = (0..kw)
            .map(|k| split(k as isize - pw as isize, sw))
            .collect();
        let range = |v: &[(usize, isize)]| {
            let lo = v.iter().map(|p| p.1).min().unwrap_or(0);
            let hi = v.iter().map(|p| p.1).max().unwrap_or(0);
            (lo, hi)
        };
        let ((ylo, yhi), (xlo, xhi)) = (range(&dy), range(&dx));
        let hz = (s.ho as isize + yhi - ylo) as usize;
        let wz = (s.wo as isize + xhi - xlo) as usize;
        let pz = hz * wz;
        let mut offs = Vec::with_capacity(s.cin * kh * kw);
        for ci in 0..s.cin {
            for &(ry, y) in &dy {
                for &(rx, x) in &dx {
                    let plane = (ci * sh + ry) * sw + rx;
                    offs.push(plane * pz + (y - ylo) as usize * wz + (x - xlo) as usize);
                }
            }
        }
        let k = s.cin * kh * kw;
        let block_rows = (BLOCK_FLOATS / (k * s.wo).max(1)).clamp(1, s.ho.max(1));
        Self {
            cin: s.cin,
            cout: sp.out_channels,
            hi: s.hi,
            wi: s.wi,
            ho: s.ho,
            wo: s.wo,
            sh,
            sw,
            hz,
            wz,
            zr0: ylo,
            zc0: xlo,
            offs,
            block_rows,
        }
    }

    /// Length of the phase-plane buffer for one image, `cin * sh * sw * hz * wz`.
    pub fn phase_len(&self) -> usize {
        self.cin * self.sh * self.sw * self.hz * self.wz
    }

    /// Output rows of one block with `workers` workers.
    fn rows(&self, workers: usize) -> usize {
        self.block_rows.min(self.ho.div_ceil(workers.max(1))).max(1)
    }

    /// im2col scratch of one worker.
    fn slot(&self) -> usize {
        self.offs.len() * self.block_rows * self.wo
    }

    /// Length of the im2col scratch for up to `workers` parallel workers.
    pub fn col_len(&self, workers: usize) -> usize {
        workers.max(1) * self.slot()
    }

    /// Writes `scale[c] * x[c]` (`[cin, hi, wi]`, one image; no scaling when `scale` is empty) into the phase
    /// planes `z`. Only cells that map to an input pixel are written, so a buffer zeroed once keeps its zero
    /// border.
    ///
    /// # Panics
    /// When the lengths do not match the plan (an internal invariant).
    pub fn space_to_depth(&self, x: &[f32], scale: &[f32], z: &mut [f32]) {
        assert_eq!(x.len(), self.cin * self.hi * self.wi);
        assert_eq!(z.len(), self.phase_len());
        assert!(scale.is_empty() || scale.len() == self.cin);
        let pz = self.hz * self.wz;
        // Plane row `i` holds phase row `qz = i + zr0`, input row `qz*sh + ry`.
        let first = |r: usize, s: usize, z0: isize, n: usize, len: usize| {
            // Plane indices `i` in `0..n` whose input index `(i + z0)*s + r` lies in `0..len`.
            let lo = (0..n).find(|&i| (i as isize + z0) * s as isize + r as isize >= 0);
            let hi = (0..n)
                .rev()
                .find(|&i| ((i as isize + z0) * s as isize + r as isize) < len as isize);
            match (lo, hi) {
                (Some(lo), Some(hi)) if lo <= hi => (lo, hi + 1),
                _ => (0, 0),
            }
        };
        for ci in 0..self.cin {
            let sc = if scale.is_empty() { 1.0 } else { scale[ci] };
            let xc = &x[ci * self.hi * self.wi..(ci + 1) * self.hi * self.wi];
            for ry in 0..self.sh {
                let (i0, i1) = first(ry, self.sh, self.zr0, self.hz, self.hi);
                for rx in 0..self.sw {
                    let (j0, j1) = first(rx, self.sw, self.zc0, self.wz, self.wi);
                    let plane = (ci * self.sh + ry) * self.sw + rx;
                    let zc = &mut z[plane * pz..(plane + 1) * pz];
                    if j0 == j1 {
                        continue;
                    }
                    let x0 = ((j0 as isize + self.zc0) * self.sw as isize) as usize + rx;
                    for i in i0..i1 {
                        let iy = ((i as isize + self.zr0) * self.sh as isize) as usize + ry;
                        let src = &xc[iy * self.wi + x0..(iy + 1) * self.wi];
                        let dst = &mut zc[i * self.wz + j0..i * self.wz + j1];
                        gather_scaled(dst, src, self.sw, sc);
                    }
                }
            }
        }
    }

    /// `y[cout, ho*wo] = act(W[cout, cin*kh*kw] * im2col(x) + b)` for one image from its phase planes `z`, in
    /// blocks of output rows (im2col by row copies, one GEMM into `y`, bias and ReLU). With `par` of degree > 1
    /// the blocks are split over two rayon tasks (as many as `col` has room for), each running its GEMMs
    /// sequentially.
    ///
    /// # Panics
    /// When buffer lengths do not match the plan (an internal invariant).
    #[allow(clippy::too_many_arguments)]
    pub fn forward(
        &self,
        z: &[f32],
        w: &[f32],
        b: &[f32],
        relu: bool,
        col: &mut [f32],
        y: &mut [f32],
        par: Par,
    ) {
        let (k, p) = (self.offs.len(), self.ho * self.wo);
        assert_eq!(z.len(), self.phase_len());
        assert_eq!(w.len(), self.cout * k);
        assert_eq!(b.len(), self.cout);
        assert_eq!(y.len(), self.cout * p);
        let slot = self.slot();
        let workers = par
            .degree()
            .clamp(1, 2)
            .min((col.len() / slot.max(1)).max(1));
        let rows = self.rows(workers);
        let blocks = self.ho.div_ceil(rows);
        let per = blocks.div_ceil(workers);
        let wm = rm(w, self.cout, k);
        let work = |(wi, (c, mut yv)): (usize, (&mut [f32], faer::MatMut<'_, f32>))| {
            let r_start = wi * per * rows;
            for blk in wi * per..((wi + 1) * per).min(blocks) {
                let (r0, r1) = (blk * rows, ((blk + 1) * rows).min(self.ho));
                let n = (r1 - r0) * self.wo;
                let c = &mut c[..k * n];
                self.im2col(z, r0, r1, c);
                let mut dst = yv.rb_mut().subcols_mut((r0 - r_start) * self.wo, n);
                gemm(dst.rb_mut(), false, wm, rm(c, k, n), Par::Seq);
                for (co, row) in dst.row_iter_mut().enumerate() {
                    let bc = b[co];
                    for v in row.iter_mut() {
                        *v = act(*v + bc, relu);
                    }
                }
            }
        };
        let mut ym = rm_mut(y, self.cout, p);
        if workers == 1 {
            work((0, (&mut col[..slot], ym)));
            return;
        }
        use rayon::prelude::*;
        let split_col = (per * rows * self.wo).min(p);
        let (y0, y1) = ym.rb_mut().split_at_col_mut(split_col);
        let (c0, c1) = col.split_at_mut(slot);
        // Two workers at most: the machine this targets has 2 cores; more would need a recursive split.
        [(0, (c0, y0)), (1, (&mut c1[..slot], y1))]
            .into_par_iter()
            .for_each(work);
    }

    /// im2col of output rows `r0..r1` from the phase planes: `col[row, (oy - r0)*wo + ox]`.
    fn im2col(&self, z: &[f32], r0: usize, r1: usize, col: &mut [f32]) {
        let n = (r1 - r0) * self.wo;
        for (&off, dst) in self.offs.iter().zip(col.chunks_exact_mut(n)) {
            for (oy, d) in (r0..r1).zip(dst.chunks_exact_mut(self.wo)) {
                let s = off + oy * self.wz;
                d.copy_from_slice(&z[s..s + self.wo]);
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::reference::{self, noise};
    use proptest::prelude::*;

    fn shape() -> impl Strategy<Value = LayerShape> {
        reference::conv_shapes(
            [1..5, 1..6, 1..11, 1..14],
            [1..6, 1..9],
            [1..5, 1..5],
            [0..3, 0..4],
        )
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(300))]

        /// Against the direct definition, with input scaling, at 1 and 2 workers, twice on the same buffers
        /// (the phase buffer's zero border must survive a second image).
        #[test]
        fn conv_plan_matches_direct(s in shape(), seed in 0u64..1000, act in any::<bool>()) {
            let plan = ConvPlan::new(&s);
            let w = noise(s.weight_len(), seed + 1);
            let b = noise(s.cout(), seed + 2);
            let scale: Vec<f32> = (0..s.cin).map(|c| 0.5 + c as f32).collect();
            let mut z = vec![0.0; plan.phase_len()];
            for (par, workers) in [(Par::Seq, 1), (Par::rayon(2), 2), (Par::rayon(2), 1)] {
                for round in 0..2u64 {
                    let x = noise(s.cin * s.hi * s.wi, seed + 10 * round);
                    let xs: Vec<f32> = x.iter().enumerate()
                        .map(|(i, v)| v * scale[i / (s.hi * s.wi)]).collect();
                    let mut want = reference::conv(&s, &xs, &w, &b);
                    if act { want.iter_mut().for_each(|v| *v = v.max(0.0)); }
                    let mut col = vec![f32::NAN; plan.col_len(workers)];
                    let mut y = vec![f32::NAN; s.cout() * s.ho * s.wo];
                    plan.space_to_depth(&x, &scale, &mut z);
                    plan.forward(&z, &w, &b, act, &mut col, &mut y, par);
                    for (i, (g, r)) in y.iter().zip(&want).enumerate() {
                        prop_assert!((g - r).abs() <= 1e-5 * (1.0 + r.abs()), "at {}: {} vs {}", i, g, r);
                    }
                }
            }
        }
    }
}
