//! The detector's NMS against a plain reference of the paper's procedure, written here with no index, no grid
//! and no shortcut: quadratic neighbour counts, a comparison sort, `Box3::from_corners` for the extent gate and
//! the picks, and `Box3::contains` over every candidate. Outputs must be equal bit for bit.

#[path = "support/synth.rs"]
mod synth;

use velofcn_detector::index::neighbour_counts_naive;
use velofcn_detector::{Candidate, DetectConfig, Detector};
use velofcn_geom::{Box3, wrap_angle};

/// `(box, score, objectness, num_points)` per detection.
fn reference(cands: &[Candidate], cfg: &DetectConfig) -> Vec<(Box3, f32, f32, u32)> {
    let kept: Vec<Candidate> = cands
        .iter()
        .filter(|c| c.corners.iter().all(|v| v.abs() <= cfg.max_coordinate))
        .filter(|c| {
            let b = c.bbox();
            b.length.min(b.width).min(b.height) >= cfg.min_extent
        })
        .copied()
        .collect();
    let vecs: Vec<[f64; 24]> = kept.iter().map(|c| c.corners).collect();
    let counts = neighbour_counts_naive(&vecs, cfg.delta);
    let mut order: Vec<usize> = (0..kept.len()).collect();
    order.sort_by(|&a, &b| counts[b].cmp(&counts[a]).then(a.cmp(&b)));
    let mut removed = vec![false; kept.len()];
    let mut out = Vec::new();
    for i in order {
        if counts[i] < cfg.min_score {
            break;
        }
        if removed[i] {
            continue;
        }
        let mut b = kept[i].bbox();
        b.yaw = wrap_angle(b.yaw);
        removed[i] = true;
        let mut support = 1;
        for j in 0..kept.len() {
            if !removed[j] && b.contains(&kept[j].point, cfg.inside_margin) {
                removed[j] = true;
                support += 1;
            }
        }
        out.push((b, counts[i] as f32, kept[i].objectness, support));
    }
    out
}

fn check(cands: &[Candidate], cfg: DetectConfig) -> usize {
    let mut det = Detector::new(cfg).unwrap();
    let got: Vec<(Box3, f32, f32, u32)> = det
        .run_nms(cands)
        .iter()
        .map(|d| (d.bbox, d.score, d.objectness, d.num_points))
        .collect();
    let want = reference(cands, &cfg);
    assert_eq!(got, want, "config {cfg:?}");
    got.len()
}

#[test]
fn nms_equals_the_plain_reference() {
    let mut found = 0;
    for (seed, cars, per, sigma, outliers) in [
        (1u64, 6usize, 120usize, 0.1f64, 40usize),
        (2, 3, 250, 0.25, 100),
        (3, 10, 30, 0.02, 10),
        (4, 1, 8, 0.0, 0),
        (5, 4, 60, 0.5, 200),
    ] {
        let (_, cands) = synth::clustered_candidates(seed, cars, per, sigma, outliers);
        for cfg in [
            DetectConfig::default(),
            DetectConfig {
                delta: 2.0,
                min_score: 3,
                ..Default::default()
            },
            DetectConfig {
                delta: 0.3,
                min_extent: 0.0,
                inside_margin: -0.2,
                ..Default::default()
            },
            DetectConfig {
                min_extent: 1.6,
                ..Default::default()
            },
        ] {
            found += check(&cands, cfg);
        }
    }
    assert!(found > 50, "only {found} detections in all");
}

/// Mean corner distance (m) between a box and the truth, corner by corner.
fn corner_error(b: &Box3, truth: &Box3) -> f64 {
    let (c, t) = (b.corners(), truth.corners());
    c.iter().zip(&t).map(|(a, b)| (a - b).norm()).sum::<f64>() / 8.0
}

#[test]
fn mean_refinement_reduces_corner_error_on_a_noisy_cluster() {
    use velofcn_detector::Refine;
    let (mut err_none, mut err_mean, mut cars) = (0.0, 0.0, 0);
    for seed in 0..8 {
        // One car, 150 candidates with 15 cm of noise on every corner coordinate.
        let (truth, cands) = synth::clustered_candidates(100 + seed, 1, 150, 0.15, 0);
        let run = |refine| {
            let mut det = Detector::new(DetectConfig {
                refine,
                ..Default::default()
            })
            .unwrap();
            let d = det.run_nms(&cands);
            assert!(!d.is_empty(), "seed {seed}: no detection");
            (d[0].bbox, d[0].score, d[0].num_points)
        };
        let (plain, score, support) = run(Refine::None);
        let (mean, score_m, _) = run(Refine::MeanOfNeighbours);
        // The refinement changes the box, not the score; the paper's box is the reference's.
        assert_eq!(score, score_m);
        assert_eq!(plain, reference(&cands, &DetectConfig::default())[0].0);
        assert!(support >= 100, "seed {seed}: support {support}");
        err_none += corner_error(&plain, &truth[0]);
        err_mean += corner_error(&mean, &truth[0]);
        cars += 1;
    }
    let (en, em) = (err_none / cars as f64, err_mean / cars as f64);
    println!("mean corner error over {cars} cars: none {en:.3} m, mean {em:.3} m");
    // One candidate's fit averages only its own 8 noisy corners; the mean over its 100+ neighbours is far closer.
    assert!(em < 0.5 * en, "refined {em} vs plain {en}");
}
