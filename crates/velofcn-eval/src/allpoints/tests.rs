//! Hand-computed cases for the all-points AP. In the comments, a curve point is (true positives, precision) after
//! a score group, and `p(i/40)` the envelope the AP averages over `i = 1..=40`.

use super::*;
use crate::devkit::eval_class;
use crate::devkit::tests::{car, det, obj as devkit_obj};
use crate::{Kind, average_precision};

/// A labelled object occluded at level `occluded`.
fn obj(kind: Kind, bbox: [f64; 4], loc: [f64; 3], occluded: i32) -> Object {
    Object {
        occluded,
        ..devkit_obj(kind, bbox, loc, 0.0)
    }
}

/// Car `k` of a set: its own image column and place on the ground.
fn car_k(k: usize) -> Object {
    let x = (k % 10) as f64 * 110.0;
    car(
        [x, 150.0, x + 100.0, 220.0],
        [
            (k % 10) as f64 * 3.0 - 15.0,
            1.6,
            10.0 + (k / 10) as f64 * 6.0,
        ],
    )
}

/// `n` frames with one car each, found perfectly, scores falling with the frame.
fn perfect(n: usize) -> Vec<(Vec<Object>, Vec<Object>)> {
    (0..n)
        .map(|k| {
            let c = car_k(k);
            (vec![c], vec![det(&c, 1.0 - k as f64 / 1000.0)])
        })
        .collect()
}

fn devkit_ap40(frames: &[(Vec<Object>, Vec<Object>)], m: Metric, d: Difficulty) -> f64 {
    average_precision(&eval_class(frames, m, d, 0.7, false).precision).1
}

#[test]
fn three_perfect_cars_show_the_devkit_cap() {
    // The devkit reaches recall samples 0, 1, 2 only: AP_R40 = 2/40, AP11 = 1/11. All points: p = 1 at every r.
    let frames = perfect(3);
    let curve = eval_class(&frames, Metric::Bev, Difficulty::Moderate, 0.7, false);
    assert_eq!(average_precision(&curve.precision), (9.090909, 5.0));
    let a = all_points(&frames, Metric::Bev, Difficulty::Moderate, 0.7);
    assert_eq!(
        (a.ap, a.max_recall, a.tp, a.fp, a.ignored),
        (100.0, 1.0, 3, 0, 0)
    );
    assert_eq!(a.precision, vec![1.0; N_SAMPLE_PTS]);
}

#[test]
fn perfect_detections_give_100_where_the_devkit_gives_n_minus_1_fortieths() {
    for n in 1..=40 {
        let frames = perfect(n);
        for m in Metric::ALL {
            let a = all_points(&frames, m, Difficulty::Moderate, 0.7);
            assert_eq!(a.ap, 100.0, "{n} cars, {m:?}");
            let dk = devkit_ap40(&frames, m, Difficulty::Moderate);
            assert!(
                (dk - (n - 1) as f64 / 40.0 * 100.0).abs() < 1e-4,
                "{n}: {dk}"
            );
        }
    }
}

#[test]
fn false_positives_and_a_miss_by_hand() {
    // 4 cars in 2 frames; by score: hit 0.9, false 0.8, hit 0.7, false 0.6; the 4th car is missed.
    // Points (1, 1), (1, 1/2), (2, 2/3), (2, 1/2); p = 1 for r <= 1/4 (i <= 10), 2/3 for r <= 1/2 (i <= 20), 0
    // beyond: AP = (10 + 10 * 2/3) / 40 = 41.667, equal to the area (N = 4 divides 40).
    let (a, b, c, d) = (car_k(0), car_k(1), car_k(2), car_k(3));
    let far = car([1000.0, 150.0, 1100.0, 220.0], [20.0, 1.6, 60.0]);
    let frames = vec![
        (vec![a, b], vec![det(&a, 0.9), det(&far, 0.8)]),
        (vec![c, d], vec![det(&c, 0.7), det(&far, 0.6)]),
    ];
    for m in Metric::ALL {
        let r = all_points(&frames, m, Difficulty::Moderate, 0.7);
        assert!((r.ap - 250.0 / 6.0).abs() < 1e-9, "{m:?}: {}", r.ap);
        assert_eq!((r.tp, r.fp, r.max_recall, r.fp_per_frame), (2, 2, 0.5, 1.0));
        assert_eq!(
            (r.precision[10], r.precision[11], r.precision[21]),
            (1.0, 2.0 / 3.0, 0.0)
        );
    }
}

