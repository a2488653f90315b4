//! int8 convolutions and transposed convolutions for inference: u8 activations, s8 weights, i32 sums.
//!
//! A layer's input, the concatenation of its sources' outputs (all after a ReLU, so at least 0), is quantized
//! once into a zero-bordered channels-last byte image: `q = min(127, round(x / s))` with one scale `s` per source
//! (its calibrated maximum / 127, [`Int8Calibration`]); zero stays exact, so the border is the padding. Each
//! output phase (the one output grid of a conv, the `sh x sw` sub-pixel phases of a transposed conv, as in
//! [`crate::subpixel`]) is a stride-`(iys, ixs)` correlation over that image with its own taps, computed by
//! [`kernel::tile`] on 4 pixels x 16 channels at a time, straight from the image (no im2col). The weights are
//! quantized per phase and output channel, `W'[co, ci] = W[co, ci] s[ci]` over `max |W'| / 127`, so
//! `y = bias + scale[co] * sum Wq xq` approximates the f32 layer, written in place as f32 NCHW with its ReLU.

use crate::config::LayerShape;
use crate::sparse::taps_1d;
use crate::subpixel::OutPtr;
use faer::Par;

pub(crate) mod kernel;
#[cfg(test)]
mod tests;

use kernel::{Epilogue, TILE_CO, TILE_PX, Tile};

/// The calibrated maximum of each int8 layer's sources, the outputs of conv1, conv2, conv3, deconv4 and
/// deconv5b (in that order), after their ReLU. Each source is quantized with scale `max / 127`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Int8Calibration {
    /// Maximum of conv1's, conv2's, conv3's, deconv4's and deconv5b's outputs over the calibration maps.
    pub act_max: [f32; 5],
}

/// One output phase: output pixels `(oy0 + r*oys, ox0 + c*oxs)` for `r < rows, c < cols`, whose first tap
/// reads the image pixel `(r*iys, c*ixs)` (padded coordinates).
#[derive(Clone, Debug)]
struct Pass {
    /// `(ky*kw + kx, byte offset from the pixel's base)`.
    taps: Vec<(usize, usize)>,
    rows: usize,
    cols: usize,
    iys: usize,
    ixs: usize,
    oy0: usize,
    oys: usize,
    ox0: usize,
    oxs: usize,
}

/// Plan and buffers of one int8 layer for one image size.
#[derive(Clone, Debug)]
pub(crate) struct QLayer {
    deconv: bool,
    cin: usize,
    /// Bytes per image pixel: `cin` rounded up to 4.
    cp: usize,
    cout: usize,
    /// `cout` rounded up to 16.
    cop: usize,
    kk: usize,
    hi: usize,
    wi: usize,
    ho: usize,
    wo: usize,
    /// The image: `hp x wp` pixels, the input's pixel `(iy, ix)` at `(iy + top, ix + left)`.
    hp: usize,
    wp: usize,
    top: usize,
    left: usize,
    passes: Vec<Pass>,
    /// The image, `[hp, wp, cp]`.
    xq: Vec<u8>,
    /// Per pass, `[taps][cp/4][cop][4]`.
    wq: Vec<i8>,
    /// Per pass, its first byte in `wq`.
    w_at: Vec<usize>,
    /// Per pass and output channel, the weight scale (input scales folded in).
    scale: Vec<f32>,
    /// The bias, zero-padded to `cop`.
    bias_pad: Vec<f32>,
    /// The row phases: `(first pass, end pass, rows)`, the passes of one output row phase (every column phase).
    rows: Vec<(usize, usize, usize)>,
    /// Two workers' row buffers, `[cout, wo]` each.
    rowbuf: Vec<f32>,
}

/// One activation (at least 0) as a byte: `min(127, round(v * inv_scale))`; negatives and NaN give 0.
#[inline]
fn quantize(v: f32, inv_scale: f32) -> u8 {
    (v * inv_scale + 0.5).clamp(0.0, 127.0) as u8
}

