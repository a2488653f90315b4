//! The detector on point maps built with the projector from points on box surfaces, with the targets of
//! `velofcn_geom::fill_targets` as a perfect network.

#[path = "support/maps.rs"]
mod maps;

use maps::*;
use velofcn_detector::{DetectConfig, DetectError, Detector};
use velofcn_geom::{PLANES, Plane, PointMapRef};

fn map(data: &[f32], rows: usize, cols: usize) -> PointMapRef<'_> {
    PointMapRef::new(rows, cols, data).unwrap()
}

fn scene(seed: u64, n: usize) -> (Vec<velofcn_geom::Box3>, PerfectMaps) {
    let cars = random_cars(seed, n);
    let mut pts = Vec::new();
    ground_points(&mut pts);
    for c in &cars {
        surface_points(c, 0.05, &mut pts);
    }
    let proj = default_projector();
    let m = perfect_maps(&proj, &pts, &cars, &[]);
    (cars, m)
}

#[test]
fn perfect_maps_give_back_every_car_once() {
    let mut det = Detector::new(DetectConfig::default()).unwrap();
    let mut checked = 0;
    for seed in 0..6 {
        let (cars, m) = scene(seed, 8);
        let per = points_per_car(&m, cars.len());
        let dets = detect_boxes(&mut det, &m);
        let (matched, unmatched) = match_bev(&cars, &dets, 0.5);
        assert_eq!(
            unmatched, 0,
            "seed {seed}: duplicate or spurious detections"
        );
        for (i, (m, &np)) in matched.iter().zip(&per).enumerate() {
            if np >= 5 {
                let (_, iou) =
                    m.unwrap_or_else(|| panic!("seed {seed}: car {i} with {np} points missed"));
                assert!(iou >= 0.9, "seed {seed}: car {i} IoU {iou}");
                checked += 1;
            }
        }
        let st = det.stats();
        assert_eq!(st.candidates, per.iter().sum::<usize>());
        assert_eq!(st.non_finite, 0);
    }
    assert!(checked >= 30, "only {checked} cars with >= 5 points");
}

#[test]
fn nan_cells_are_skipped_and_counted() {
    let (cars, mut m) = scene(42, 5);
    let n = m.map.rows * m.map.cols;
    let mut det = Detector::new(DetectConfig::default()).unwrap();
    let clean = det
        .detect(m.map.view(), &m.objectness, &m.boxes)
        .unwrap()
        .len();
    let valid: Vec<usize> = (0..n)
        .filter(|&k| m.map.data[Plane::Mask as usize * n + k] != 0.0)
        .collect();
    let vehicle: Vec<usize> = (0..n).filter(|&k| m.objectness[n + k] == 1.0).collect();
    // A NaN point in 3 valid cells, a NaN probability in 2, a NaN box value in 4 vehicle cells.
    for &k in &valid[..3] {
        m.map.data[Plane::X as usize * n + k] = f32::NAN;
    }
    for &k in &valid[100..102] {
        m.objectness[k] = f32::NAN;
    }
    for (i, &k) in vehicle[10..14].iter().enumerate() {
        m.boxes[(5 + i) * n + k] = f32::INFINITY;
    }
    let got = det.detect(m.map.view(), &m.objectness, &m.boxes).unwrap();
    assert!(
        got.iter()
            .all(|d| d.bbox.center.iter().all(|v| v.is_finite()))
    );
    assert_eq!(got.len(), clean, "{} cars", cars.len());
    assert_eq!(det.stats().non_finite, 9);
}

#[test]
fn empty_maps_give_empty_output() {
    let mut det = Detector::new(DetectConfig::default()).unwrap();
    let (r, c) = (64, 512);
    let n = r * c;
    let obj: Vec<f32> = (0..2 * n).map(|i| if i < n { 0.0 } else { 1.0 }).collect();
    let pm = vec![0.0; PLANES * n];
    let out = det
        .detect(map(&pm, r, c), &obj, &vec![0.0; 24 * n])
        .unwrap();
    assert!(out.is_empty());
    assert_eq!(det.stats().valid, 0);
    assert!(det.detect(map(&[], 0, 0), &[], &[]).unwrap().is_empty());
    assert!(det.detect(map(&[], 0, 7), &[], &[]).unwrap().is_empty());
}

