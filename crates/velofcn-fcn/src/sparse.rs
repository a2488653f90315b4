//! A transposed convolution evaluated only at a list of output cells (the sparse box head).
//!
//! Output cell `(oy, ox)` with `oy = qy*sh + ry`, `ox = qx*sw + rx` belongs to phase `(ry, rx)`. Its value is
//! `bias + sum_taps W[ci, co, ky, kx] * x[ci, qy + dy, qx + dx]` over the taps of that phase: `ky = (ry + ph) mod
//! sh (+ sh, ...)` with `dy = (ry + ph - ky) / sh` (exact), the same for `kx`, as in [`crate::subpixel`]; inputs
//! outside the map read 0. The input cells the listed cells read are gathered once into a compact cell-major
//! matrix (`[cells read + 1, cin]`, row 0 all zeros for reads outside the map). Per phase the weights are packed as
//! one `[taps*cin, cout]` matrix; per chunk of [`CHUNK`] output cells, each cell's row of `[CHUNK, taps*cin]` is
//! its taps' compact rows copied end to end, and one GEMM gives the chunk's outputs, which are scattered into the
//! layer's dense `[cout, ho, wo]` buffer. Cells not in the list are not written. With two threads the chunks
//! alternate between two workers, each with its own gather and output buffers.
//!
//! The cost is `cells * cout * taps * cin` multiply-adds, against `ho * wo * cout * taps * cin` for the dense
//! layer. Every buffer is allocated in [`SparseDeconv::new`]; [`SparseDeconv::run`] allocates nothing.

use crate::config::LayerShape;
use crate::gemm::{gemm, rm, rm_mut};
use crate::simd::act;
use crate::subpixel::OutPtr;
use faer::Par;

/// Cells per gather and GEMM.
pub(crate) const CHUNK: usize = 256;

/// One kernel tap of a phase: weight indices and the input offset relative to `(qy, qx)`.
#[derive(Clone, Copy, Debug)]
struct Tap {
    ky: usize,
    kx: usize,
    dy: isize,
    dx: isize,
}

#[derive(Clone, Debug)]
struct Phase {
    taps: Vec<Tap>,
    /// Offset of the phase's `[taps*cin, cout]` block in the packed weights.
    w_off: usize,
}

/// No compact row assigned yet.
const UNSET: u32 = u32::MAX;

/// Taps of one output phase along one dimension: `(k, d)` with input index `q + d`.
pub(crate) fn taps_1d(r: usize, k: usize, s: usize, p: usize) -> Vec<(usize, isize)> {
    (0..k)
        .filter(|&kk| (r + p + s * k - kk).is_multiple_of(s))
        .map(|kk| (kk, (r as isize + p as isize - kk as isize) / s as isize))
        .collect()
}

/// One transposed conv layer, planned for evaluation at chosen output cells.
#[derive(Clone, Debug)]
pub(crate) struct SparseDeconv {
    cin: usize,
    cout: usize,
    hi: usize,
    wi: usize,
    wo: usize,
    hw_out: usize,
    sh: usize,
    sw: usize,
    kh: usize,
    kw: usize,
    phases: Vec<Phase>,
    /// Packed weights, phase after phase.
    wp: Vec<f32>,
    /// Per phase, the output cells (`oy * wo + ox`) of the current run, each once.
    cells: Vec<Vec<u32>>,
    /// Per output cell, whether it is in `cells`.
    pushed: Vec<bool>,
    /// Per input cell, its row in `compact` (or [`UNSET`]); `read` lists the cells that have one.
    slot: Vec<u32>,
    read: Vec<u32>,
    /// `[1 + cells read, cin]`: row 0 zeros, then each read input cell's channels.
    compact: Vec<f32>,
    /// Each worker's buffers.
    scratch: [Scratch; 2],
}

/// One worker's buffers: a chunk's inputs `[CHUNK, taps*cin]` and outputs `[CHUNK, cout]`.
#[derive(Clone, Debug, Default)]
struct Scratch {
    x: Vec<f32>,
    y: Vec<f32>,
}