impl QLayer {
    /// Plans layer `s`, a transposed conv when `deconv`.
    pub fn new(s: &LayerShape, deconv: bool) -> Self {
        let ([kh, kw], [sh, sw], [ph, pw]) = (s.spec.kernel, s.spec.stride, s.spec.padding);
        let cp = s.cin.div_ceil(4) * 4;
        let mut passes = Vec::new();
        let (top, left, hp, wp);
        if !deconv {
            (top, left) = (ph, pw);
            hp = (s.hi + ph).max((s.ho - 1) * sh + kh);
            wp = (s.wi + pw).max((s.wo - 1) * sw + kw);
            let taps = (0..kh * kw)
                .map(|t| (t, ((t / kw) * wp + t % kw) * cp))
                .collect();
            passes.push(Pass {
                taps,
                rows: s.ho,
                cols: s.wo,
                iys: sh,
                ixs: sw,
                oy0: 0,
                oys: 1,
                ox0: 0,
                oxs: 1,
            });
        } else {
            let count =
                |r: usize, o: usize, st: usize| if r < o { (o - r).div_ceil(st) } else { 0 };
            let ty: Vec<_> = (0..sh).map(|r| taps_1d(r, kh, sh, ph)).collect();
            let tx: Vec<_> = (0..sw).map(|r| taps_1d(r, kw, sw, pw)).collect();
            let lo =
                |t: &[Vec<(usize, isize)>]| t.iter().flatten().map(|p| -p.1).max().unwrap_or(0);
            (top, left) = (lo(&ty).max(0) as usize, lo(&tx).max(0) as usize);
            let hi = |t: &[Vec<(usize, isize)>], r: usize, o: usize, st: usize| {
                t[r].iter()
                    .map(|p| count(r, o, st) as isize + p.1)
                    .max()
                    .unwrap_or(0)
            };
            let (mut h, mut w) = (top + s.hi, left + s.wi);
            for ry in 0..sh {
                h = h.max((top as isize + hi(&ty, ry, s.ho, sh)).max(0) as usize);
            }
            for rx in 0..sw {
                w = w.max((left as isize + hi(&tx, rx, s.wo, sw)).max(0) as usize);
            }
            (hp, wp) = (h, w);
            for (ry, ty) in ty.iter().enumerate() {
                for (rx, tx) in tx.iter().enumerate() {
                    let (rows, cols) = (count(ry, s.ho, sh), count(rx, s.wo, sw));
                    if rows == 0 || cols == 0 {
                        continue;
                    }
                    let mut taps = Vec::new();
                    for &(ky, dy) in ty {
                        for &(kx, dx) in tx {
                            let (y, x) =
                                ((dy + top as isize) as usize, (dx + left as isize) as usize);
                            taps.push((ky * kw + kx, (y * wp + x) * cp));
                        }
                    }
                    passes.push(Pass {
                        taps,
                        rows,
                        cols,
                        iys: 1,
                        ixs: 1,
                        oy0: ry,
                        oys: sh,
                        ox0: rx,
                        oxs: sw,
                    });
                }
            }
        }
        let cop = s.cout().div_ceil(TILE_CO) * TILE_CO;
        let mut w_at = Vec::with_capacity(passes.len());
        let mut len = 0;
        for p in &passes {
            w_at.push(len);
            len += p.taps.len() * cp * cop;
        }
        let mut q = Self {
            deconv,
            cin: s.cin,
            cp,
            cout: s.cout(),
            cop,
            kk: kh * kw,
            hi: s.hi,
            wi: s.wi,
            ho: s.ho,
            wo: s.wo,
            hp,
            wp,
            top,
            left,
            xq: vec![0; hp * wp * cp],
            wq: vec![0; len],
            w_at,
            scale: vec![0.0; passes.len() * cop],
            passes,
            bias_pad: vec![0.0; cop],
            rows: Vec::new(),
            rowbuf: vec![0.0; 2 * s.cout() * s.wo],
        };
        let mut p0 = 0;
        for pi in 1..=q.passes.len() {
            if pi == q.passes.len() || q.passes[pi].oy0 != q.passes[p0].oy0 {
                q.rows.push((p0, pi, q.passes[p0].rows));
                p0 = pi;
            }
        }
        q
    }

    /// Pixels of one input plane, `hi * wi`.
    pub fn plane_in(&self) -> usize {
        self.hi * self.wi
    }

