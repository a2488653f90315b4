//! Tests of the ranking: the score, the size prior and the overlap handling.

use super::*;

#[test]
fn the_default_is_the_count() {
    let r = RankConfig::default();
    assert!(r.is_paper() && !r.needs_purity());
    assert_eq!(r.score(37, 5, 0.2), 37.0);
}

/// The shipped exponents, with any overlap dropped.
fn purity_ranking() -> RankConfig {
    RankConfig {
        count_exp: 0.5,
        support_exp: 0.5,
        purity_exp: 3.0,
        max_bev_iou: 0.0,
        ..Default::default()
    }
}

#[test]
fn the_score_is_the_product_of_powers() {
    let r = purity_ranking();
    let want = (16.0f64 * 4.0).sqrt() * 0.5f64.powi(3);
    assert!((f64::from(r.score(16, 4, 0.5)) - want).abs() < 1e-6);
    // A pure box outranks a busier one on clutter.
    assert!(r.score(20, 20, 0.9) > r.score(40, 40, 0.4));
}

#[test]
fn the_size_prior_is_a_gaussian_in_length_and_width() {
    let r = RankConfig {
        length_mean: 3.8,
        length_sd: 0.5,
        width_mean: 1.6,
        width_sd: 0.2,
        ..Default::default()
    };
    assert_eq!(r.size_factor(3.8, 1.6), 1.0);
    // One sd too long and two too wide: exp(-(1 + 4) / 2).
    let want = (-2.5f64).exp();
    assert!((f64::from(r.size_factor(4.3, 2.0)) - want).abs() < 1e-6);
    assert_eq!(r.size_factor(3.3, 1.6), r.size_factor(4.3, 1.6));
    // Off by default, and per dimension.
    assert_eq!(RankConfig::default().size_factor(9.0, 0.5), 1.0);
    let length_only = RankConfig { width_sd: 0.0, ..r };
    assert_eq!(length_only.size_factor(3.8, 0.4), 1.0);
}

/// Two boxes with the same count, support and points: the one with a car's length ranks first, and its score
/// is the product of powers times the prior.
#[test]
fn the_size_prior_ranks_the_car_sized_box_first() {
    // No purity in these scores: the fitter's points are not read.
    let fitter = PointFitter::default();
    let cfg = RankConfig {
        length_mean: 3.8,
        length_sd: 0.5,
        ..Default::default()
    };
    let fit = PointFitConfig::default();
    let (mut scratch, mut order) = (Vec::new(), Vec::new());
    let mut long = det(10.0, 40, 40);
    long.bbox.length = 5.8;
    let mut dets = vec![long, det(20.0, 40, 40)];
    rank(&cfg, &fit, &fitter, &mut dets, &mut scratch, &mut order);
    let got: Vec<(f64, f32)> = dets.iter().map(|d| (d.bbox.center.x, d.score)).collect();
    let low = 40.0 * (-0.5f64 * 4.0 * 4.0).exp() as f32;
    assert_eq!(got[0].0, 20.0);
    assert!((got[0].1 - 40.0 * (-0.5f64 * 0.4 * 0.4).exp() as f32).abs() < 1e-4);
    assert_eq!(got[1].0, 10.0);
    assert!((got[1].1 - low).abs() < 1e-4);
    // Without the prior the two tie and keep their order.
    let mut dets = vec![long, det(20.0, 40, 40)];
    rank(
        &RankConfig::default(),
        &fit,
        &fitter,
        &mut dets,
        &mut scratch,
        &mut order,
    );
    assert_eq!(dets[0].bbox.center.x, 10.0);
}

fn det(x: f64, count: u32, support: u32) -> Detection {
    Detection {
        bbox: velofcn_geom::Box3::new(nalgebra::Vector3::new(x, 0.0, -0.9), 4.0, 1.8, 1.5, 0.0),
        score: count as f32,
        count,
        objectness: 0.9,
        num_points: support,
        heading_confidence: 0.5,
        confidence: 0.5,
        class: crate::DetectionClass::Vehicle,
    }
}

