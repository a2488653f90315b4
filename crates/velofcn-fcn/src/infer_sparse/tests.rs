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
/// candidate cell (all 24 + 2 channels) and is NaN at every other cell. With `int8`, both run the int8 trunk
/// with one calibration (the sparse head's deconv5b in int8 at its cells, the dense one's everywhere).
fn sparse_equals_dense(config: FcnConfig, h: usize, w: usize, par: Par, int8: bool) {
    let n = h * w;
    let fcn = Fcn::init(config, 5).unwrap();
    let input = noise(2 * n, 9);
    let valid: Vec<f32> = noise(n, 4)
        .iter()
        .map(|&v| (v > -0.6) as u8 as f32)
        .collect();
    let mut dense = InferenceContext::new(fcn.config(), 1, h, w).unwrap();
    let mut sparse = SparseInferenceContext::new(fcn.config(), h, w).unwrap();
    if int8 {
        let cal = sparse.calibrate_int8(&fcn, &[&input], Par::Seq).unwrap();
        dense.set_int8(Some(cal)).unwrap();
        sparse.set_int8(Some(cal)).unwrap();
    }
    let want = dense.forward(&fcn, &input, Par::Seq).unwrap();
    let thr = median_fg(want.objectness);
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
    for int8 in [false, true] {
        sparse_equals_dense(FcnConfig::default(), 64, 512, Par::Seq, int8);
        sparse_equals_dense(FcnConfig::default(), 64, 512, Par::rayon(2), int8);
    }
    // Without the front/rear head, unpaired deconv5a/5b, a small map.
    let mut c = FcnConfig::default();
    c.deconv6b.out_channels = crate::BOX_CHANNELS;
    c.deconv5b.kernel = [2, 2];
    c.deconv5b.padding = [0, 0];
    sparse_equals_dense(c, 16, 64, Par::Seq, false);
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

/// The int8 trunk on the default network (64 x 512) against the f32 one, calibrated on the input: the vehicle
/// probabilities within 0.05 of f32's, at least 95% of the f32 candidates kept, and the box map within 5% of its
/// largest value at the cells both compute. Back to f32 (`set_int8(None)`), the output is f32's again, bit for
/// bit. At 1 and 2 workers.
#[test]
fn int8_trunk_is_close_to_f32_and_switches_back() {
    let (h, w) = (64, 512);
    let n = h * w;
    let fcn = Fcn::init(FcnConfig::default(), 5).unwrap();
    let input: Vec<f32> = noise(2 * n, 9);
    let valid = vec![1.0; n];
    let mut ctx = SparseInferenceContext::new(fcn.config(), h, w).unwrap();
    let (lo, lb) = ctx.output_lens();
    let run = |ctx: &mut SparseInferenceContext, thr: f32, par: Par| {
        let (mut obj, mut boxes) = (vec![0.0; lo], vec![0.0; lb]);
        ctx.forward_into(&fcn, &input, &valid, thr, &mut obj, &mut boxes, par)
            .unwrap();
        (obj, boxes)
    };
    let (obj0, _) = run(&mut ctx, 1.0, Par::Seq);
    let thr = median_fg(&obj0);
    let (want_obj, want_boxes) = run(&mut ctx, thr, Par::Seq);
    let cal = ctx.calibrate_int8(&fcn, &[&input], Par::Seq).unwrap();
    assert!(cal.act_max.iter().all(|m| *m > 0.0), "{cal:?}");
    assert_eq!(ctx.int8(), None, "calibrating does not switch the trunk");
    ctx.set_int8(Some(cal)).unwrap();
    let scale = want_boxes
        .iter()
        .filter(|v| !v.is_nan())
        .fold(0f32, |m, v| m.max(v.abs()));
    for par in [Par::Seq, Par::rayon(2)] {
        let (obj, boxes) = run(&mut ctx, thr, par);
        let worst = obj
            .iter()
            .zip(&want_obj)
            .fold(0f32, |m, (a, b)| m.max((a - b).abs()));
        assert!(worst <= 0.05, "objectness off by {worst}");
        let cand = |b: &[f32], k: usize| !b[k].is_nan();
        let (want_n, both) = (0..n).fold((0, 0), |(a, b), k| {
            let f = cand(&want_boxes, k);
            (a + f as usize, b + (f && cand(&boxes, k)) as usize)
        });
        assert!(
            both * 100 >= want_n * 95,
            "{both} of {want_n} candidates kept"
        );
        for (got, exp) in boxes
            .chunks_exact(n)
            .zip(want_boxes.chunks_exact(n))
            .take(BOX_CHANNELS)
        {
            for k in (0..n).filter(|&k| cand(&want_boxes, k) && cand(&boxes, k)) {
                assert!(
                    (got[k] - exp[k]).abs() <= 0.05 * scale,
                    "cell {k}: {} vs {}",
                    got[k],
                    exp[k]
                );
            }
        }
    }
    ctx.set_int8(None).unwrap();
    let (obj, boxes) = run(&mut ctx, thr, Par::Seq);
    assert_eq!(obj, want_obj);
    let bits = |v: &[f32]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
    assert_eq!(bits(&boxes), bits(&want_boxes));
}

#[test]
fn bad_int8_settings_are_errors() {
    let fcn = Fcn::init(FcnConfig::default(), 5).unwrap();
    let mut ctx = SparseInferenceContext::new(fcn.config(), 64, 512).unwrap();
    assert!(matches!(
        ctx.calibrate_int8(&fcn, &[], Par::Seq),
        Err(Error::Config(_))
    ));
    let short = vec![0.0; 10];
    assert!(ctx.calibrate_int8(&fcn, &[&short], Par::Seq).is_err());
    for bad in [0.0, -1.0, f32::NAN, f32::INFINITY] {
        let cal = Int8Calibration {
            act_max: [1.0, bad, 1.0, 1.0, 1.0],
        };
        assert!(
            matches!(ctx.set_int8(Some(cal)), Err(Error::Config(_))),
            "{bad}"
        );
    }
    assert_eq!(ctx.int8(), None);
    let mut batch2 = crate::InferenceContext::new(fcn.config(), 2, 8, 16).unwrap();
    let cal = Int8Calibration { act_max: [1.0; 5] };
    assert!(matches!(batch2.set_int8(Some(cal)), Err(Error::Config(_))));
    assert!(batch2.set_int8(None).is_ok());
}