    /// Quantizes the weights `w` (ONNX layout: `[cout, cin, kh, kw]`, or `[cin, cout, kh, kw]` for a transposed
    /// conv) with the input channels' scales `in_scale` (`cin` values) folded in, and keeps `bias`.
    ///
    /// # Panics
    /// When a length does not match the layer (an internal invariant).
    pub fn pack(&mut self, w: &[f32], bias: &[f32], in_scale: &[f32]) {
        assert_eq!(w.len(), self.cin * self.cout * self.kk);
        assert_eq!(in_scale.len(), self.cin);
        self.bias_pad[..self.cout].copy_from_slice(bias);
        let (cin, cout, kk, cp, cop) = (self.cin, self.cout, self.kk, self.cp, self.cop);
        let at = |co: usize, ci: usize, t: usize| {
            let pair = if self.deconv {
                ci * cout + co
            } else {
                co * cin + ci
            };
            w[pair * kk + t] * in_scale[ci]
        };
        for (pi, p) in self.passes.iter().enumerate() {
            let wq = &mut self.wq[self.w_at[pi]..][..p.taps.len() * cp * cop];
            wq.fill(0);
            for co in 0..cout {
                let m = p
                    .taps
                    .iter()
                    .flat_map(|&(t, _)| (0..cin).map(move |ci| (t, ci)))
                    .map(|(t, ci)| at(co, ci, t).abs())
                    .fold(0.0f32, f32::max);
                let s = if m > 0.0 { m / 127.0 } else { 1.0 };
                self.scale[pi * cop + co] = s;
                for (ti, &(t, _)) in p.taps.iter().enumerate() {
                    for ci in 0..cin {
                        let q = (at(co, ci, t) / s).round().clamp(-127.0, 127.0) as i8;
                        wq[(ti * cp / 4 + ci / 4) * cop * 4 + co * 4 + ci % 4] = q;
                    }
                }
            }
        }
    }

    /// Quantizes one source `x` (`[c, hi, wi]`, at least 0) into input channels `c0..c0 + c` of the image with
    /// `inv_scale = 127 / max`. Only the image's interior is written, so its zero border stays. Four channels
    /// at a time (one 4-byte store per pixel) where `c0` and `c` allow.
    ///
    /// # Panics
    /// When `x` is not whole planes or reaches past the layer's input channels.
    pub fn quantize_source(&mut self, x: &[f32], c0: usize, inv_scale: f32) {
        let plane = self.hi * self.wi;
        let c = x.len() / plane;
        assert!(x.len() == c * plane && c0 + c <= self.cin);
        let (cp, wi, wp, top, left) = (self.cp, self.wi, self.wp, self.top, self.left);
        // The same value as `quantize`, as a lane of a 4-channel word: max(0) also takes NaN to 0, so the value is
        // in [0, 127.5) and the unchecked conversion is defined; the loop vectorizes.
        #[allow(clippy::manual_clamp)]
        // clamp keeps NaN, which the unchecked conversion must not see
        let lane = |v: f32| {
            let v = (v * inv_scale + 0.5).max(0.0).min(127.0);
            // SAFETY: v is finite and in [0, 127] (see above), representable as an i32.
            unsafe { v.to_int_unchecked::<i32>() as u32 }
        };
        let quads = if c0.is_multiple_of(4) { c / 4 } else { 0 };
        for (k, src) in x.chunks_exact(4 * plane).take(quads).enumerate() {
            let (a, rest) = src.split_at(plane);
            let (b, rest) = rest.split_at(plane);
            let (cc, d) = rest.split_at(plane);
            for iy in 0..self.hi {
                let row = iy * wi..(iy + 1) * wi;
                let base = ((iy + top) * wp + left) * cp + c0 + 4 * k;
                let dst = &mut self.xq[base..base + (wi - 1) * cp + 4];
                let (a, b, cc, d) = (&a[row.clone()], &b[row.clone()], &cc[row.clone()], &d[row]);
                for ix0 in (0..wi).step_by(8) {
                    let n = 8.min(wi - ix0);
                    let mut words = [0u32; 8];
                    for (l, w) in words.iter_mut().enumerate().take(n) {
                        let i = ix0 + l;
                        *w = lane(a[i]) | lane(b[i]) << 8 | lane(cc[i]) << 16 | lane(d[i]) << 24;
                    }
                    for (l, w) in words.iter().enumerate().take(n) {
                        let o = (ix0 + l) * cp;
                        dst[o..o + 4].copy_from_slice(&w.to_le_bytes());
                    }
                }
            }
        }
        for ci in 4 * quads..c {
            let src = &x[ci * plane..(ci + 1) * plane];
            for (iy, row) in src.chunks_exact(wi).enumerate() {
                let base = ((iy + top) * wp + left) * cp + c0 + ci;
                let dst = &mut self.xq[base..];
                for (ix, &v) in row.iter().enumerate() {
                    dst[ix * cp] = quantize(v, inv_scale);
                }
            }
        }
    }