impl SparseDeconv {
    /// Plans the deconv layer `s`.
    pub fn new(s: &LayerShape) -> Self {
        let sp = s.spec;
        let ([kh, kw], [sh, sw], [ph, pw]) = (sp.kernel, sp.stride, sp.padding);
        let mut phases = Vec::with_capacity(sh * sw);
        let mut w_off = 0;
        for ry in 0..sh {
            let ty = taps_1d(ry, kh, sh, ph);
            for rx in 0..sw {
                let tx = taps_1d(rx, kw, sw, pw);
                let taps: Vec<Tap> = ty
                    .iter()
                    .flat_map(|&(ky, dy)| tx.iter().map(move |&(kx, dx)| Tap { ky, kx, dy, dx }))
                    .collect();
                let len = s.cout() * taps.len() * s.cin;
                phases.push(Phase { taps, w_off });
                w_off += len;
            }
        }
        let max_taps = phases.iter().map(|p| p.taps.len()).max().unwrap_or(0);
        let hw_out = s.ho * s.wo;
        let per_phase = hw_out.div_ceil(sh * sw) + s.wo;
        Self {
            cin: s.cin,
            cout: s.cout(),
            hi: s.hi,
            wi: s.wi,
            wo: s.wo,
            hw_out,
            sh,
            sw,
            kh,
            kw,
            phases,
            wp: vec![0.0; w_off],
            cells: (0..sh * sw)
                .map(|_| Vec::with_capacity(per_phase))
                .collect(),
            pushed: vec![false; hw_out],
            slot: vec![UNSET; s.hi * s.wi],
            read: Vec::with_capacity(s.hi * s.wi),
            compact: vec![0.0; (1 + s.hi * s.wi) * s.cin],
            scratch: std::array::from_fn(|_| Scratch {
                x: vec![0.0; max_taps * s.cin * CHUNK],
                y: vec![0.0; s.cout() * CHUNK],
            }),
        }
    }

    /// Packs `w` (`[cin, cout, kh, kw]`, the ONNX ConvTranspose layout) into the per-phase matrices.
    pub fn pack(&mut self, w: &[f32]) {
        let (cin, cout, kh, kw) = (self.cin, self.cout, self.kh, self.kw);
        debug_assert_eq!(w.len(), cin * cout * kh * kw);
        for p in &self.phases {
            for (t, tap) in p.taps.iter().enumerate() {
                for ci in 0..cin {
                    let row = p.w_off + (t * cin + ci) * cout;
                    for co in 0..cout {
                        self.wp[row + co] = w[((ci * cout + co) * kh + tap.ky) * kw + tap.kx];
                    }
                }
            }
        }
    }

    /// Forgets the cells of the previous run.
    pub fn clear(&mut self) {
        for c in &mut self.cells {
            for &k in c.iter() {
                self.pushed[k as usize] = false;
            }
            c.clear();
        }
    }

    /// Adds output cell `k` (`oy * wo + ox`, `k < ho * wo`) to this run; a cell already added is not added again.
    pub fn push(&mut self, k: usize) {
        if std::mem::replace(&mut self.pushed[k], true) {
            return;
        }
        let (oy, ox) = (k / self.wo, k % self.wo);
        let p = (oy % self.sh) * self.sw + ox % self.sw;
        self.cells[p].push(k as u32);
    }

    /// The cells of this run by phase (`ry * sw + rx`), each once.
    pub fn cells(&self) -> &[Vec<u32>] {
        &self.cells
    }

    /// Number of cells of this run.
    pub fn len(&self) -> usize {
        self.cells.iter().map(Vec::len).sum()
    }

    /// Calls `f` with every in-map input cell (`iy * wi + ix`) that output cell `k` reads.
    pub fn inputs_of(&self, k: usize, mut f: impl FnMut(usize)) {
        let (oy, ox) = (k / self.wo, k % self.wo);
        let p = &self.phases[(oy % self.sh) * self.sw + ox % self.sw];
        for tap in &p.taps {
            if let Some(i) = self.input_at(oy / self.sh, ox / self.sw, tap) {
                f(i);
            }
        }
    }

    fn input_at(&self, qy: usize, qx: usize, tap: &Tap) -> Option<usize> {
        let iy = qy as isize + tap.dy;
        let ix = qx as isize + tap.dx;
        (iy >= 0 && ix >= 0 && (iy as usize) < self.hi && (ix as usize) < self.wi)
            .then(|| iy as usize * self.wi + ix as usize)
    }

    /// Computes the layer at the pushed cells into `out` (`[cout, ho*wo]`), with `bias` and an optional ReLU;
    /// the input is the channel concatenation of `sources` (each `[channels, hi*wi]`, channels summing to
    /// `cin`). With `par` of degree 2 or more the chunks alternate between two rayon workers; each GEMM is
    /// sequential (at most [`CHUNK`] rows, and faer's parallel product allocates for such shapes).
    pub fn run(&mut self, sources: &[&[f32]], bias: &[f32], relu: bool, out: &mut [f32], par: Par) {
        debug_assert_eq!(
            sources.iter().map(|s| s.len()).sum::<usize>(),
            self.cin * self.hi * self.wi
        );
        debug_assert_eq!(out.len(), self.cout * self.hw_out);
        self.gather_compact(sources);
        let chunks: usize = self.cells.iter().map(|c| c.len().div_ceil(CHUNK)).sum();
        let workers = if par.degree() >= 2 && chunks >= 2 {
            2
        } else {
            1
        };
        let mut scratch = std::mem::take(&mut self.scratch);
        let out = OutPtr::new(out, &mut [], self.hw_out);
        let me = &*self;
        if workers == 1 {
            me.work(0, 1, &mut scratch[0], bias, relu, &out);
        } else {
            let [s0, s1] = &mut scratch;
            let out = &out;
            rayon::join(
                || me.work(0, 2, s0, bias, relu, out),
                || me.work(1, 2, s1, bias, relu, out),
            );
        }
        self.scratch = scratch;
        for &i in &self.read {
            self.slot[i as usize] = UNSET;
        }
        self.read.clear();
    }

