//! Per-image layer kernels: conv backward via im2col + GEMM, transposed conv backward via im2col of the output
//! gradient, softmax over channels. The conv forward lives in [`crate::conv`], the transposed conv forward in
//! [`crate::subpixel`]; a GEMM + col2im forward ([`deconv_forward_col`]) is kept as the second, independent
//! implementation the latter is tested against.

use crate::gemm::{gemm, rm, rm_mut};
use crate::im2col::{ConvGeom, col2im_add, im2col};
use crate::simd::act;
use faer::Par;

/// `y = b + v` then ReLU (`v < 0 -> 0`; NaN passes through) on a `[c, p]` buffer.
pub(crate) fn bias_act(y: &mut [f32], b: &[f32], relu: bool) {
    let p = y.len() / b.len();
    for (yc, &bc) in y.chunks_exact_mut(p).zip(b) {
        for v in yc {
            *v = act(*v + bc, relu);
        }
    }
}

/// Conv backward on one image, given `dy` = dL/d(pre-activation) `[cout, ho*wo]`:
/// `dw += dy * col^T`, `db += sum_p dy`, and `dx += col2im(W^T * dy)` when `dx` is given.
#[allow(clippy::too_many_arguments)]
pub fn conv_backward(
    g: &ConvGeom,
    x: &[f32],
    scale: &[f32],
    w: &[f32],
    dy: &[f32],
    col: &mut [f32],
    dw: &mut [f32],
    db: &mut [f32],
    dx: Option<&mut [f32]>,
    par: Par,
) {
    let (k, p) = (g.col_rows(), g.col_cols());
    let col = &mut col[..k * p];
    im2col(g, x, scale, col);
    let dym = rm(dy, g.cout, p);
    gemm(
        rm_mut(dw, g.cout, k),
        true,
        dym,
        rm(col, k, p).transpose(),
        par,
    );
    row_sums_add(dy, p, db);
    if let Some(dx) = dx {
        gemm(
            rm_mut(col, k, p),
            false,
            rm(w, g.cout, k).transpose(),
            dym,
            par,
        );
        col2im_add(g, col, dx);
    }
}

fn row_sums_add(m: &[f32], cols: usize, out: &mut [f32]) {
    for (o, row) in out.iter_mut().zip(m.chunks_exact(cols)) {
        *o += row.iter().map(|&v| v as f64).sum::<f64>() as f32;
    }
}

/// Transposed conv forward by GEMM + col2im (`ga` = [`ConvGeom::deconv_adjoint`]):
/// `y = act(col2im(W^T x) + b)`, `x` is `[cin, hi*wi]`, `W` is `[cin, cout*kh*kw]`.
#[allow(clippy::too_many_arguments)]
pub fn deconv_forward_col(
    ga: &ConvGeom,
    x: &[f32],
    w: &[f32],
    b: &[f32],
    relu: bool,
    col: &mut [f32],
    y: &mut [f32],
    par: Par,
) {
    let (k, p) = (ga.col_rows(), ga.col_cols());
    let col = &mut col[..k * p];
    gemm(
        rm_mut(col, k, p),
        false,
        rm(w, ga.cout, k).transpose(),
        rm(x, ga.cout, p),
        par,
    );
    let y = &mut y[..ga.cin * ga.hi * ga.wi];
    y.fill(0.0);
    col2im_add(ga, col, y);
    bias_act(y, b, relu);
}

/// One input source of a transposed conv's backward: the source activation (`[c, hi*wi]`, one image), the
/// first input channel it occupies, and where its gradient goes.
pub struct Source<'a> {
    /// The activation that was concatenated into the input.
    pub x: &'a [f32],
    /// First input channel of this source.
    pub c0: usize,
    /// dL/dx for this source, accumulated (`None`: not needed).
    pub dx: Option<&'a mut [f32]>,
}