    /// Quantizes the input cells `cells` (`iy * wi + ix`) of one source `x` (`[c, hi, wi]`) into input
    /// channels `c0..c0 + c`, as [`QLayer::quantize_source`] does for every cell; the image's other cells keep
    /// what they held.
    ///
    /// # Panics
    /// When `x` is not whole planes, reaches past the layer's input channels, or a cell is outside the plane.
    pub fn quantize_cells(
        &mut self,
        x: &[f32],
        c0: usize,
        inv_scale: f32,
        cells: impl Iterator<Item = usize>,
    ) {
        let plane = self.hi * self.wi;
        let c = x.len() / plane;
        assert!(x.len() == c * plane && c0 + c <= self.cin);
        for k in cells {
            assert!(k < plane, "cell {k} outside the plane");
            let (iy, ix) = (k / self.wi, k % self.wi);
            let base = ((iy + self.top) * self.wp + ix + self.left) * self.cp + c0;
            for (ci, d) in self.xq[base..base + c].iter_mut().enumerate() {
                *d = quantize(x[ci * plane + k], inv_scale);
            }
        }
    }

    /// The layer on the quantized image into `out` (`[cout, ho, wo]`), `relu` after the bias; with `par` of
    /// degree 2 or more the output rows are split between two workers.
    ///
    /// # Panics
    /// When `out` has the wrong length.
    pub fn forward(&mut self, relu: bool, out: &mut [f32], par: Par) {
        assert_eq!(out.len(), self.cout * self.ho * self.wo);
        let plane = self.ho * self.wo;
        let rows: usize = self.rows.iter().map(|g| g.2).sum();
        let out = OutPtr::new(out, &mut [], plane);
        let slot = self.cout * self.wo;
        let mut rowbuf = std::mem::take(&mut self.rowbuf);
        let (s0, s1) = rowbuf.split_at_mut(slot);
        let this = &*self;
        let run = |lo: usize, hi: usize, buf: &mut [f32]| {
            let mut at = 0;
            for &(p0, p1, n) in &this.rows {
                for r in lo.max(at)..hi.min(at + n) {
                    this.row(p0..p1, r - at, relu, buf, &out);
                }
                at += n;
            }
        };
        match par {
            Par::Rayon(n) if n.get() > 1 && rows > 1 => {
                let half = rows / 2;
                rayon::join(|| run(0, half, s0), || run(half, rows, s1));
            }
            _ => run(0, rows, s0),
        }
        self.rowbuf = rowbuf;
    }

    /// Row `r` of the passes `passes` (one row phase: every column phase of it), which together cover
    /// output row `oy0 + r*oys` (or the part of it that those passes reach): tile by tile into `buf`
    /// (`[cout, wo]`), then each channel's row into the output.
    fn row(
        &self,
        passes: std::ops::Range<usize>,
        r: usize,
        relu: bool,
        buf: &mut [f32],
        out: &OutPtr<'_>,
    ) {
        let (cp, cop, wo) = (self.cp, self.cop, self.wo);
        let mut tile = [[0.0f32; TILE_CO]; TILE_PX];
        for pi in passes.clone() {
            let p = &self.passes[pi];
            for cb in 0..cop / TILE_CO {
                let co0 = cb * TILE_CO;
                let n_co = TILE_CO.min(self.cout - co0);
                for c0 in (0..p.cols).step_by(TILE_PX) {
                    let bases = std::array::from_fn(|k| {
                        let c = (c0 + k).min(p.cols - 1);
                        ((r * p.iys) * self.wp + c * p.ixs) * cp
                    });
                    self.tile(pi, &self.xq, bases, co0, relu, &mut tile);
                    for (k, v) in tile.iter().enumerate().take(p.cols - c0) {
                        let ox = p.ox0 + (c0 + k) * p.oxs;
                        for (j, &v) in v.iter().enumerate().take(n_co) {
                            buf[(co0 + j) * wo + ox] = v;
                        }
                    }
                }
            }
        }
        let p = &self.passes[passes.start];
        let oy = p.oy0 + r * p.oys;
        let full = passes.len() * p.cols == wo;
        for (co, v) in buf.chunks_exact(wo).take(self.cout).enumerate() {
            if full {
                // SAFETY: output row oy belongs to this row phase's row r only, and each worker runs distinct
                // rows, so no other thread touches it while the slice lives.
                unsafe { out.row(co, oy * wo, wo) }.copy_from_slice(v);
            } else {
                for q in &self.passes[passes.clone()] {
                    let vals = (0..q.cols).map(|c| v[q.ox0 + c * q.oxs]);
                    for (c, val) in vals.enumerate() {
                        // SAFETY: as above: the element is in row oy, which only this call writes.
                        unsafe { out.write(co, oy * wo + q.ox0 + c * q.oxs, val) };
                    }
                }
            }
        }
    }

