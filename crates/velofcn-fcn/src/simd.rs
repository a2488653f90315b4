//! Elementwise loops of the forward (deconv scatter, space-to-depth) compiled twice, for the baseline target and
//! with AVX-512F, and picked at run time: the crate is built for baseline x86-64 (SSE2), where these loops
//! vectorize poorly; faer's GEMMs dispatch on the CPU themselves.

/// Bias already added: ReLU when `relu` (NaN passes through).
#[inline(always)]
pub(crate) fn act(v: f32, relu: bool) -> f32 {
    if relu && v < 0.0 { 0.0 } else { v }
}

/// Whether the AVX-512F versions can run on this CPU.
#[inline]
fn avx512() -> bool {
    #[cfg(target_arch = "x86_64")]
    {
        std::arch::is_x86_feature_detected!("avx512f")
    }
    #[cfg(not(target_arch = "x86_64"))]
    {
        false
    }
}

/// `dst[qx*S + r] = act(src[r][qx] + bias)` for `qx < dst.len() / S`: `S` column phases interleaved into one
/// output row with contiguous stores.
///
/// # Panics
/// When a source is shorter than `dst.len() / S`.
#[inline]
pub(crate) fn interleave<const S: usize>(src: [&[f32]; S], bias: f32, relu: bool, dst: &mut [f32]) {
    #[cfg(target_arch = "x86_64")]
    if avx512() {
        // SAFETY: the CPU supports AVX-512F (checked just above), the only precondition.
        unsafe { interleave_avx512(src, bias, relu, dst) };
        return;
    }
    interleave_body(src, bias, relu, dst);
}

/// [`interleave`] compiled with AVX-512F.
///
/// # Safety
/// The CPU must support AVX-512F (`is_x86_feature_detected!("avx512f")`). There is no precondition on the
/// slices: their lengths are checked as in [`interleave`] (a panic, not UB).
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f")]
unsafe fn interleave_avx512<const S: usize>(
    src: [&[f32]; S],
    bias: f32,
    relu: bool,
    dst: &mut [f32],
) {
    interleave_body(src, bias, relu, dst);
}

#[inline(always)]
fn interleave_body<const S: usize>(src: [&[f32]; S], bias: f32, relu: bool, dst: &mut [f32]) {
    let q = dst.len() / S;
    let src = src.map(|s| &s[..q]);
    for (i, o) in dst.chunks_exact_mut(S).enumerate() {
        for r in 0..S {
            o[r] = act(src[r][i] + bias, relu);
        }
    }
}

/// `dst[j] = sc * src[j * step]` for `j < dst.len()` (`src` holds at least `(dst.len() - 1) * step + 1`).
///
/// # Panics
/// When `src` is too short.
#[inline]
pub(crate) fn gather_scaled(dst: &mut [f32], src: &[f32], step: usize, sc: f32) {
    #[cfg(target_arch = "x86_64")]
    if avx512() {
        // SAFETY: the CPU supports AVX-512F (checked just above), the only precondition.
        unsafe { gather_scaled_avx512(dst, src, step, sc) };
        return;
    }
    gather_scaled_body(dst, src, step, sc);
}

/// [`gather_scaled`] compiled with AVX-512F.
///
/// # Safety
/// The CPU must support AVX-512F (`is_x86_feature_detected!("avx512f")`). There is no precondition on the
/// slices: their lengths are checked as in [`gather_scaled`] (a panic, not UB).
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f")]
unsafe fn gather_scaled_avx512(dst: &mut [f32], src: &[f32], step: usize, sc: f32) {
    gather_scaled_body(dst, src, step, sc);
}

#[inline(always)]
fn gather_scaled_body(dst: &mut [f32], src: &[f32], step: usize, sc: f32) {
    if dst.is_empty() {
        return;
    }
    let src = &src[..(dst.len() - 1) * step + 1];
    match step {
        1 => dst.iter_mut().zip(src).for_each(|(d, &v)| *d = v * sc),
        2 => gather_step::<2>(dst, src, sc),
        4 => gather_step::<4>(dst, src, sc),
        _ => {
            for (d, &v) in dst.iter_mut().zip(src.iter().step_by(step)) {
                *d = v * sc;
            }
        }
    }
}

#[inline(always)]
fn gather_step<const K: usize>(dst: &mut [f32], src: &[f32], sc: f32) {
    let full = src.len() / K;
    let (head, tail) = dst.split_at_mut(full.min(dst.len()));
    for (d, c) in head.iter_mut().zip(src.chunks_exact(K)) {
        *d = c[0] * sc;
    }
    // At most one element: the last one, whose chunk is partial.
    for (d, &v) in tail.iter_mut().zip(src[full * K..].iter()) {
        *d = v * sc;
    }
}

/// `dst[j] += src[j]`.
///
/// # Panics
/// When the lengths differ.
#[inline]
pub(crate) fn add_assign(dst: &mut [f32], src: &[f32]) {
    assert_eq!(dst.len(), src.len());
    #[cfg(target_arch = "x86_64")]
    if avx512() {
        // SAFETY: the CPU supports AVX-512F (checked just above), the only precondition.
        unsafe { add_assign_avx512(dst, src) };
        return;
    }
    add_assign_body(dst, src);
}

/// [`add_assign`] compiled with AVX-512F.
///
/// # Safety
/// The CPU must support AVX-512F (`is_x86_feature_detected!("avx512f")`). There is no precondition on the
/// slices: their lengths are checked as in [`add_assign`] (a panic, not UB).
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f")]
unsafe fn add_assign_avx512(dst: &mut [f32], src: &[f32]) {
    add_assign_body(dst, src);
}

#[inline(always)]
fn add_assign_body(dst: &mut [f32], src: &[f32]) {
    dst.iter_mut().zip(src).for_each(|(d, &v)| *d += v);
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn both_versions_match_the_definitions() {
        let src: Vec<f32> = (0..41).map(|i| i as f32 - 20.5).collect();
        for step in 1..6 {
            for n in 0..=40 / step + 1 {
                let mut a = vec![f32::NAN; n];
                let mut b = vec![f32::NAN; n];
                gather_scaled(&mut a, &src, step, 0.5);
                gather_scaled_body(&mut b, &src, step, 0.5);
                for j in 0..n {
                    assert_eq!(a[j], 0.5 * src[j * step]);
                    assert_eq!(b[j], a[j]);
                }
            }
        }
        let srcs: Vec<Vec<f32>> = (0..4)
            .map(|r| (0..11).map(|i| (i * 4 + r) as f32 - 20.0).collect())
            .collect();
        for relu in [false, true] {
            let mut d4 = vec![f32::NAN; 40];
            interleave([&srcs[0], &srcs[1], &srcs[2], &srcs[3]], 0.5, relu, &mut d4);
            let mut d2 = vec![f32::NAN; 22];
            interleave([&srcs[0], &srcs[1]], 0.5, relu, &mut d2);
            for (i, v) in d4.iter().enumerate() {
                assert_eq!(*v, act(srcs[i % 4][i / 4] + 0.5, relu));
            }
            for (i, v) in d2.iter().enumerate() {
                assert_eq!(*v, act(srcs[i % 2][i / 2] + 0.5, relu));
            }
        }
    }
}