#[test]
fn mismatched_shapes_are_errors() {
    let mut det = Detector::new(DetectConfig::default()).unwrap();
    let (r, c) = (4, 6);
    let n = r * c;
    let (pm, obj, bx) = (vec![0.0; PLANES * n], vec![0.0; 2 * n], vec![0.0; 24 * n]);
    assert!(det.detect(map(&pm, r, c), &obj, &bx).is_ok());
    // The point map's own shape is checked once, where the view is made.
    assert!(PointMapRef::new(r, c, &pm[1..]).is_err());
    assert!(PointMapRef::new(usize::MAX, 3, &pm).is_err());
    let e = det.detect(map(&pm, r, c), &obj[..n], &bx).unwrap_err();
    assert!(
        matches!(
            e,
            DetectError::Shape {
                map: "objectness",
                ..
            }
        ),
        "{e}"
    );
    let e = det.detect(map(&pm, r, c), &obj, &bx[..23 * n]).unwrap_err();
    assert!(matches!(e, DetectError::Shape { map: "boxes", .. }), "{e}");
    // Objectness and boxes sized for another shape than the point map's.
    let pm2 = vec![0.0; PLANES * (r + 1) * c];
    let e = det.detect(map(&pm2, r + 1, c), &obj, &bx).unwrap_err();
    assert!(matches!(e, DetectError::Shape { .. }), "{e}");
}

#[test]
fn the_threshold_and_min_score_are_honoured() {
    let (_, m) = scene(5, 6);
    let n = m.map.rows * m.map.cols;
    // Nothing beats a threshold of 1.0 in one-hot maps.
    let cfg = DetectConfig {
        objectness_threshold: 1.0,
        ..Default::default()
    };
    let mut det = Detector::new(cfg).unwrap();
    assert!(detect_boxes(&mut det, &m).is_empty());
    assert_eq!(det.stats().candidates, 0);
    // A min score above every car's point count leaves only outliers.
    let cfg = DetectConfig {
        min_score: n as u32 + 1,
        ..Default::default()
    };
    let mut det = Detector::new(cfg).unwrap();
    assert!(detect_boxes(&mut det, &m).is_empty());
    assert_eq!(det.stats().outliers, det.stats().candidates);
    // Each detection's score is its candidates' count and its support is at most that.
    let mut det = Detector::new(DetectConfig::default()).unwrap();
    for d in det.detect(m.map.view(), &m.objectness, &m.boxes).unwrap() {
        assert!(d.score >= 5.0 && d.num_points >= 1);
    }
}

/// `min_confidence` drops exactly the detections whose calibrated confidence is below it, counts them as
/// `unconfident`, and leaves the others as they were.
#[test]
fn the_confidence_gate_drops_and_counts_the_unconfident_detections() {
    let (_, m) = scene(3, 8);
    // Confidence rises with ln(score): 0 at 1 candidate, 1 at 1000.
    let table = velofcn_detector::ConfidenceConfig::new(0.7, &[(1.0, 0.0), (1000.0, 1.0)]).unwrap();
    let open = DetectConfig {
        confidence: table,
        ..Default::default()
    };
    let mut det = Detector::new(open).unwrap();
    let all = det
        .detect(m.map.view(), &m.objectness, &m.boxes)
        .unwrap()
        .to_vec();
    assert!(all.len() >= 4, "{} detections", all.len());
    let mut conf: Vec<f32> = all.iter().map(|d| d.confidence).collect();
    conf.sort_by(f32::total_cmp);
    let gate = conf[conf.len() / 2];
    let mut gated = Detector::new(DetectConfig {
        min_confidence: gate,
        ..open
    })
    .unwrap();
    let kept = gated
        .detect(m.map.view(), &m.objectness, &m.boxes)
        .unwrap()
        .to_vec();
    let want: Vec<_> = all
        .iter()
        .filter(|d| d.confidence >= gate)
        .copied()
        .collect();
    assert_eq!(kept, want);
    assert!(kept.len() < all.len());
    assert_eq!(gated.stats().unconfident, all.len() - kept.len());
    assert_eq!(gated.stats().detections, kept.len());
    assert_eq!(det.stats().unconfident, 0);
    for bad in [-0.1, 1.5, f32::NAN] {
        let e = Detector::new(DetectConfig {
            min_confidence: bad,
            ..open
        });
        assert!(
            e.is_err_and(|e| e.to_string().contains("min_confidence")),
            "{bad}"
        );
    }
}
