//! The int8 tile: 4 output pixels x 16 output channels of `sum_taps sum_ci W[co, ci] x[pixel + tap, ci]`, u8
//! activations (at most 127) times s8 weights into i32, as plain Rust and with AVX2 (`vpmaddubsw`, then
//! `vpmaddwd` against ones), picked at run time.
//!
//! Layouts: the activations are channels-last bytes, `cp` (a multiple of 4) per pixel; a tile's pixels start
//! at `bases[p]` and a tap adds `taps[t].1` to that. The weights of one 16-channel block are
//! `w[(t * cq + q) * wq_stride + c * 4 + j]` for tap `t`, input channels `4q + j` and output channel `c` of the
//! block (`cq = cp / 4`), so one 64-byte run holds 16 channels x 4 inputs. With activations below 128 a
//! `vpmaddubsw` pair sum is at most `2 * 127 * 128 < 2^15`: no saturation, the result is exact.

/// Output pixels of a tile.
pub(crate) const TILE_PX: usize = 4;
/// Output channels of a tile.
pub(crate) const TILE_CO: usize = 16;

/// The operands of one tile.
#[derive(Clone, Copy)]
pub(crate) struct Tile<'a> {
    /// Channels-last activations.
    pub x: &'a [u8],
    /// Byte offset of each pixel's first tap in `x`.
    pub bases: [usize; TILE_PX],
    /// Byte offset of each tap from a pixel's base (`.1`; `.0` is not read here).
    pub taps: &'a [(usize, usize)],
    /// Input channel quads, `cp / 4`.
    pub cq: usize,
    /// The block's weights, from its first tap's first quad.
    pub w: &'a [i8],
    /// Bytes from one quad's 16 x 4 weights to the next quad's (`cop * 4`).
    pub wq_stride: usize,
}

impl Tile<'_> {
    /// Checks that every read stays in bounds.
    ///
    /// # Panics
    /// When one would not (an internal invariant of the callers' plans).
    fn check(&self) {
        let last_tap = self.taps.iter().map(|t| t.1).max().unwrap_or(0);
        let last_px = self.bases.iter().copied().max().unwrap_or(0);
        assert!(
            last_px + last_tap + 4 * self.cq <= self.x.len(),
            "int8 tile reads past its activations"
        );
        let quads = self.taps.len() * self.cq;
        assert!(
            quads == 0 || (quads - 1) * self.wq_stride + 4 * TILE_CO <= self.w.len(),
            "int8 tile reads past its weights"
        );
    }
}

/// What becomes of a tile's sums: `act(sum as f32 * scale[c] + bias[c], relu)` for output channel `c` of the
/// block (a multiply, then an add: no fused rounding, so every ISA gives the same bits).
#[derive(Clone, Copy)]
pub(crate) struct Epilogue<'a> {
    /// The block's 16 weight scales.
    pub scale: &'a [f32],
    /// The block's 16 biases.
    pub bias: &'a [f32],
    /// ReLU after the bias.
    pub relu: bool,
}

impl Epilogue<'_> {
    /// One output value from its sum.
    #[inline]
    pub(crate) fn apply(&self, c: usize, sum: i32) -> f32 {
        crate::simd::act(sum as f32 * self.scale[c] + self.bias[c], self.relu)
    }
}

/// The tile into `out[p][c]` for pixel `p` and output channel `c` of the block, through `epi`.
///
/// # Panics
/// When a read would leave the operands, or `epi` has fewer than 16 channels.
pub(crate) fn tile(t: &Tile<'_>, epi: &Epilogue<'_>, out: &mut [[f32; TILE_CO]; TILE_PX]) {
    t.check();
    assert!(epi.scale.len() >= TILE_CO && epi.bias.len() >= TILE_CO);
    #[cfg(target_arch = "x86_64")]
    if std::arch::is_x86_feature_detected!("avx2") {
        // SAFETY: the CPU has AVX2 (checked just above), `check` bounded every read and `epi` has 16 channels.
        unsafe { tile_avx2(t, epi, out) };
        return;
    }
    tile_portable(t, epi, out);
}

/// [`tile`] without AVX2: [`tile_scalar`]'s sums through the epilogue.
pub(crate) fn tile_portable(t: &Tile<'_>, epi: &Epilogue<'_>, out: &mut [[f32; TILE_CO]; TILE_PX]) {
    let acc = tile_scalar(t);
    for (o, a) in out.iter_mut().zip(&acc) {
        for (c, (o, &a)) in o.iter_mut().zip(a).enumerate() {
            *o = epi.apply(c, a);
        }
    }
}

/// [`tile`] in plain Rust, the reference the AVX2 version is tested against.
pub(crate) fn tile_scalar(t: &Tile<'_>) -> [[i32; TILE_CO]; TILE_PX] {
    t.check();
    let mut acc = [[0i32; TILE_CO]; TILE_PX];
    for (ti, &(_, toff)) in t.taps.iter().enumerate() {
        for q in 0..t.cq {
            let w = &t.w[(ti * t.cq + q) * t.wq_stride..][..4 * TILE_CO];
            for (p, a) in acc.iter_mut().enumerate() {
                let x = &t.x[t.bases[p] + toff + 4 * q..][..4];
                for (c, a) in a.iter_mut().enumerate() {
                    let w = &w[4 * c..4 * c + 4];
                    *a += (0..4).map(|j| x[j] as i32 * w[j] as i32).sum::<i32>();
                }
            }
        }
    }
    acc
}