#[test]
fn thirds_lie_within_a_fortieth_of_the_area() {
    // 3 cars; hit 0.9, false 0.8, hit 0.7: points (1, 1), (1, 1/2), (2, 2/3). 1/3 >= i/40 for i <= 13 and
    // 2/3 for i <= 26: AP = (13 + 13 * 2/3) / 40 = 54.167. The area is 1/3 + 1/3 * 2/3 = 55.556, inside
    // [AP, AP + (p(0) - p(1)) / 40 = AP + 2.5].
    let mut o = vec![(0.7, true), (0.9, true), (0.8, false)];
    let (ap, env) = interpolated_precision(&mut o, 3);
    assert!((ap - (13.0 + 26.0 / 3.0) / 40.0 * 100.0).abs() < 1e-9);
    let area = 100.0 * 5.0 / 9.0;
    assert!(ap <= area && area <= ap + 2.5);
    assert_eq!(
        (env[0], env[13], env[14], env[26], env[27]),
        (1.0, 1.0, 2.0 / 3.0, 2.0 / 3.0, 0.0)
    );
}

#[test]
fn equal_scores_are_one_point_whatever_their_order() {
    // One car, a hit and a false positive at the same score: one point (1, 1/2), AP 50 (not 100).
    for mut o in [
        vec![(0.5, true), (0.5, false)],
        vec![(0.5, false), (0.5, true)],
    ] {
        assert_eq!(interpolated_precision(&mut o, 1).0, 50.0);
    }
    // Nothing detected, or no ground truth: 0.
    assert_eq!(interpolated_precision(&mut [], 5).0, 0.0);
    assert_eq!(interpolated_precision(&mut [(0.3, false)], 0).0, 0.0);
}

#[test]
fn the_higher_score_takes_the_car_and_a_duplicate_is_false() {
    // Exact box 0.6 and a box 0.3 m off 0.9 (BEV IoU about 0.8): the 0.9 box takes the car, the exact one is a
    // duplicate. Points (1, 1), (1, 1/2): AP 100, 1 false positive.
    let a = car_k(0);
    let mut off = det(&a, 0.9);
    off.location[0] += 0.3;
    let frames = vec![(vec![a], vec![det(&a, 0.6), off])];
    let r = all_points(&frames, Metric::Bev, Difficulty::Moderate, 0.7);
    assert_eq!((r.ap, r.tp, r.fp), (100.0, 1, 1));
}

#[test]
fn the_best_overlap_is_taken_and_a_counted_car_before_an_ignored_one() {
    // Image boxes of two cars overlap (IoU 0.82). Box X (0.9) overlaps A by 0.923 and B by 0.887 and takes A;
    // box Y (0.8) is B's own: two hits.
    let a = car([100.0, 100.0, 200.0, 200.0], [0.0, 1.6, 20.0]);
    let b = car([110.0, 100.0, 210.0, 200.0], [0.0, 1.6, 25.0]);
    let x = det(&car([104.0, 100.0, 204.0, 200.0], [0.0, 1.6, 20.0]), 0.9);
    let frames = vec![(vec![a, b], vec![x, det(&b, 0.8)])];
    let r = all_points(&frames, Metric::Image, Difficulty::Moderate, 0.7);
    assert_eq!((r.tp, r.fp, r.ap), (2, 0, 100.0));
    // B fully occluded (ignored at every level): a box on B (IoU 1) that also overlaps A by 0.923 counts for A.
    let hidden = obj(Kind::Car, b.bbox, b.location, 3);
    let frames = vec![(vec![a, hidden], vec![det(&hidden, 0.9)])];
    let r = all_points(&frames, Metric::Image, Difficulty::Moderate, 0.7);
    assert_eq!((r.tp, r.fp, r.ignored), (1, 0, 0));
}

