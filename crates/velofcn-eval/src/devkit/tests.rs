//! Hand-computed cases for the devkit port. Each expected AP is worked out in the comments with the devkit's
//! rules: thresholds are the true positives' scores (one per recall sample reached), precision at sample i is
//! the best precision at samples i..40, AP11 averages samples 0, 4, ..., 40 and AP40 samples 1..=40.

use super::*;
use crate::report::evaluate;
use proptest::prelude::*;

/// A labelled object (also used by the all-points AP's tests).
pub(crate) fn obj(kind: Kind, bbox: [f64; 4], loc: [f64; 3], score: f64) -> Object {
    Object {
        kind,
        truncated: 0.0,
        occluded: 0,
        alpha: 0.3,
        bbox,
        dimensions: [1.5, 1.7, 4.0],
        location: loc,
        rotation_y: 0.2,
        score,
    }
}

/// A visible car.
pub(crate) fn car(bbox: [f64; 4], loc: [f64; 3]) -> Object {
    obj(Kind::Car, bbox, loc, 0.0)
}

/// A detection of `of` with `score`.
pub(crate) fn det(of: &Object, score: f64) -> Object {
    Object {
        kind: Kind::Car,
        score,
        truncated: -1.0,
        occluded: -1,
        ..*of
    }
}

fn ap(frames: &[(Vec<Object>, Vec<Object>)], m: Metric, d: Difficulty) -> (f64, f64) {
    average_precision(&eval_class(frames, m, d, 0.7, true).precision)
}

/// One frame with every rule in play.
/// Ground truth: cars A (70 px) and B (60 px); van V; car S of 30 px (Moderate and Hard, not Easy); a DontCare
/// area D (2D only, as in KITTI: dimensions -1, location -1000).
/// Detections (score): dSmall 0.99 (24.9 px: int height 24 < 25, ignored everywhere), dV 0.95 on the van,
/// dD 0.92 inside the DontCare area (no 3D overlap with anything), dA 0.9, dB 0.8, dS 0.7 on S.
fn scene(van_kind: Kind) -> Vec<(Vec<Object>, Vec<Object>)> {
    let a = car([100.0, 150.0, 200.0, 220.0], [-5.0, 1.6, 20.0]);
    let b = car([300.0, 150.0, 380.0, 210.0], [5.0, 1.6, 25.0]);
    let v = obj(
        van_kind,
        [500.0, 150.0, 600.0, 230.0],
        [0.0, 1.6, 30.0],
        0.0,
    );
    let s = car([700.0, 170.0, 740.0, 200.0], [8.0, 1.6, 45.0]);
    let mut d = obj(
        Kind::DontCare,
        [900.0, 150.0, 1100.0, 250.0],
        [-1000.0; 3],
        0.0,
    );
    d.dimensions = [-1.0; 3];
    d.rotation_y = -10.0;
    let small = det(
        &car([1150.0, 150.0, 1180.0, 174.9], [12.0, 1.6, 15.0]),
        0.99,
    );
    let dd = det(
        &car([950.0, 170.0, 1000.0, 220.0], [-10.0, 1.6, 35.0]),
        0.92,
    );
    let dets = vec![
        small,
        det(&v, 0.95),
        dd,
        det(&a, 0.9),
        det(&b, 0.8),
        det(&s, 0.7),
    ];
    vec![(vec![a, b, v, s, d], dets)]
}

#[test]
fn van_dontcare_and_height_rules_by_hand() {
    let f = scene(Kind::Van);
    // Easy image: 2 cars counted; thresholds {0.9, 0.8}. At 0.9: dA TP, dV on the van neither, dD swallowed by
    // DontCare, dSmall ignored: P = 1. At 0.8: dB TP: P = 1. Precision [1, 1, 0...]:
    // AP11 = 1/11, AP40 = 1/40.
    assert_eq!(ap(&f, Metric::Image, Difficulty::Easy), (9.090909, 2.5));
    // Easy BEV: DontCare has no ground-plane box, so dD is a false positive: P = 1/2 at 0.9, 2/3 at 0.8;
    // interpolated [2/3, 2/3]: AP11 = (2/3)/11, AP40 = (2/3)/40. dS lies on S (ignored in Easy): no FP.
    assert_eq!(ap(&f, Metric::Bev, Difficulty::Easy), (6.060606, 1.666667));
    assert_eq!(
        ap(&f, Metric::Box3d, Difficulty::Easy),
        (6.060606, 1.666667)
    );
    // Moderate image: S counts too; thresholds {0.9, 0.8, 0.7}, all P = 1: AP11 = 1/11, AP40 = 2/40.
    assert_eq!(ap(&f, Metric::Image, Difficulty::Moderate), (9.090909, 5.0));
    // Moderate BEV: P = 1/2, 2/3, 3/4, interpolated [3/4, 3/4, 3/4]: AP11 = 0.75/11, AP40 = 1.5/40.
    assert_eq!(ap(&f, Metric::Bev, Difficulty::Moderate), (6.818182, 3.75));
    assert_eq!(ap(&f, Metric::Bev, Difficulty::Hard), (6.818182, 3.75));
    let c = eval_class(&f, Metric::Bev, Difficulty::Moderate, 0.7, true);
    assert_eq!((c.n_gt, c.n_det, c.tp, c.fp, c.fn_), (3, 5, 3, 1, 0));
    assert_eq!(c.thresholds, vec![0.9, 0.8, 0.7]);
    // The same van labelled Truck is just another class: dV becomes a false positive. Easy image:
    // P = 1/2 at 0.9, 2/3 at 0.8: AP11 = (2/3)/11.
    let t = scene(Kind::Other);
    assert_eq!(
        ap(&t, Metric::Image, Difficulty::Easy),
        (6.060606, 1.666667)
    );
}

