//! Robustness of decoding + NMS to an imperfect network: Gaussian noise on the 24 box values of every cell and
//! a fraction of the valid cells' objectness flipped, on perfect maps made by `velofcn_geom::fill_targets`.
//! Prints recall and precision as the noise grows (`cargo test -p velofcn-detector --test noise -- --nocapture`)
//! and asserts only bounds that hold with a wide margin.

#[path = "support/maps.rs"]
mod maps;

use maps::*;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};
use velofcn_detector::{DetectConfig, Detector, Refine};
use velofcn_geom::Box3;

struct Row {
    sigma: f64,
    flip: f64,
    recall: f64,
    precision: f64,
    mean_iou: f64,
}

fn corrupt(m: &PerfectMaps, sigma: f64, flip: f64, rng: &mut ChaCha8Rng) -> (Vec<f32>, Vec<f32>) {
    let n = m.map.rows * m.map.cols;
    let mut obj = m.objectness.clone();
    let mut boxes = m.boxes.clone();
    if sigma > 0.0 {
        let g = Normal::new(0.0, sigma).unwrap();
        boxes.iter_mut().for_each(|v| *v += g.sample(rng) as f32);
    }
    for k in 0..n {
        if m.map.data[5 * n + k] != 0.0 && rng.random_bool(flip) {
            obj.swap(k, n + k);
        }
    }
    (obj, boxes)
}

/// Recall over cars with >= 5 points and precision over all detections, matched one to one at BEV IoU >= `min_iou`.
fn evaluate(
    scenes: &[(Vec<Box3>, PerfectMaps)],
    sigma: f64,
    flip: f64,
    cfg: DetectConfig,
    min_iou: f64,
) -> Row {
    let mut det = Detector::new(cfg).unwrap();
    let mut rng = ChaCha8Rng::seed_from_u64((sigma * 1e4) as u64 ^ (flip * 1e4) as u64);
    let (mut tp, mut gt, mut ndet, mut iou_sum) = (0usize, 0usize, 0usize, 0.0);
    for (cars, m) in scenes {
        let per = points_per_car(m, cars.len());
        let (obj, boxes) = corrupt(m, sigma, flip, &mut rng);
        let dets: Vec<Box3> = det
            .detect(m.map.view(), &obj, &boxes)
            .unwrap()
            .iter()
            .map(|d| d.bbox)
            .collect();
        let (matched, _) = match_bev(cars, &dets, min_iou);
        ndet += dets.len();
        for (mm, &np) in matched.iter().zip(&per) {
            if np >= 5 {
                gt += 1;
            }
            if let Some((_, iou)) = mm {
                // A match on a car with < 5 points is still a true detection (for precision).
                tp += 1;
                if np >= 5 {
                    iou_sum += iou;
                }
            }
        }
    }
    let tp5: usize = scenes
        .iter()
        .map(|(cars, m)| {
            let per = points_per_car(m, cars.len());
            per.iter().filter(|&&p| p >= 5).count()
        })
        .sum();
    debug_assert_eq!(tp5, gt);
    Row {
        sigma,
        flip,
        recall: tp.min(gt) as f64 / gt.max(1) as f64,
        precision: tp as f64 / ndet.max(1) as f64,
        mean_iou: iou_sum / tp.max(1) as f64,
    }
}

fn scenes() -> Vec<(Vec<Box3>, PerfectMaps)> {
    let proj = default_projector();
    (0..4)
        .map(|s| {
            let cars = random_cars(1000 + s, 10);
            let mut pts = Vec::new();
            ground_points(&mut pts);
            cars.iter().for_each(|c| surface_points(c, 0.05, &mut pts));
            let m = perfect_maps(&proj, &pts, &cars, &[]);
            (cars, m)
        })
        .collect()
}

