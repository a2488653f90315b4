//! The exact pair check of the neighbour index, vectorised across stored candidates.
//!
//! The index keeps its f32 corner vectors in blocks of [`LANES`] candidates, coordinate-major inside a block
//! (`block[k][lane]`), so one query vector is checked against 8 candidates with plain lane-wise arithmetic that
//! the compiler turns into SIMD. Each lane performs exactly the operations of [`super::dist2`] in the same order
//! (8 partial sums over the 3 chunks of 8 coordinates, then the same pairwise tree), so every lane's result is
//! bit-identical to `dist2`: IEEE f32 add, subtract and multiply are exactly rounded, Rust never fuses them into
//! FMAs, and SSE2 and AVX2 round the same way. On x86-64 an AVX2 build of the same code is picked at run time.

use super::CODE;

/// Candidates per block.
pub(crate) const LANES: usize = 8;

/// `LANES` corner vectors, coordinate-major.
pub(crate) type Block = [[f32; LANES]; CODE];

/// `[1; LANES]` then `[0; LANES]`: lane `j` of `MASK[LANES - n..]` is 1 exactly when `j < n`.
const MASK: [u32; 2 * LANES] = {
    let mut m = [0u32; 2 * LANES];
    let mut i = 0;
    while i < LANES {
        m[i] = 1;
        i += 1;
    }
    m
};

/// `hit[j] = (dist2(x, candidate j of blk) < d2)`, 1 or 0.
#[inline(always)]
fn block_hits(x: &[f32; CODE], blk: &Block, d2: f32) -> [u32; LANES] {
    let mut hit = [0u32; LANES];
    // One lane's whole computation per iteration: the loop over lanes is what vectorises.
    for j in 0..LANES {
        let mut acc = [0.0f32; 8];
        for l in 0..8 {
            let d = x[l] - blk[l][j];
            // `dist2` starts its sums at +0.0, and +0.0 + d*d == d*d bit for bit (d*d >= +0).
            acc[l] = d * d;
        }
        for chunk in 1..3 {
            for l in 0..8 {
                let d = x[8 * chunk + l] - blk[8 * chunk + l][j];
                acc[l] += d * d;
            }
        }
        let s = ((acc[0] + acc[4]) + (acc[1] + acc[5])) + ((acc[2] + acc[6]) + (acc[3] + acc[7]));
        hit[j] = u32::from(s < d2);
    }
    hit
}

/// Counts the stored candidates `q` in `lo..hi` with `dist2(x, v_q) < d2`, adds 1 to `counts[q]` for each, and
/// returns how many there were. `blocks` holds candidate `q` in lane `q % LANES` of block `q / LANES`;
/// `counts.len() >= LANES * blocks.len()` and `hi <= LANES * blocks.len()`.
#[inline(always)]
fn hits_in_range_impl(
    x: &[f32; CODE],
    blocks: &[Block],
    lo: usize,
    hi: usize,
    d2: f32,
    counts: &mut [u32],
) -> u32 {
    if lo >= hi {
        return 0;
    }
    let (b0, b1) = (lo / LANES, (hi - 1) / LANES + 1);
    let (Some(blocks), Some(counts)) = (blocks.get(b0..b1), counts.get_mut(b0 * LANES..b1 * LANES))
    else {
        return 0;
    };
    let last = b1 - b0 - 1;
    let mut total = [0u32; LANES];
    for (i, (blk, dst)) in blocks
        .iter()
        .zip(counts.chunks_exact_mut(LANES))
        .enumerate()
    {
        let mut h = block_hits(x, blk, d2);
        if i == 0 || i == last {
            // Lanes before `lo` in the first block and from `hi` on in the last one are not in the range.
            let keep_from = if i == 0 { lo - b0 * LANES } else { 0 };
            let keep_to = if i == last {
                hi - (b1 - 1) * LANES
            } else {
                LANES
            };
            let (from, to) = (
                &MASK[LANES - keep_from..][..LANES],
                &MASK[LANES - keep_to..][..LANES],
            );
            for j in 0..LANES {
                h[j] &= (1 - from[j]) & to[j];
            }
        }
        for j in 0..LANES {
            dst[j] += h[j];
            total[j] += h[j];
        }
    }
    total.iter().sum()
}