#[test]
fn detection_height_is_truncated_to_whole_pixels() {
    // A lone false positive 39.9 px tall is ignored in Easy (39 < 40) but counted in Moderate (39 >= 25).
    let g = car([0.0, 0.0, 100.0, 60.0], [0.0, 1.6, 10.0]);
    let fp = det(&car([500.0, 100.0, 540.0, 139.9], [20.0, 1.6, 40.0]), 0.95);
    let f = vec![(vec![g], vec![fp, det(&g, 0.5)])];
    // Easy: threshold {0.5}, P = 1. Moderate: P = 1/2.
    assert_eq!(ap(&f, Metric::Image, Difficulty::Easy), (9.090909, 0.0));
    assert_eq!(ap(&f, Metric::Image, Difficulty::Moderate), (4.545455, 0.0));
    // Ground truth is not truncated and needs more than the minimum: 40.01 px is Easy, exactly 40 px is not
    // (the devkit's `height <= MIN_HEIGHT`).
    let easy_gt = |bottom: f64| {
        let mut tall = g;
        tall.bbox[3] = bottom;
        let frames = [(vec![tall], vec![])];
        eval_class(&frames, Metric::Image, Difficulty::Easy, 0.7, true).n_gt
    };
    assert_eq!(easy_gt(40.01), 1);
    assert_eq!(easy_gt(40.0), 0);
}

#[test]
fn occlusion_and_truncation_decide_the_difficulty() {
    let mut g = car([0.0, 0.0, 100.0, 60.0], [0.0, 1.6, 10.0]);
    let count = |g: Object| {
        Difficulty::ALL.map(|d| eval_class(&[(vec![g], vec![])], Metric::Image, d, 0.7, true).n_gt)
    };
    assert_eq!(count(g), [1, 1, 1]);
    g.occluded = 1;
    assert_eq!(count(g), [0, 1, 1]);
    g.occluded = 2;
    assert_eq!(count(g), [0, 0, 1]);
    g.occluded = 0;
    g.truncated = 0.3;
    assert_eq!(count(g), [0, 1, 1]);
    g.truncated = 0.31;
    assert_eq!(count(g), [0, 0, 1]);
}

#[test]
fn aos_weights_true_positives_by_orientation() {
    let g = car([0.0, 0.0, 100.0, 60.0], [0.0, 1.6, 10.0]);
    let mut d = det(&g, 0.9);
    d.alpha = g.alpha + std::f64::consts::FRAC_PI_2; // similarity (1 + cos 90deg) / 2 = 1/2
    let c = eval_class(
        &[(vec![g], vec![d])],
        Metric::Image,
        Difficulty::Easy,
        0.7,
        true,
    );
    assert_eq!(c.aos.unwrap()[0], 0.5);
    assert_eq!(c.precision[0], 1.0);
    let r = evaluate(&[(vec![g], vec![d])]);
    assert!(r.aos_computed);
    d.alpha = -10.0;
    let r = evaluate(&[(vec![g], vec![d])]);
    assert!(!r.aos_computed);
    assert_eq!(r.results[0].difficulties[0].aos11, None);
}

fn many_cars(n: usize) -> Vec<(Vec<Object>, Vec<Object>)> {
    (0..n)
        .map(|k| {
            let g = car([100.0, 150.0, 200.0, 230.0], [1.0, 1.6, 15.0]);
            (vec![g], vec![det(&g, 0.5 + k as f64 / (2.0 * n as f64))])
        })
        .collect()
}