    /// Worker `w` of `workers`: the chunks `w, w + workers, ...` in phase order, gathered into `s.x`, multiplied
    /// into `s.y` and written to `out`. Every cell is in one phase's list once ([`SparseDeconv::push`]), so
    /// workers write disjoint elements.
    fn work(
        &self,
        w: usize,
        workers: usize,
        s: &mut Scratch,
        bias: &[f32],
        relu: bool,
        out: &OutPtr<'_>,
    ) {
        let (cin, cout) = (self.cin, self.cout);
        let mut chunk = 0;
        for (phase, cells) in self.phases.iter().zip(&self.cells) {
            let ntaps = phase.taps.len();
            let k = ntaps * cin;
            let wm = rm(&self.wp[phase.w_off..phase.w_off + k * cout], k, cout);
            for part in cells.chunks(CHUNK) {
                chunk += 1;
                if (chunk - 1) % workers != w {
                    continue;
                }
                let nc = part.len();
                for (j, &c) in part.iter().enumerate() {
                    let c = c as usize;
                    let (qy, qx) = (c / self.wo / self.sh, c % self.wo / self.sw);
                    for (t, tap) in phase.taps.iter().enumerate() {
                        let row = self
                            .input_at(qy, qx, tap)
                            .map_or(0, |i| self.slot[i] as usize);
                        let dst = (j * ntaps + t) * cin;
                        s.x[dst..dst + cin]
                            .copy_from_slice(&self.compact[row * cin..(row + 1) * cin]);
                    }
                }
                gemm(
                    rm_mut(&mut s.y, nc, cout),
                    false,
                    rm(&s.x, nc, k),
                    wm,
                    Par::Seq,
                );
                for (y, &cell) in s.y[..nc * cout].chunks_exact(cout).zip(part) {
                    for (co, (&v, &b)) in y.iter().zip(bias).enumerate() {
                        // SAFETY: `cell` is in this chunk only, and the chunk is this worker's alone.
                        unsafe { out.write(co, cell as usize, act(v + b, relu)) };
                    }
                }
            }
        }
    }