    /// The layer at chosen output cells only, reading the image `xq` of another layer with the same input and
    /// geometry (deconv5b reads deconv5a's): `cells[p]` lists the cells (`oy * wo + ox`, each once) of pass `p`
    /// (phase `(p / sw, p % sw)` of a transposed conv, as [`crate::sparse::SparseDeconv`] sorts them). Other
    /// cells of `out` (`[cout, ho, wo]`) are not written. With `par` of degree 2 or more the tiles of 4 cells
    /// alternate between two workers.
    ///
    /// # Panics
    /// When `xq`, `cells` or `out` do not fit the layer, or a cell is not in its pass's phase.
    pub fn forward_cells(
        &self,
        xq: &[u8],
        cells: &[Vec<u32>],
        relu: bool,
        out: &mut [f32],
        par: Par,
    ) {
        let plane = self.ho * self.wo;
        assert!(xq.len() == self.image_len() && cells.len() == self.passes.len());
        assert_eq!(out.len(), self.cout * plane);
        let out = OutPtr::new(out, &mut [], plane);
        let (cp, cop, wo) = (self.cp, self.cop, self.wo);
        let run = |w: usize, workers: usize| {
            let mut tile = [[0.0f32; TILE_CO]; TILE_PX];
            let mut k = 0usize;
            for (pi, (p, list)) in self.passes.iter().zip(cells).enumerate() {
                for group in list.chunks(TILE_PX) {
                    k += 1;
                    if (k - 1) % workers != w {
                        continue;
                    }
                    let bases = std::array::from_fn(|j| {
                        let c = group[j.min(group.len() - 1)] as usize;
                        let (oy, ox) = (c / wo, c % wo);
                        assert!(c < plane && oy % p.oys == p.oy0 && ox % p.oxs == p.ox0);
                        let (qy, qx) = (oy / p.oys, ox / p.oxs);
                        ((qy * p.iys) * self.wp + qx * p.ixs) * cp
                    });
                    for cb in 0..cop / TILE_CO {
                        let co0 = cb * TILE_CO;
                        self.tile(pi, xq, bases, co0, relu, &mut tile);
                        for (&c, v) in group.iter().zip(&tile) {
                            for (j, &v) in v.iter().enumerate().take(self.cout.saturating_sub(co0))
                            {
                                // SAFETY: every cell is in one pass's list once, and each tile of cells goes to
                                // one worker, so no other thread touches element (co, c).
                                unsafe { out.write(co0 + j, c as usize, v) };
                            }
                        }
                    }
                }
            }
        };
        if par.degree() >= 2 && cells.iter().map(Vec::len).sum::<usize>() > TILE_PX {
            rayon::join(|| run(0, 2), || run(1, 2));
        } else {
            run(0, 1);
        }
    }

    /// The 4 x 16 tile of pass `pi` at the pixels `bases` of image `xq`, output channels `co0..co0 + 16`,
    /// through the epilogue, into `out`.
    fn tile(
        &self,
        pi: usize,
        xq: &[u8],
        bases: [usize; TILE_PX],
        co0: usize,
        relu: bool,
        out: &mut [[f32; TILE_CO]; TILE_PX],
    ) {
        let (p, cp, cop) = (&self.passes[pi], self.cp, self.cop);
        let wpass = &self.wq[self.w_at[pi]..][..p.taps.len() * cp * cop];
        let t = Tile {
            x: xq,
            bases,
            taps: &p.taps,
            cq: cp / 4,
            w: &wpass[co0 * 4..],
            wq_stride: cop * 4,
        };
        let epi = Epilogue {
            scale: &self.scale[pi * cop + co0..][..TILE_CO],
            bias: &self.bias_pad[co0..co0 + TILE_CO],
            relu,
        };
        kernel::tile(&t, &epi, out);
    }

    /// Length of the layer's image, `hp * wp * cp`.
    pub fn image_len(&self) -> usize {
        self.hp * self.wp * self.cp
    }

    /// The quantized image of the last [`QLayer::quantize_source`] calls.
    pub fn image(&self) -> &[u8] {
        &self.xq
    }

    /// Drops the layer's own image: it will read another layer's ([`QLayer::forward_cells`]).
    pub fn without_image(mut self) -> Self {
        self.xq = Vec::new();
        self
    }

    /// The quantized weight of pass `pi` for `(co, ci, tap)` (the tests' integer reference).
    #[cfg(test)]
    fn weight(&self, pi: usize, co: usize, ci: usize, tap: usize) -> Option<i8> {
        let p = &self.passes[pi];
        let ti = p.taps.iter().position(|t| t.0 == tap)?;
        let q =
            self.wq[self.w_at[pi] + (ti * self.cp / 4 + ci / 4) * self.cop * 4 + co * 4 + ci % 4];
        Some(q)
    }
}