#[test]
fn the_devkit_ignore_rules_stay() {
    // Car A (counted); van V; car S occluded 2 (Hard only); a DontCare area D (image only, as in KITTI).
    // Detections: 0.99 below the minimum height (24.9 px), 0.95 on V, 0.92 inside D, 0.9 on A, 0.7 on S,
    // 0.5 on nothing.
    let a = car([100.0, 150.0, 200.0, 220.0], [-5.0, 1.6, 20.0]);
    let v = obj(Kind::Van, [500.0, 150.0, 600.0, 230.0], [0.0, 1.6, 30.0], 0);
    let s = obj(Kind::Car, [700.0, 170.0, 740.0, 200.0], [8.0, 1.6, 45.0], 2);
    let mut d = obj(
        Kind::DontCare,
        [900.0, 150.0, 1100.0, 250.0],
        [-1000.0; 3],
        0,
    );
    d.dimensions = [-1.0; 3];
    let small = car([1150.0, 150.0, 1180.0, 174.9], [12.0, 1.6, 15.0]);
    let in_d = car([950.0, 170.0, 1000.0, 220.0], [-10.0, 1.6, 35.0]);
    let far = car([1200.0, 150.0, 1240.0, 200.0], [20.0, 1.6, 60.0]);
    let dets = vec![
        det(&small, 0.99),
        det(&v, 0.95),
        det(&in_d, 0.92),
        det(&a, 0.9),
        det(&s, 0.7),
        det(&far, 0.5),
    ];
    let frames = vec![(vec![a, v, s, d], dets)];
    // Image, Moderate: A hit, `far` false; small, V, D and S neither. Points (1, 1), (1, 1/2): AP 100.
    let r = all_points(&frames, Metric::Image, Difficulty::Moderate, 0.7);
    assert_eq!(
        (r.ap, r.tp, r.fp, r.ignored, r.max_recall),
        (100.0, 1, 1, 4, 1.0)
    );
    // BEV, Moderate: DontCare lines have no ground footprint, so the box in D is false and comes first:
    // points (0, 0), (1, 1/2), (1, 1/3); p = 1/2 everywhere: AP 50.
    let r = all_points(&frames, Metric::Bev, Difficulty::Moderate, 0.7);
    assert_eq!(
        (r.ap, r.tp, r.fp, r.ignored, r.fp_per_frame),
        (50.0, 1, 2, 3, 2.0)
    );
    // BEV, Hard: S counts. Points (0, 0), (1, 1/2), (2, 2/3), (2, 1/2); p = 2/3 everywhere: AP 66.667.
    let r = all_points(&frames, Metric::Bev, Difficulty::Hard, 0.7);
    assert!((r.ap - 200.0 / 3.0).abs() < 1e-9);
    assert_eq!((r.tp, r.fp, r.ignored), (2, 2, 2));
    // Easy: A alone (70 px > 40); S and the 25-40 px boxes are out. Small stays ignored (below 40 px too).
    let r = all_points(&frames, Metric::Bev, Difficulty::Easy, 0.7);
    assert_eq!((r.tp, r.max_recall), (1, 1.0));
}

#[test]
fn on_a_large_set_it_agrees_with_the_devkit() {
    // 80 cars, one a frame, all found; a false positive in every 5th frame, scored between the hits. The
    // devkit's thresholds no longer bind, so the two AP_R40 agree (83.89 and 83.86).
    let mut frames = perfect(80);
    for (k, f) in frames.iter_mut().enumerate().filter(|(k, _)| k % 5 == 0) {
        let mut fp = det(&car_k(k), 1.0 - (k as f64 + 0.5) / 1000.0);
        fp.location[2] += 30.0;
        f.1.push(fp);
    }
    let a = all_points(&frames, Metric::Bev, Difficulty::Moderate, 0.7);
    let dk = devkit_ap40(&frames, Metric::Bev, Difficulty::Moderate);
    assert_eq!((a.tp, a.fp), (80, 16));
    assert!((a.ap - dk).abs() < 0.1, "all points {} devkit {dk}", a.ap);
}
