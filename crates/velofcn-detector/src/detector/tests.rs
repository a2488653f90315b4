use super::*;
use crate::PointFitConfig;

/// The 24-d corner vector of `b` (x, y, z per corner).
fn flat_corners(b: &Box3) -> [f64; CODE] {
    let mut flat = [0.0; CODE];
    for (k, c) in b.corners().iter().enumerate() {
        flat[3 * k..3 * k + 3].copy_from_slice(c.as_slice());
    }
    flat
}

/// Ten candidates on a car's surface, every one predicting the same too-small box (centre 10 m ahead, 2 x 1 m)
/// that contains none of their points: the paper's removal keeps one box per candidate; `centre_reach`
/// removes them all with the first pick.
#[test]
fn centre_reach_removes_candidates_whose_box_centre_is_inside_the_pick() {
    let flat = flat_corners(&Box3::new(
        Vector3::new(10.0, 0.0, -1.0),
        2.0,
        1.0,
        1.5,
        0.0,
    ));
    let cands: Vec<Candidate> = (0..10)
        .map(|i| Candidate {
            cell: i,
            // On a surface 1.2-1.4 m beside the box: outside it, within 3 m of its extent.
            point: Vector3::new(8.0 + 0.4 * i as f64, 1.2 + 0.02 * i as f64, -1.0),
            objectness: 0.9,
            flip: 0.5,
            corners: flat,
            score: 0,
        })
        .collect();
    let run = |centre_reach| {
        let mut d = Detector::new(DetectConfig {
            centre_reach,
            ..DetectConfig::default()
        })
        .unwrap();
        d.run_nms(&cands).len()
    };
    assert_eq!(run(0.0), 10);
    assert_eq!(run(3.0), 1);
}

/// Runs the NMS of `d` on one candidate per `(point, corners)` cell (vehicle probability 0.9), with the points
/// indexed for the fit.
fn nms_on<'a>(
    d: &'a mut Detector,
    cells: &[(Vector3<f64>, [f64; CODE])],
    fit_picks: bool,
) -> &'a [Detection] {
    for (i, (p, corners)) in cells.iter().enumerate() {
        d.fitter.push(*p, false, 0.9);
        d.admit(&Candidate {
            cell: i as u32,
            point: *p,
            objectness: 0.9,
            flip: 0.5,
            corners: *corners,
            score: 0,
        });
    }
    d.fitter.index();
    d.nms(fit_picks);
    &d.detections
}

/// A car on x in [8, 12] whose candidates (on its near face at x = 8 and its side at y = -0.9) all predict the box
/// 0.7 m too far away. The paper's removal with that box leaves the candidates within 0.6 m of the near face,
/// each of which then picks the same box for itself (25 detections); fitted first (`before_removal`), the pick's
/// face moves onto the points and takes them all.
#[test]
fn a_pick_fitted_before_removal_takes_its_whole_car() {
    let flat = flat_corners(&Box3::new(
        Vector3::new(10.7, 0.0, -1.0),
        4.0,
        1.8,
        1.5,
        0.0,
    ));
    let mut surface = Vec::new();
    for i in 0..19 {
        surface.push(Vector3::new(8.0, -0.9 + 0.1 * i as f64, -1.0));
    }
    for i in 1..41 {
        surface.push(Vector3::new(8.0 + 0.1 * i as f64, -0.9, -1.0));
    }
    let run = |before_removal| {
        let mut d = Detector::new(DetectConfig {
            fit: PointFitConfig {
                enabled: true,
                before_removal,
                ..PointFitConfig::default()
            },
            ..DetectConfig::default()
        })
        .unwrap();
        let cells: Vec<_> = surface.iter().map(|p| (*p, flat)).collect();
        nms_on(&mut d, &cells, before_removal)
            .iter()
            .map(|x| x.bbox.center.x)
            .collect::<Vec<_>>()
    };
    let paper = run(false);
    assert_eq!(paper.len(), 25, "{paper:?}");
    let fitted = run(true);
    assert_eq!(fitted.len(), 1, "{fitted:?}");
    assert!((fitted[0] - 10.0).abs() < 0.05, "{fitted:?}");
}

/// Two cars parked end to end 0.2 m apart along y = -0.9 (seen from the side and the near end), each cell's
/// candidate predicting its own car's box. The first pick's fit follows the row of points into the second car;
/// unchecked, that stretched box removes the second car's near candidates, and the rest pick another stretched
/// box. When the size gate would drop the fitted box, the pick removes with its network box, so each car's
/// candidates stay with it, and the pick is marked a misfit: `detect` drops it without refitting (the refit
/// from the same box would give the same fit).
#[test]
fn a_pick_whose_fit_fails_the_size_gate_removes_with_its_network_box() {
    let car = |x: f64| flat_corners(&Box3::new(Vector3::new(x, 0.0, -1.0), 4.0, 1.8, 1.5, 0.0));
    let mut cells = Vec::new();
    for i in 0..19 {
        cells.push((Vector3::new(8.0, -0.9 + 0.1 * i as f64, -1.0), car(10.0)));
    }
    for i in 1..=40 {
        cells.push((Vector3::new(8.0 + 0.1 * i as f64, -0.9, -1.0), car(10.0)));
    }
    for i in 0..=40 {
        cells.push((Vector3::new(12.2 + 0.1 * i as f64, -0.9, -1.0), car(14.2)));
    }
    let run = |gate: bool| {
        let mut d = Detector::new(DetectConfig {
            fit: PointFitConfig {
                enabled: true,
                before_removal: true,
                passes: 4,
                ..PointFitConfig::default()
            },
            size_gate: crate::SizeGate {
                enabled: gate,
                max_length: 4.4,
                ..crate::SizeGate::default()
            },
            ..DetectConfig::default()
        })
        .unwrap();
        let boxes: Vec<_> = nms_on(&mut d, &cells, true)
            .iter()
            .map(|x| (x.bbox.center.x, x.bbox.length))
            .collect();
        (boxes, d.misfit.clone())
    };
    // Unchecked, both fits run over the gap: 5.5 m from x = 8 and 5.3 m back from the second car's far end.
    let (stretched, misfit) = run(false);
    assert_eq!(stretched.len(), 2, "{stretched:?}");
    assert_eq!(misfit, [false, false]);
    assert!(stretched.iter().all(|&(_, l)| l > 5.0), "{stretched:?}");
    // Gated, each pick keeps its network box: the two cars, 4 m each.
    let (kept, misfit) = run(true);
    assert_eq!(kept.len(), 2, "{kept:?}");
    assert_eq!(misfit, [true, true]);
    for ((x, l), want) in kept.iter().zip([10.0, 14.2]) {
        assert!(
            (x - want).abs() < 1e-6 && (l - 4.0).abs() < 1e-6,
            "{kept:?}"
        );
    }
}