/// Transposed conv backward on one image, `dy` = dL/d(pre-activation) `[cout, ho*wo]`. With
/// `col = im2col_adjoint(dy)` (`[cout*kh*kw, hi*wi]`): `dW[c0.., :] += x * col^T`, `db += sum dy`,
/// `dx += W[c0.., :] * col` for each source.
#[allow(clippy::too_many_arguments)]
pub fn deconv_backward(
    ga: &ConvGeom,
    w: &[f32],
    dy: &[f32],
    sources: &mut [Source<'_>],
    col: &mut [f32],
    dw: &mut [f32],
    db: &mut [f32],
    par: Par,
) {
    let (k, p) = (ga.col_rows(), ga.col_cols());
    let col = &mut col[..k * p];
    im2col(ga, dy, &[], col);
    row_sums_add(dy, ga.hi * ga.wi, db);
    let colm = rm(col, k, p);
    for s in sources.iter_mut() {
        let c = s.x.len() / p;
        let dws = &mut dw[s.c0 * k..(s.c0 + c) * k];
        gemm(
            rm_mut(dws, c, k),
            true,
            rm(s.x, c, p),
            colm.transpose(),
            par,
        );
        if let Some(dx) = s.dx.as_deref_mut() {
            gemm(rm_mut(dx, c, p), true, rm(&w[s.c0 * k..], c, k), colm, par);
        }
    }
}

/// `e^x` in f32 without libm (so the loops around it vectorize): Cody-Waite range reduction to
/// `r in [-ln2/2, ln2/2]` and a degree-6 polynomial, relative error below 2e-7. Inputs are clamped to
/// `[-87.3, 88.3]` (so tiny results are ~1e-38, not 0, and large ones stay finite); NaN gives NaN.
#[inline]
pub fn exp_f32(x: f32) -> f32 {
    const ROUND: f32 = 12_582_912.0; // 1.5 * 2^23: adding and subtracting it rounds to the nearest integer.
    let x = x.clamp(-87.3, 88.3);
    let k = (x * std::f32::consts::LOG2_E + ROUND) - ROUND;
    let r = x - k * 0.693_145_75 - k * 1.428_606_8e-6;
    let p = 1.0
        + r * (1.0
            + r * (0.5
                + r * (0.166_666_67
                    + r * (0.041_666_668 + r * (0.008_333_452 + r * 0.001_388_89)))));
    // `k as i32` is 0 for NaN, and then p is NaN.
    p * f32::from_bits(((k as i32 + 127) as u32) << 23)
}

/// Softmax over the 2 channels of a `[2, p]` buffer, in place (the front/rear head of deconv6b). Same arithmetic
/// as [`softmax_channels`] with `c = 2`.
pub fn softmax2_in_place(planes: &mut [f32]) {
    let p = planes.len() / 2;
    let (l0, l1) = planes.split_at_mut(p);
    for (a, b) in l0.iter_mut().zip(l1.iter_mut()) {
        (*a, *b) = softmax2(*b - *a);
    }
}

/// The 2-way softmax `(p0, p1)` of logits whose difference is `d = l1 - l0`: the larger class gets
/// `1 / (1 + e^-|d|)`, the other `e^-|d| / (1 + e^-|d|)`. A NaN `d` gives NaN.
#[inline]
fn softmax2(d: f32) -> (f32, f32) {
    let e = exp_f32(-d.abs());
    let hi = 1.0 / (1.0 + e);
    let lo = e * hi;
    if d >= 0.0 { (lo, hi) } else { (hi, lo) }
}

/// The 2-way softmax from the difference of the logits, `d = [p]` (channel 1's logit minus channel 0's) into
/// `probs = [2, p]`: the same values as [`softmax_channels`] with `c = 2` on the logits themselves, up to the
/// rounding of the difference.
pub fn softmax2_from_diff(d: &[f32], probs: &mut [f32]) {
    let (p0, p1) = probs.split_at_mut(d.len());
    for ((&d, q0), q1) in d.iter().zip(p0.iter_mut()).zip(p1.iter_mut()) {
        (*q0, *q1) = softmax2(d);
    }
}

/// Softmax over the channels of a `[c, p]` buffer, `logits -> probs`. A NaN logit makes that pixel's
/// probabilities NaN; never panics.
pub fn softmax_channels(logits: &[f32], c: usize, probs: &mut [f32]) {
    let p = logits.len() / c;
    if c == 2 {
        let (l0, l1) = logits.split_at(p);
        let (p0, p1) = probs.split_at_mut(p);
        for (((&a, &b), q0), q1) in l0.iter().zip(l1).zip(p0.iter_mut()).zip(p1.iter_mut()) {
            (*q0, *q1) = softmax2(b - a);
        }
        return;
    }
    for i in 0..p {
        let mut m = f32::NEG_INFINITY;
        for ch in 0..c {
            m = m.max(logits[ch * p + i]);
        }
        let mut sum = 0.0;
        for ch in 0..c {
            let e = exp_f32(logits[ch * p + i] - m);
            probs[ch * p + i] = e;
            sum += e;
        }
        let inv = 1.0 / sum;
        for ch in 0..c {
            probs[ch * p + i] *= inv;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::{ConvSpec, LayerShape};
    use crate::reference::{self, noise};
    use crate::subpixel::DeconvPlan;
    use proptest::prelude::*;

    /// `(conv shape, deconv shape)` over odd sizes: a deconv whose output is the conv's input.
    fn shapes() -> impl Strategy<Value = (LayerShape, LayerShape)> {
        let convs = reference::conv_shapes(
            [1..5, 1..5, 1..10, 1..12],
            [1..6, 1..9],
            [1..5, 1..5],
            [0..3, 0..4],
        );
        convs.prop_filter_map("deconv of the conv's output is empty", |conv| {
            let ([kh, kw], [sh, sw], [ph, pw]) =
                (conv.spec.kernel, conv.spec.stride, conv.spec.padding);
            // Deconv with the same kernel/stride/padding from (ho, wo): its natural output size.
            let dho = ((conv.ho - 1) * sh + kh)
                .checked_sub(2 * ph)
                .filter(|&v| v > 0)?;
            let dwo = ((conv.wo - 1) * sw + kw)
                .checked_sub(2 * pw)
                .filter(|&v| v > 0)?;
            let spec = ConvSpec {
                out_channels: conv.cin,
                ..conv.spec
            };
            let deconv = LayerShape {
                spec,
                cin: conv.cout(),
                hi: conv.ho,
                wi: conv.wo,
                ho: dho,
                wo: dwo,
            };
            Some((conv, deconv))
        })
    }

    fn close(a: &[f32], b: &[f32], tol: f32) -> Result<(), TestCaseError> {
        prop_assert_eq!(a.len(), b.len());
        for (i, (x, y)) in a.iter().zip(b).enumerate() {
            prop_assert!(
                (x - y).abs() <= tol * (1.0 + y.abs()),
                "at {}: {} vs {}",
                i,
                x,
                y
            );
        }
        Ok(())
    }

    /// The transposed-conv plan of `s` in form 0 (as planned: Winograd where it fits), 1 (no Winograd: shift
    /// groups where they fit), 2 (one GEMM per tap) or 3 (gather).
    fn deconv_form(s: &LayerShape, form: usize) -> DeconvPlan {
        let plan = DeconvPlan::new(s).with_gather(form == 3);
        match form {
            1 => plan.without_winograd(),
            2 => plan.without_shifts(),
            _ => plan,
        }
    }

    fn relu(v: &mut [f32]) {
        v.iter_mut().for_each(|x| *x = x.max(0.0));
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(200))]

        #[test]
        fn deconv_subpixel_and_col2im_match_direct((_, s) in shapes(), seed in 0u64..1000, act in any::<bool>()) {
            let x = noise(s.cin * s.hi * s.wi, seed);
            let w = noise(s.weight_len(), seed + 1);
            let b = noise(s.cout(), seed + 2);
            let mut want = reference::deconv(&s, &x, &w, &b);
            if act { relu(&mut want); }
            for form in 0..4 {
                let plan = deconv_form(&s, form);
                let mut xp = vec![0.0; plan.padded_len()];
                // Two sources, like a concat: split the channels.
                let split = s.cin / 2;
                let plane = s.hi * s.wi;
                plan.pad_in(&x[..split * plane], 0, &mut xp);
                plan.pad_in(&x[split * plane..], split, &mut xp);
                let mut tmp = vec![f32::NAN; plan.tmp_len(2)];
                let mut wt = vec![0.0; plan.packed_len()];
                plan.pack_weights(&w, &mut wt);
                for par in [Par::Seq, Par::rayon(2)] {
                    let mut y = vec![f32::NAN; s.cout() * s.ho * s.wo];
                    plan.forward(&xp, &wt, &b, act, &mut tmp, &mut y, par);
                    close(&y, &want, 1e-5)?;
                }
            }
            let ga = ConvGeom::deconv_adjoint(&s);
            let mut col = vec![0.0; ga.col_rows() * ga.col_cols()];
            let mut y2 = vec![f32::NAN; want.len()];
            deconv_forward_col(&ga, &x, &w, &b, act, &mut col, &mut y2, Par::Seq);
            close(&y2, &want, 1e-5)?;
        }

        /// Two deconvs with one input planned as one (concatenated outputs) equal each run alone.
        #[test]
        fn deconv_pair_matches_both_layers((_, s) in shapes(), extra in 1..4usize, seed in 0u64..1000) {
            let sb = LayerShape { spec: ConvSpec { out_channels: extra, ..s.spec }, ..s };
            let x = noise(s.cin * s.hi * s.wi, seed);
            let (wa, wb) = (noise(s.weight_len(), seed + 1), noise(sb.weight_len(), seed + 2));
            let (ba, bb) = (noise(s.cout(), seed + 3), noise(extra, seed + 4));
            let (want_a, want_b) = (reference::deconv(&s, &x, &wa, &ba), reference::deconv(&sb, &x, &wb, &bb));
            let pair = LayerShape { spec: ConvSpec { out_channels: s.cout() + extra, ..s.spec }, ..s };
            for form in 0..4 {
                let plan = deconv_form(&pair, form);
                let mut xp = vec![0.0; plan.padded_len()];
                plan.pad_in(&x, 0, &mut xp);
                let mut wt = vec![0.0; plan.packed_len()];
                plan.pack_weights_pair(&wa, &wb, &mut wt);
                let b: Vec<f32> = ba.iter().chain(&bb).copied().collect();
                let mut tmp = vec![f32::NAN; plan.tmp_len(2)];
                for par in [Par::Seq, Par::rayon(2)] {
                    let mut ya = vec![f32::NAN; want_a.len()];
                    let mut yb = vec![f32::NAN; want_b.len()];
                    plan.forward_pair(&xp, &wt, &b, false, &mut tmp, &mut ya, &mut yb, par);
                    close(&ya, &want_a, 1e-5)?;
                    close(&yb, &want_b, 1e-5)?;
                }
            }
        }

        /// Backward of both layer kinds against central differences of L = <r, y> (f64 reference forward).
        #[test]
        fn backward_matches_finite_differences((c, d) in shapes(), seed in 0u64..1000) {
            for (s, is_deconv) in [(c, false), (d, true)] {
                let x = noise(s.cin * s.hi * s.wi, seed);
                let w = noise(s.weight_len(), seed + 1);
                let b = noise(s.cout(), seed + 2);
                let r = noise(s.cout() * s.ho * s.wo, seed + 3);
                let fwd = |x: &[f32], w: &[f32], b: &[f32]| -> f64 {
                    let y = if is_deconv { reference::deconv(&s, x, w, b) } else { reference::conv(&s, x, w, b) };
                    y.iter().zip(&r).map(|(a, b)| *a as f64 * *b as f64).sum()
                };
                let mut dw = vec![0.0; w.len()];
                let mut db = vec![0.0; b.len()];
                let mut dx = vec![0.0; x.len()];
                if is_deconv {
                    let ga = ConvGeom::deconv_adjoint(&s);
                    let mut col = vec![0.0; ga.col_rows() * ga.col_cols()];
                    let mut srcs = [Source { x: &x, c0: 0, dx: Some(&mut dx) }];
                    deconv_backward(&ga, &w, &r, &mut srcs, &mut col, &mut dw, &mut db, Par::Seq);
                } else {
                    let g = ConvGeom::conv(&s);
                    let mut col = vec![0.0; g.col_rows() * g.col_cols()];
                    conv_backward(&g, &x, &[], &w, &r, &mut col, &mut dw, &mut db, Some(&mut dx), Par::Seq);
                }
                let h = 1e-2f32;
                let check = |v: &[f32], grad: &[f32], which: usize| -> Result<(), TestCaseError> {
                    for i in (0..v.len()).step_by(v.len().div_ceil(7)) {
                        let mut p = v.to_vec();
                        p[i] += h;
                        let args = |p: &[f32]| match which { 0 => fwd(p, &w, &b), 1 => fwd(&x, p, &b), _ => fwd(&x, &w, p) };
                        let up = args(&p);
                        p[i] -= 2.0 * h;
                        let fd = (up - args(&p)) / (2.0 * h as f64);
                        // The loss is linear in each argument, so central differences are exact up to rounding.
                        prop_assert!((fd - grad[i] as f64).abs() < 1e-3 * (1.0 + fd.abs()), "arg {} idx {}: fd {} vs {}", which, i, fd, grad[i]);
                    }
                    Ok(())
                };
                check(&x, &dx, 0)?;
                check(&w, &dw, 1)?;
                check(&b, &db, 2)?;
            }
        }
    }

    #[test]
    fn exp_is_accurate() {
        for i in -8700..=8800 {
            let x = i as f32 * 0.01;
            let (got, want) = (exp_f32(x) as f64, (x as f64).exp());
            assert!((got - want).abs() <= 3e-7 * want, "{x}: {got} vs {want}");
        }
        assert!(exp_f32(f32::NAN).is_nan());
        assert!(exp_f32(-1e30) >= 0.0 && exp_f32(-1e30) < 1e-37);
        assert!(exp_f32(f32::INFINITY).is_finite());
    }

    #[test]
    fn softmax_matches_definition_for_3_channels() {
        let logits = [1.0f32, 0.0, -2.0, 3.0, 0.5, 0.25];
        let mut p = [0.0; 6];
        softmax_channels(&logits, 3, &mut p);
        for i in 0..2 {
            let e: Vec<f64> = (0..3).map(|c| (logits[c * 2 + i] as f64).exp()).collect();
            let s: f64 = e.iter().sum();
            for c in 0..3 {
                assert!((p[c * 2 + i] as f64 - e[c] / s).abs() < 1e-6);
            }
        }
    }

    #[test]
    fn softmax_is_normalized_and_propagates_nan() {
        let logits = [1.0, -2.0, f32::NAN, 30.0, 0.5, 3.0, 0.0, -30.0];
        let mut p = [0.0; 8];
        softmax_channels(&logits, 2, &mut p);
        for i in [0, 1, 3] {
            assert!((p[i] + p[i + 4] - 1.0).abs() < 1e-6);
        }
        assert!((p[4] - 1.0 / (1.0 + (1.0f32 - 0.5).exp())).abs() < 1e-6);
        assert!(p[2].is_nan() && p[6].is_nan());
    }
}