#[test]
fn recall_and_precision_degrade_gracefully_with_noise() {
    let sc = scenes();
    let mut rows = Vec::new();
    for delta in [1.0, 2.0] {
        let cfg = DetectConfig {
            delta,
            ..Default::default()
        };
        println!(
            "delta = {} m, min_score = {}, min_extent = {} m, BEV IoU >= 0.5 matching, {} scenes x 10 cars",
            cfg.delta,
            cfg.min_score,
            cfg.min_extent,
            sc.len()
        );
        println!(
            "{:>8} {:>6} {:>8} {:>10} {:>9}",
            "sigma_m", "flip", "recall", "precision", "mean_iou"
        );
        for (sigma, flip) in [
            (0.0, 0.0),
            (0.0, 0.1),
            (0.05, 0.1),
            (0.1, 0.1),
            (0.2, 0.1),
            (0.3, 0.1),
            (0.5, 0.1),
        ] {
            let r = evaluate(&sc, sigma, flip, cfg, 0.5);
            println!(
                "{:>8.2} {:>6.2} {:>8.3} {:>10.3} {:>9.3}",
                r.sigma, r.flip, r.recall, r.precision, r.mean_iou
            );
            if delta == DetectConfig::default().delta {
                rows.push(r);
            }
        }
    }
    assert_eq!(rows[0].recall, 1.0);
    assert_eq!(rows[0].precision, 1.0);
    assert!(rows[0].mean_iou > 0.99);
    // Moderate noise (5-10 cm per corner coordinate, 10% flipped) keeps most cars.
    for r in &rows[1..4] {
        assert!(r.recall >= 0.8, "sigma {}: recall {}", r.sigma, r.recall);
        assert!(
            r.precision >= 0.5,
            "sigma {}: precision {}",
            r.sigma,
            r.precision
        );
    }
}

/// The box refinement (not in the paper): recall and precision at the stricter BEV IoU >= 0.7, where box
/// precision matters, with and without it, same scenes and noise.
#[test]
fn mean_refinement_tightens_boxes_at_iou_07() {
    let sc = scenes();
    println!(
        "BEV IoU >= 0.7 matching, delta = 1 m, {} scenes x 10 cars",
        sc.len()
    );
    println!(
        "{:>15} | {:^29} | {:^29}",
        "", "refine = none", "refine = mean"
    );
    println!(
        "{:>8} {:>6} | {:>8} {:>10} {:>9} | {:>8} {:>10} {:>9}",
        "sigma_m", "flip", "recall", "precision", "mean_iou", "recall", "precision", "mean_iou"
    );
    let mut gains = Vec::new();
    for (sigma, flip) in [(0.0, 0.0), (0.05, 0.1), (0.1, 0.1), (0.2, 0.1), (0.3, 0.1)] {
        let [none, mean] = [Refine::None, Refine::MeanOfNeighbours].map(|refine| {
            let cfg = DetectConfig {
                refine,
                ..Default::default()
            };
            evaluate(&sc, sigma, flip, cfg, 0.7)
        });
        println!(
            "{:>8.2} {:>6.2} | {:>8.3} {:>10.3} {:>9.3} | {:>8.3} {:>10.3} {:>9.3}",
            sigma,
            flip,
            none.recall,
            none.precision,
            none.mean_iou,
            mean.recall,
            mean.precision,
            mean.mean_iou
        );
        gains.push((sigma, none, mean));
    }
    // Perfect maps stay perfect; with noise the averaged boxes match at least as often, overlap the truth more,
    // and (removing more of their car's points) leave fewer duplicates.
    assert_eq!(gains[0].2.recall, 1.0);
    for (sigma, none, mean) in &gains[1..4] {
        assert!(
            mean.recall >= none.recall,
            "sigma {sigma}: recall {} < {}",
            mean.recall,
            none.recall
        );
        assert!(
            mean.mean_iou >= none.mean_iou,
            "sigma {sigma}: iou {} < {}",
            mean.mean_iou,
            none.mean_iou
        );
        assert!(
            mean.precision >= none.precision,
            "sigma {sigma}: precision {} < {}",
            mean.precision,
            none.precision
        );
    }
}