/// [`tile`] with AVX2.
///
/// # Safety
/// The CPU must have AVX2, `t` must pass [`Tile::check`] and `epi` have at least 16 channels.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
unsafe fn tile_avx2(t: &Tile<'_>, epi: &Epilogue<'_>, out: &mut [[f32; TILE_CO]; TILE_PX]) {
    use std::arch::x86_64::*;
    let ones = _mm256_set1_epi16(1);
    let mut acc = [[_mm256_setzero_si256(); 2]; TILE_PX];
    let (x, w) = (t.x.as_ptr(), t.w.as_ptr());
    for (ti, &(_, toff)) in t.taps.iter().enumerate() {
        let px = t.bases.map(|b| b + toff);
        for q in 0..t.cq {
            // SAFETY: quad `ti * cq + q` of the weights and bytes `px[p] + 4q .. + 4` of the activations are in
            // bounds (`Tile::check`); the loads are unaligned.
            unsafe {
                let wp = w.add((ti * t.cq + q) * t.wq_stride) as *const __m256i;
                let (w0, w1) = (_mm256_loadu_si256(wp), _mm256_loadu_si256(wp.add(1)));
                for (p, a) in acc.iter_mut().enumerate() {
                    let v = (x.add(px[p] + 4 * q) as *const i32).read_unaligned();
                    let b = _mm256_set1_epi32(v);
                    let s0 = _mm256_madd_epi16(_mm256_maddubs_epi16(b, w0), ones);
                    let s1 = _mm256_madd_epi16(_mm256_maddubs_epi16(b, w1), ones);
                    a[0] = _mm256_add_epi32(a[0], s0);
                    a[1] = _mm256_add_epi32(a[1], s1);
                }
            }
        }
    }
    // SAFETY: `epi` has 16 scales and biases (the caller's promise); unaligned loads.
    let (s, b) = unsafe {
        let (s, b) = (epi.scale.as_ptr(), epi.bias.as_ptr());
        (
            [_mm256_loadu_ps(s), _mm256_loadu_ps(s.add(8))],
            [_mm256_loadu_ps(b), _mm256_loadu_ps(b.add(8))],
        )
    };
    let zero = _mm256_setzero_ps();
    for (o, a) in out.iter_mut().zip(&acc) {
        for h in 0..2 {
            let y = _mm256_add_ps(_mm256_mul_ps(_mm256_cvtepi32_ps(a[h]), s[h]), b[h]);
            // max(0, y) returns y when y is NaN or -0, as `simd::act` does.
            let y = if epi.relu { _mm256_max_ps(zero, y) } else { y };
            // SAFETY: `o` holds 16 f32: two unaligned 8-lane stores.
            unsafe { _mm256_storeu_ps(o.as_mut_ptr().add(8 * h), y) };
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(200))]

        /// The dispatched tile (AVX2 where the CPU has it) and the portable one equal the plain sums through
        /// the epilogue bit for bit, at the extremes of the operand ranges too (activations 0..=127, weights
        /// -127..=127).
        #[test]
        fn tile_equals_the_plain_sums(
            cq in 1usize..9, ntaps in 1usize..5, seed in 0u64..10_000, extreme in any::<bool>(),
        ) {
            let cp = 4 * cq;
            let pixels = 12;
            let mut s = seed.wrapping_mul(0x9E37_79B9_7F4A_7C15) | 1;
            let mut next = || { s ^= s << 13; s ^= s >> 7; s ^= s << 17; s };
            let x: Vec<u8> = (0..pixels * cp)
                .map(|_| if extreme { 127 } else { (next() % 128) as u8 })
                .collect();
            let taps: Vec<(usize, usize)> = (0..ntaps).map(|t| (t, (next() as usize % 4) * cp)).collect();
            let wq_stride = 4 * TILE_CO + 4 * (next() as usize % 3);
            let w: Vec<i8> = (0..ntaps * cq * wq_stride)
                .map(|i| if extreme { if i % 2 == 0 { 127 } else { -127 } } else { (next() % 255) as i8 })
                .map(|v| v.max(-127))
                .collect();
            let bases = [0, 3 * cp, 5 * cp, 7 * cp];
            let t = Tile { x: &x, bases, taps: &taps, cq, w: &w, wq_stride };
            let scale: Vec<f32> = (0..TILE_CO).map(|c| 1e-3 * (c + 1) as f32).collect();
            let bias: Vec<f32> = (0..TILE_CO).map(|c| c as f32 - 8.0).collect();
            let want = tile_scalar(&t);
            for relu in [false, true] {
                let epi = Epilogue { scale: &scale, bias: &bias, relu };
                let (mut got, mut portable) = ([[f32::NAN; TILE_CO]; TILE_PX], [[f32::NAN; TILE_CO]; TILE_PX]);
                tile(&t, &epi, &mut got);
                tile_portable(&t, &epi, &mut portable);
                for ((g, p), w) in got.iter().zip(&portable).zip(&want) {
                    for c in 0..TILE_CO {
                        prop_assert_eq!(g[c].to_bits(), epi.apply(c, w[c]).to_bits());
                        prop_assert_eq!(p[c].to_bits(), epi.apply(c, w[c]).to_bits());
                    }
                }
            }
            // And the scalar one against the definition, for pixel 1, channel 5.
            let mut sum = 0i32;
            for (ti, &(_, off)) in taps.iter().enumerate() {
                for ci in 0..cp {
                    let wv = w[(ti * cq + ci / 4) * wq_stride + 5 * 4 + ci % 4] as i32;
                    sum += wv * x[bases[1] + off + ci] as i32;
                }
            }
            prop_assert_eq!(want[1][5], sum);
        }
    }
}