/// A car at x = 10 m full of vehicle points, a box on clutter at x = 20 m with a higher count whose points are
/// mostly background, and a duplicate of the car shifted 1 m: ranked by purity the car comes first, the
/// clutter last, and the duplicate is dropped.
#[test]
fn purity_ranks_the_car_above_clutter_and_drops_the_overlap() {
    let mut fitter = PointFitter::default();
    for i in 0..100 {
        let (dx, dy) = ((i % 10) as f64 * 0.35 - 1.6, (i / 10) as f64 * 0.16 - 0.75);
        fitter.push(nalgebra::Vector3::new(10.0 + dx, dy, -0.6), false, 0.95);
        fitter.push(
            nalgebra::Vector3::new(20.0 + dx, dy, -0.6),
            false,
            if i < 20 { 0.9 } else { 0.1 },
        );
    }
    fitter.index();
    let cfg = purity_ranking();
    let fit = PointFitConfig::default();
    let (mut scratch, mut order) = (Vec::new(), Vec::new());
    let mut dets = vec![det(20.0, 60, 20), det(11.0, 35, 30), det(10.0, 40, 90)];
    let dropped = rank(&cfg, &fit, &fitter, &mut dets, &mut scratch, &mut order);
    assert_eq!(dropped, 1);
    let xs: Vec<f64> = dets.iter().map(|d| d.bbox.center.x).collect();
    assert_eq!(xs, [10.0, 20.0]);
    assert!(dets[0].score > dets[1].score);
    assert_eq!((dets[0].count, dets[1].count), (40, 60));
    // Keeping all: three boxes, the duplicate between the car and the clutter.
    let keep = RankConfig {
        max_bev_iou: 1.0,
        ..cfg
    };
    let mut dets = vec![det(20.0, 60, 20), det(11.0, 35, 30), det(10.0, 40, 90)];
    assert_eq!(
        rank(&keep, &fit, &fitter, &mut dets, &mut scratch, &mut order),
        0
    );
    let xs: Vec<f64> = dets.iter().map(|d| d.bbox.center.x).collect();
    assert_eq!(xs, [10.0, 11.0, 20.0]);
}

/// Soft suppression: with `overlap_factor` 0.3 the duplicate of the car stays, its score 0.3 of its own, and
/// goes below the clutter it outscored; the scores of the others, and the order among equal ones, stay.
#[test]
fn an_overlap_lowers_the_score_with_a_factor() {
    // No purity in these scores: the fitter's points are not read.
    let fitter = PointFitter::default();
    let hard = RankConfig {
        max_bev_iou: 0.0,
        ..Default::default()
    };
    let soft = RankConfig {
        overlap_factor: 0.3,
        ..hard
    };
    let fit = PointFitConfig::default();
    let (mut scratch, mut order) = (Vec::new(), Vec::new());
    let cars = || {
        vec![
            det(10.0, 40, 90),
            det(11.0, 35, 30),
            det(20.0, 20, 20),
            det(30.0, 20, 5),
        ]
    };
    let mut dets = cars();
    assert_eq!(
        rank(&hard, &fit, &fitter, &mut dets, &mut scratch, &mut order),
        1
    );
    let xs: Vec<f64> = dets.iter().map(|d| d.bbox.center.x).collect();
    assert_eq!(xs, [10.0, 20.0, 30.0]);
    let mut dets = cars();
    assert_eq!(
        rank(&soft, &fit, &fitter, &mut dets, &mut scratch, &mut order),
        1
    );
    let got: Vec<(f64, f32)> = dets.iter().map(|d| (d.bbox.center.x, d.score)).collect();
    assert_eq!(
        got,
        [(10.0, 40.0), (20.0, 20.0), (30.0, 20.0), (11.0, 35.0 * 0.3)]
    );
    let bad = RankConfig {
        overlap_factor: 1.5,
        ..hard
    };
    assert!(
        bad.validate()
            .unwrap_err()
            .to_string()
            .contains("rank.overlap_factor")
    );
}

#[test]
fn out_of_range_settings_are_named() {
    let cases = [
        (
            RankConfig {
                purity_exp: -1.0,
                ..Default::default()
            },
            "rank.purity_exp",
        ),
        (
            RankConfig {
                max_bev_iou: 1.5,
                ..Default::default()
            },
            "rank.max_bev_iou",
        ),
        (
            RankConfig {
                width_sd: f64::NAN,
                ..Default::default()
            },
            "rank.width_sd",
        ),
    ];
    for (bad, field) in cases {
        assert!(bad.validate().unwrap_err().to_string().contains(field));
    }
}
