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

/// Defines `pub(crate) fn $name`, which runs the `#[inline(always)]` function `$body` compiled with AVX-512F
/// when the CPU has it (through `$avx`, defined here too) and as built for the baseline otherwise.
macro_rules! avx512_dispatch {
    ($(#[$doc:meta])* fn $name:ident<$($g:ident: $gt:ty),*> / $avx:ident ($($a:ident: $t:ty),*) => $body:ident) => {
        $(#[$doc])*
        #[inline]
        pub(crate) fn $name<$(const $g: $gt),*>($($a: $t),*) {
            #[cfg(target_arch = "x86_64")]
            if avx512() {
                // SAFETY: the CPU supports AVX-512F (checked just above), `$avx`'s only precondition.
                unsafe { $avx($($a),*) };
                return;
            }
            $body($($a),*);
        }

        #[doc = concat!("[`", stringify!($name), "`] compiled with AVX-512F.")]
        ///
        /// # Safety
        /// The CPU must support AVX-512F (`is_x86_feature_detected!("avx512f")`). There is no precondition on
        /// the slices: their lengths are checked as in the safe function (a panic, not UB).
        #[cfg(target_arch = "x86_64")]
        #[target_feature(enable = "avx512f")]
        unsafe fn $avx<$(const $g: $gt),*>($($a: $t),*) {
            $body($($a),*);
        }
    };
}

avx512_dispatch! {
    /// `dst[qx*S + r] = act(src[r][qx] + bias)` for `qx < dst.len() / S`: `S` column phases interleaved into
    /// one output row with contiguous stores.
    ///
    /// # Panics
    /// When a source is shorter than `dst.len() / S`.
    fn interleave<S: usize> / interleave_avx512 (src: [&[f32]; S], bias: f32, relu: bool, dst: &mut [f32])
        => interleave_body
}

/// [`interleave`] for a phase count `s` known at run time: phase `r`'s row is `src(r)`. Returns false, and
/// writes nothing, when `s` is not 1 to 4.
///
/// # Panics
/// When a source is shorter than `dst.len() / s`.
#[inline]
pub(crate) fn interleave_up_to_4<'a>(
    s: usize,
    src: impl Fn(usize) -> &'a [f32],
    bias: f32,
    relu: bool,
    dst: &mut [f32],
) -> bool {
    match s {
        1 => interleave([src(0)], bias, relu, dst),
        2 => interleave([src(0), src(1)], bias, relu, dst),
        3 => interleave([src(0), src(1), src(2)], bias, relu, dst),
        4 => interleave([src(0), src(1), src(2), src(3)], bias, relu, dst),
        _ => return false,
    }
    true
}

/// [`interleave_up_to_4`], and for any other phase count `s` a plain strided loop: `dst[j*s + r] =
/// act(src(r)[j] + bias)`.
///
/// # Panics
/// When a source is shorter than `dst.len() / s`.
#[inline]
pub(crate) fn interleave_phases<'a>(
    s: usize,
    src: impl Fn(usize) -> &'a [f32],
    bias: f32,
    relu: bool,
    dst: &mut [f32],
) {
    if interleave_up_to_4(s, &src, bias, relu, dst) {
        return;
    }
    for r in 0..s {
        for (o, &v) in dst[r..].iter_mut().step_by(s).zip(src(r)) {
            *o = act(v + bias, relu);
        }
    }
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

avx512_dispatch! {
    /// `dst[j] = sc * src[j * step]` for `j < dst.len()` (`src` holds at least `(dst.len() - 1) * step + 1`).
    ///
    /// # Panics
    /// When `src` is too short.
    fn gather_scaled<> / gather_scaled_avx512 (dst: &mut [f32], src: &[f32], step: usize, sc: f32)
        => gather_scaled_body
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

avx512_dispatch! {
    /// `dst[j] += src[j]`.
    ///
    /// # Panics
    /// When the lengths differ.
    fn add_assign<> / add_assign_avx512 (dst: &mut [f32], src: &[f32]) => add_assign_body
}

#[inline(always)]
fn add_assign_body(dst: &mut [f32], src: &[f32]) {
    assert_eq!(dst.len(), src.len());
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
            for s in 1..=4 {
                let mut d = vec![f32::NAN; 10 * s];
                assert!(interleave_up_to_4(s, |r| &srcs[r], 0.5, relu, &mut d));
                for (i, v) in d.iter().enumerate() {
                    assert_eq!(*v, act(srcs[i % s][i / s] + 0.5, relu));
                }
            }
            let mut d = vec![f32::NAN; 10];
            assert!(!interleave_up_to_4(5, |r| &srcs[r % 4], 0.5, relu, &mut d));
            assert!(d.iter().all(|v| v.is_nan()));
        }
    }
}
