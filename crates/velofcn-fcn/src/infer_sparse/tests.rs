use super::*;
use crate::Error;
use crate::InferenceContext;
use crate::reference::noise;

/// A threshold that makes about half the cells candidates (the median vehicle probability).
fn median_fg(obj: &[f32]) -> f32 {
    let mut fg = obj[obj.len() / 2..].to_vec();
    fg.sort_by(f32::total_cmp);
    fg[fg.len() / 2]
}

/// Sparse and dense forwards of one model and input: the objectness is identical, the box map agrees at every
/// candidate cell (all 24 + 2 channels) and is NaN at every other cell.
fn sparse_equals_dense(config: FcnConfig, h: usize, w: usize, par: Par) {
    let n = h * w;
    let fcn = Fcn::init(config, 5).unwrap();
    let input = noise(2 * n, 9);
    let valid: Vec<f32> = noise(n, 4)
        .iter()
        .map(|&v| (v > -0.6) as u8 as f32)
        .collect();
    let mut dense = InferenceContext::new(fcn.config(), 1, h, w).unwrap();
    let want = dense.forward(&fcn, &input, Par::Seq).unwrap();
    let thr = median_fg(want.objectness);
    let mut sparse = SparseInferenceContext::new(fcn.config(), h, w).unwrap();
    let (lo, lb) = sparse.output_lens();
    assert_eq!((lo, lb), (want.objectness.len(), want.boxes.len()));
    let (mut obj, mut boxes) = (vec![0.0; lo], vec![0.0; lb]);
    // Twice: the second run must not see the first's cells.
    for thr in [thr * 0.5, thr] {
        let stats = sparse
            .forward_into(&fcn, &input, &valid, thr, &mut obj, &mut boxes, par)
            .unwrap();
        assert_eq!(obj, want.objectness);
        let (bg, fg) = obj.split_at(n);
        let is_cand = |k: usize| valid[k] != 0.0 && fg[k] > bg[k] && fg[k] > thr;
        let cands = (0..n).filter(|&k| is_cand(k)).count();
        assert_eq!(stats.candidates, cands);
        assert!(
            cands > n / 10 && cands < n,
            "{cands} of {n}: the test needs a mix"
        );
        let scale = want.boxes.iter().fold(0f32, |m, v| m.max(v.abs()));
        for (c, (got, exp)) in boxes
            .chunks_exact(n)
            .zip(want.boxes.chunks_exact(n))
            .enumerate()
        {
            for k in 0..n {
                if is_cand(k) {
                    assert!(
                        (got[k] - exp[k]).abs() <= 1e-5 * scale,
                        "channel {c} cell {k}: {} vs {}",
                        got[k],
                        exp[k]
                    );
                } else {
                    assert!(
                        got[k].is_nan(),
                        "channel {c} cell {k} is not a candidate but holds {}",
                        got[k]
                    );
                }
            }
        }
    }
}

#[test]
fn sparse_box_head_equals_dense_at_every_candidate() {
    // The default network (front/rear head, deconv5a+5b paired in the dense path) at the service's size.
    sparse_equals_dense(FcnConfig::default(), 64, 512, Par::Seq);
    sparse_equals_dense(FcnConfig::default(), 64, 512, Par::rayon(2));
    // Without the front/rear head, unpaired deconv5a/5b, a small map.
    let mut c = FcnConfig::default();
    c.deconv6b.out_channels = crate::BOX_CHANNELS;
    c.deconv5b.kernel = [2, 2];
    c.deconv5b.padding = [0, 0];
    sparse_equals_dense(c, 16, 64, Par::Seq);
}

#[test]
fn no_candidates_leaves_the_box_map_nan() {
    let fcn = Fcn::init(FcnConfig::default(), 5).unwrap();
    let (h, w) = (16, 64);
    let mut sparse = SparseInferenceContext::new(fcn.config(), h, w).unwrap();
    let (lo, lb) = sparse.output_lens();
    let (mut obj, mut boxes) = (vec![0.0; lo], vec![0.0; lb]);
    let stats = sparse
        .forward_into(
            &fcn,
            &noise(2 * h * w, 1),
            &vec![0.0; h * w],
            0.0,
            &mut obj,
            &mut boxes,
            Par::Seq,
        )
        .unwrap();
    assert_eq!(stats, SparseStats::default());
    assert!(boxes.iter().all(|v| v.is_nan()));
    assert!(obj.iter().all(|v| v.is_finite()));
}

#[test]
fn wrong_lengths_are_errors() {
    let fcn = Fcn::init(FcnConfig::default(), 5).unwrap();
    let (h, w) = (16, 64);
    let mut sparse = SparseInferenceContext::new(fcn.config(), h, w).unwrap();
    let (lo, lb) = sparse.output_lens();
    let (mut obj, mut boxes) = (vec![0.0; lo], vec![0.0; lb]);
    let input = noise(2 * h * w, 1);
    let err = sparse
        .forward_into(&fcn, &input, &[1.0; 3], 0.5, &mut obj, &mut boxes, Par::Seq)
        .unwrap_err();
    assert!(matches!(err, Error::Shape { what: "valid", .. }), "{err}");
    let err = sparse
        .forward_into(
            &fcn,
            &input[1..],
            &vec![1.0; h * w],
            0.5,
            &mut obj,
            &mut boxes,
            Par::Seq,
        )
        .unwrap_err();
    assert!(matches!(err, Error::Shape { what: "input", .. }), "{err}");
}