/// The portable build of [`hits_in_range`].
pub(crate) fn hits_in_range_portable(
    x: &[f32; CODE],
    blocks: &[Block],
    lo: usize,
    hi: usize,
    d2: f32,
    counts: &mut [u32],
) -> u32 {
    hits_in_range_impl(x, blocks, lo, hi, d2, counts)
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
fn hits_in_range_avx2(
    x: &[f32; CODE],
    blocks: &[Block],
    lo: usize,
    hi: usize,
    d2: f32,
    counts: &mut [u32],
) -> u32 {
    hits_in_range_impl(x, blocks, lo, hi, d2, counts)
}

/// Whether this CPU runs the AVX2 build.
pub(crate) fn has_avx2() -> bool {
    #[cfg(target_arch = "x86_64")]
    {
        std::arch::is_x86_feature_detected!("avx2")
    }
    #[cfg(not(target_arch = "x86_64"))]
    {
        false
    }
}

/// See [`hits_in_range_impl`]; `avx2` must be [`has_avx2`] (a `false` always works).
#[inline]
pub(crate) fn hits_in_range(
    avx2: bool,
    x: &[f32; CODE],
    blocks: &[Block],
    lo: usize,
    hi: usize,
    d2: f32,
    counts: &mut [u32],
) -> u32 {
    #[cfg(target_arch = "x86_64")]
    if avx2 {
        // SAFETY: `avx2` is only true when `has_avx2()` found the CPU feature at run time.
        return unsafe { hits_in_range_avx2(x, blocks, lo, hi, d2, counts) };
    }
    let _ = avx2;
    hits_in_range_portable(x, blocks, lo, hi, d2, counts)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::index::dist2;
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    #[test]
    fn lanes_agree_with_dist2_bit_for_bit_and_ranges_are_masked() {
        let mut rng = ChaCha8Rng::seed_from_u64(5);
        let n: usize = 37;
        let base: [f32; CODE] = std::array::from_fn(|_| rng.random_range(-50.0..50.0));
        let vecs: Vec<[f32; CODE]> = (0..n)
            .map(|_| base.map(|b| b + rng.random_range(-0.4f32..0.4)))
            .collect();
        let mut blocks = vec![[[0.0f32; LANES]; CODE]; n.div_ceil(LANES)];
        for (q, v) in vecs.iter().enumerate() {
            for k in 0..CODE {
                blocks[q / LANES][k][q % LANES] = v[k];
            }
        }
        let x = vecs[3];
        // Thresholds at the candidates' own distances, so both outcomes and exact ties occur.
        let mut ds: Vec<f32> = vecs.iter().map(|v| dist2(&x, v)).collect();
        ds.sort_by(f32::total_cmp);
        let ranges = [
            (0, n),
            (5, 6),
            (7, 17),
            (9, 9),
            (30, 37),
            (8, 16),
            (3, 8),
            (16, 17),
        ];
        for d2 in [ds[n / 2], ds[n / 3], ds[0], ds[n - 1], f32::MAX] {
            for (lo, hi) in ranges {
                for use_avx2 in [false, has_avx2()] {
                    let mut counts = vec![0u32; blocks.len() * LANES];
                    let got = hits_in_range(use_avx2, &x, &blocks, lo, hi, d2, &mut counts);
                    let want: Vec<u32> = (0..blocks.len() * LANES)
                        .map(|q| u32::from((lo..hi).contains(&q) && dist2(&x, &vecs[q]) < d2))
                        .collect();
                    assert_eq!(counts, want, "d2 {d2} range {lo}..{hi}");
                    assert_eq!(got, want.iter().sum::<u32>());
                }
            }
        }
    }
}