    /// Gives every input cell the pushed cells read a row of `compact` (row 0 stays the zeros of reads outside
    /// the map) and copies its channels there.
    fn gather_compact(&mut self, sources: &[&[f32]]) {
        let plane = self.hi * self.wi;
        for pi in 0..self.phases.len() {
            for &c in &self.cells[pi] {
                let c = c as usize;
                let (qy, qx) = (c / self.wo / self.sh, c % self.wo / self.sw);
                for tap in &self.phases[pi].taps {
                    if let Some(i) = self.input_at(qy, qx, tap)
                        && self.slot[i] == UNSET
                    {
                        self.read.push(i as u32);
                        self.slot[i] = self.read.len() as u32;
                    }
                }
            }
        }
        let cin = self.cin;
        let mut c0 = 0;
        for src in sources {
            for (ci, ch) in src.chunks_exact(plane).enumerate() {
                for (r, &i) in self.read.iter().enumerate() {
                    self.compact[(r + 1) * cin + c0 + ci] = ch[i as usize];
                }
            }
            c0 += src.len() / plane;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::reference::deconv;

    fn shape(cin: usize, cout: usize, k: [usize; 2], s: [usize; 2], p: [usize; 2]) -> LayerShape {
        shape_of(5, 7, cin, cout, k, s, p)
    }

    fn shape_of(
        hi: usize,
        wi: usize,
        cin: usize,
        cout: usize,
        k: [usize; 2],
        s: [usize; 2],
        p: [usize; 2],
    ) -> LayerShape {
        crate::reference::layer_shape(true, [cin, cout], k, s, p, [hi, wi])
            .expect("a valid geometry")
    }

    fn values(n: usize, seed: u32) -> Vec<f32> {
        (0..n)
            .map(|i| {
                ((i as u32).wrapping_mul(2654435761).wrapping_add(seed) % 1000) as f32 / 500.0 - 1.0
            })
            .collect()
    }

    /// At every chosen cell the sparse layer equals the dense (GEMM + col2im) reference; other cells are
    /// untouched; the input may come from two sources.
    #[test]
    fn equals_the_dense_layer_at_the_chosen_cells() {
        for (k, s, p) in [
            ([4, 8], [2, 4], [1, 2]),
            ([4, 4], [2, 2], [1, 1]),
            ([3, 3], [2, 2], [1, 1]),
            ([3, 5], [1, 2], [1, 2]),
        ] {
            let sh = shape(6, 5, k, s, p);
            let (plane, n_out) = (sh.hi * sh.wi, sh.ho * sh.wo);
            let x = values(sh.cin * plane, 7);
            let w = values(sh.cin * sh.cout() * k[0] * k[1], 3);
            let b = values(sh.cout(), 11);
            let dense = deconv(&sh, &x, &w, &b);
            let mut sp = SparseDeconv::new(&sh);
            sp.pack(&w);
            sp.clear();
            let chosen: Vec<usize> = (0..n_out).filter(|c| c % 3 != 1).collect();
            for &c in &chosen {
                sp.push(c);
            }
            assert_eq!(sp.len(), chosen.len());
            let mut out = vec![f32::NAN; dense.len()];
            let (a, bsrc) = x.split_at(2 * plane);
            sp.run(&[a, bsrc], &b, false, &mut out, Par::Seq);
            matches_dense(&out, &dense, n_out, |c| c % 3 != 1, &format!("{k:?} {s:?}"));
        }
    }

    /// `out` equals `dense` (up to f32 rounding) at every chosen cell of each channel's `n_out`, and is still NaN
    /// at the others.
    fn matches_dense(
        out: &[f32],
        dense: &[f32],
        n_out: usize,
        chosen: impl Fn(usize) -> bool,
        what: &str,
    ) {
        for (i, (&got, &want)) in out.iter().zip(dense).enumerate() {
            let c = i % n_out;
            if chosen(c) {
                assert!(
                    (got - want).abs() <= 1e-5 * (1.0 + want.abs()),
                    "{what} cell {c}: {got} vs {want}"
                );
            } else {
                assert!(got.is_nan(), "{what}: cell {c} was written");
            }
        }
    }

    /// With two workers (several chunks of cells, pushed with repeats) the result is the dense layer's, as with
    /// one; a cell pushed twice counts once.
    #[test]
    fn two_workers_equal_the_dense_layer() {
        let sh = shape_of(20, 40, 6, 5, [4, 8], [2, 4], [1, 2]);
        let (plane, n_out) = (sh.hi * sh.wi, sh.ho * sh.wo);
        let x = values(sh.cin * plane, 5);
        let w = values(sh.cin * sh.cout() * 32, 9);
        let b = values(sh.cout(), 2);
        let dense = deconv(&sh, &x, &w, &b);
        let chosen: Vec<usize> = (0..n_out).filter(|c| c % 5 != 2).collect();
        assert!(chosen.len() > 8 * CHUNK);
        let mut sp = SparseDeconv::new(&sh);
        sp.pack(&w);
        for par in [Par::Seq, Par::rayon(2)] {
            sp.clear();
            for &c in chosen.iter().chain(&chosen[..100]) {
                sp.push(c);
            }
            assert_eq!(sp.len(), chosen.len());
            let mut out = vec![f32::NAN; dense.len()];
            sp.run(&[&x], &b, true, &mut out, par);
            let relu: Vec<f32> = dense.iter().map(|v| v.max(0.0)).collect();
            matches_dense(&out, &relu, n_out, |c| c % 5 != 2, &format!("{par:?}"));
        }
    }

    /// The inputs a cell reads are exactly those whose change changes its output.
    #[test]
    fn inputs_of_lists_the_receptive_field() {
        let sh = shape(1, 1, [4, 8], [2, 4], [1, 2]);
        let (plane, n_out) = (sh.hi * sh.wi, sh.ho * sh.wo);
        let w = vec![1.0; sh.cin * sh.cout() * 32];
        let mut sp = SparseDeconv::new(&sh);
        sp.pack(&w);
        for c in [0, 5, n_out / 2 + 3, n_out - 1] {
            let mut listed = Vec::new();
            sp.inputs_of(c, |i| listed.push(i));
            listed.sort_unstable();
            let mut seen = Vec::new();
            for i in 0..plane {
                let mut x = vec![0.0; plane];
                x[i] = 1.0;
                let y = deconv(&sh, &x, &w, &[0.0]);
                if y[c] != 0.0 {
                    seen.push(i);
                }
            }
            assert_eq!(listed, seen, "cell {c}");
        }
    }
}