#[test]
fn perfect_detections_give_100_once_there_are_41_cars() {
    let f = many_cars(50);
    let r = evaluate(&f);
    for m in &r.results {
        for d in &m.difficulties {
            assert_eq!(
                (d.ap11, d.ap40, d.aos11, d.aos40),
                (100.0, 100.0, Some(100.0), Some(100.0))
            );
            assert_eq!((d.gt_count, d.detection_count, d.max_recall), (50, 50, 1.0));
        }
    }
}

#[test]
fn small_sets_cap_the_ap_by_the_ground_truth_count() {
    // n perfect detections give n thresholds: precision 1 at samples 0..n-1. The devkit sums in `float`, so
    // 12/40 prints as 30.000002 and 10/11 as 90.909096.
    for (n, ap11, ap40) in [
        (1, 9.090909, 0.0),
        (4, 9.090909, 7.5),
        (13, 36.363636, 30.000002),
        (40, 90.909096, 97.5),
    ] {
        let f = many_cars(n);
        assert_eq!(
            ap(&f, Metric::Bev, Difficulty::Moderate),
            (ap11, ap40),
            "n = {n}"
        );
    }
}

#[test]
fn no_detections_give_zero() {
    let r = evaluate(
        &many_cars(5)
            .into_iter()
            .map(|(g, _)| (g, vec![]))
            .collect::<Vec<_>>(),
    );
    for m in &r.results {
        for d in &m.difficulties {
            assert_eq!(
                (d.ap11, d.ap40, d.tp, d.fn_, d.gt_count),
                (0.0, 0.0, 0, 5, 5)
            );
        }
    }
}

#[test]
fn thresholds_sample_recall_in_41_steps() {
    // 100 ground truth, 100 true positives: one threshold per 2.5 % of recall, 41 in all.
    let mut v: Vec<f64> = (0..100).map(|k| f64::from(k) / 100.0).collect();
    let t = get_thresholds(&mut v, 100.0);
    assert_eq!(t.len(), 41);
    assert_eq!(t[0], 0.99);
    assert_eq!(*t.last().unwrap(), 0.0);
    // Half the ground truth found: 21 thresholds (recall 0 .. 0.5).
    let mut v: Vec<f64> = (0..50).map(|k| f64::from(k) / 50.0).collect();
    assert_eq!(get_thresholds(&mut v, 100.0).len(), 21);
}

fn arb_frame() -> impl Strategy<Value = (Vec<Object>, Vec<Object>)> {
    let gt = prop::collection::vec(
        (
            0.0..1000.0f64,
            20.0..100.0f64,
            0..3i32,
            -20.0..20.0f64,
            5.0..60.0f64,
            0..6u8,
        ),
        0..6,
    );
    let det = prop::collection::vec(
        (
            0.0..1000.0f64,
            10.0..100.0f64,
            -20.0..20.0f64,
            5.0..60.0f64,
            0.0..1.0f64,
            0..4u8,
        ),
        0..8,
    );
    (gt, det).prop_map(|(gt, det)| {
        let kinds = [
            Kind::Car,
            Kind::Car,
            Kind::Car,
            Kind::Van,
            Kind::DontCare,
            Kind::Other,
        ];
        let g = gt
            .into_iter()
            .map(|(u, h, occ, x, z, k)| Object {
                occluded: occ,
                ..obj(
                    kinds[k as usize],
                    [u, 100.0, u + 1.5 * h, 100.0 + h],
                    [x, 1.6, z],
                    0.0,
                )
            })
            .collect();
        let d = det
            .into_iter()
            .map(|(u, h, x, z, s, k)| {
                let kind = if k == 0 { Kind::Van } else { Kind::Car };
                obj(kind, [u, 100.0, u + 1.5 * h, 100.0 + h], [x, 1.6, z], s)
            })
            .collect();
        (g, d)
    })
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(64))]
    #[test]
    fn shuffling_detections_does_not_change_the_report(
        frames in prop::collection::vec(arb_frame(), 1..6),
        seed in any::<u64>(),
    ) {
        // A fixed pseudo-random permutation of each frame's detections (xorshift keys).
        let mut state = seed | 1;
        let shuffled: Vec<_> = frames
            .iter()
            .map(|(g, d)| {
                let mut keyed: Vec<(u64, Object)> = d
                    .iter()
                    .map(|o| {
                        state ^= state << 13;
                        state ^= state >> 7;
                        state ^= state << 17;
                        (state, *o)
                    })
                    .collect();
                keyed.sort_by_key(|k| k.0);
                (g.clone(), keyed.into_iter().map(|k| k.1).collect())
            })
            .collect();
        let a = serde_json::to_string(&evaluate(&frames)).unwrap();
        let b = serde_json::to_string(&evaluate(&shuffled)).unwrap();
        prop_assert_eq!(a, b);
    }
}
