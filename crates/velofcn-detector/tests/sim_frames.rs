//! The detector and tracker on frames of `velofcn-sim` (ray-cast HDL-64E scans), with the perfect network made
//! by `velofcn_geom::fill_targets` (Cars positive, Vans and Trucks ignored, as in training).
//! `cargo test -p velofcn-detector --test sim_frames -- --nocapture` prints the counts.

#[path = "support/maps.rs"]
mod maps;
#[path = "support/mot.rs"]
mod mot;

use maps::*;
use velofcn_detector::{DetectConfig, Detector, PointFitConfig, Tracker, TrackerConfig};
use velofcn_geom::Box3;
use velofcn_kitti::ObjectType;
use velofcn_sim::{SimConfig, SimFrame, Simulator};

fn split(f: &SimFrame) -> (Vec<Box3>, Vec<u64>, Vec<Box3>) {
    let (mut cars, mut ids, mut ignored) = (Vec::new(), Vec::new(), Vec::new());
    for o in &f.objects {
        match o.kind {
            ObjectType::Car => {
                cars.push(o.bbox);
                ids.push(o.track_id);
            }
            ObjectType::Van | ObjectType::Truck => ignored.push(o.bbox),
            _ => {}
        }
    }
    (cars, ids, ignored)
}

#[test]
fn perfect_network_recovers_every_simulated_car_once() {
    perfect_network_on_simulated_frames(DetectConfig::default(), 0.9, 0.95);
}

/// The point fit (not in the paper) keeps the perfect network's boxes on the simulated cars: a far car seen
/// end-on by a few points may turn a few degrees, so the bound on the worst IoU is looser; the mean stays high.
/// Without the fit's gap cut (`fit.gap = 0`), a car of frame 3 with 200 points, parked close to the next, grows
/// into it (IoU 0.66).
#[test]
fn point_fit_keeps_the_perfect_network_on_the_cars() {
    perfect_network_on_simulated_frames(
        DetectConfig {
            fit: PointFitConfig {
                enabled: true,
                ..Default::default()
            },
            ..Default::default()
        },
        0.7,
        0.95,
    );
}

/// The pipeline's ranking (purity, no overlaps; not in the paper) keeps every car of a perfect network.
#[test]
fn purity_ranking_keeps_the_perfect_network_on_the_cars() {
    perfect_network_on_simulated_frames(
        DetectConfig {
            rank: DetectConfig::pipeline().rank,
            ..Default::default()
        },
        0.9,
        0.95,
    );
}

/// Completing boxes seen end-on (`[detect.complete]`, the pipeline's) runs after the ranking: on the perfect
/// network's simulated frames, with the pipeline's stage, the detections and their scores are the same with and
/// without it, in the same order; only boxes smaller than a car change, and only by growing.
#[test]
fn completion_changes_boxes_but_no_score_or_order() {
    let proj = default_projector();
    let mut sim = Simulator::new(SimConfig::default(), 2024).unwrap();
    let with_cfg = DetectConfig {
        min_confidence: 0.0,
        ..DetectConfig::pipeline()
    };
    assert!(with_cfg.complete.enabled());
    let mut with = Detector::new(with_cfg).unwrap();
    let mut without = Detector::new(DetectConfig {
        complete: Default::default(),
        ..with_cfg
    })
    .unwrap();
    let (mut total, mut grown) = (0, 0);
    for i in 0..4 {
        let f = sim.frame(i);
        let (cars, _, ignored) = split(&f);
        let m = perfect_maps(&proj, &f.points, &cars, &ignored);
        let a = with.detect(m.map.view(), &m.objectness, &m.boxes).unwrap();
        let b = without
            .detect(m.map.view(), &m.objectness, &m.boxes)
            .unwrap();
        assert_eq!(a.len(), b.len(), "frame {i}");
        for (x, y) in a.iter().zip(b) {
            assert_eq!((x.score, x.confidence), (y.score, y.confidence));
            assert!(x.bbox.length >= y.bbox.length && x.bbox.width >= y.bbox.width);
            assert_eq!(x.bbox.yaw, y.bbox.yaw);
            if x.bbox != y.bbox {
                grown += 1;
                assert!(y.bbox.length < 3.8 || y.bbox.width < 1.58, "{:?}", y.bbox);
            }
            total += 1;
        }
    }
    println!("completion: {grown} of {total} boxes grown");
    assert!(total >= 8, "too few detections: {total}");
}

/// Every car with >= 5 points found once; those with at least the point fit's `min_points` at BEV IoU >= `min_iou`
/// each and >= `mean_iou` on average. A car with fewer cells can take a few points of its neighbour (or of its own
/// cabin) into its fit: its detection may then miss IoU 0.5, but must lie within the fit's `max_shift` of it, and
/// no other detection may be unmatched.
fn perfect_network_on_simulated_frames(config: DetectConfig, min_iou: f64, mean_iou: f64) {
    let proj = default_projector();
    let mut sim = Simulator::new(SimConfig::default(), 2024).unwrap();
    let mut det = Detector::new(config).unwrap();
    let reach = if config.fit.enabled {
        config.fit.max_shift * std::f64::consts::SQRT_2 + 0.05
    } else {
        0.0
    };
    let (mut recovered, mut worst, mut sum) = (0, 1.0f64, 0.0);
    let (mut fitted, mut fitted_sum, mut moved) = (0, 0.0, 0);
    for i in 0..4 {
        let f = sim.frame(i);
        let (cars, _, ignored) = split(&f);
        let m = perfect_maps(&proj, &f.points, &cars, &ignored);
        let per = points_per_car(&m, cars.len());
        let dets = detect_boxes(&mut det, &m);
        let (matched, _) = match_bev(&cars, &dets, 0.5);
        let mut used = vec![false; dets.len()];
        for mm in matched.iter().flatten() {
            used[mm.0] = true;
        }
        for (c, (mm, &np)) in matched.iter().zip(&per).enumerate() {
            if np < 5 {
                continue;
            }
            let Some((_, iou)) = *mm else {
                // A car the fit moved: an unmatched detection within its reach.
                let near = (0..dets.len())
                    .find(|&j| !used[j] && (dets[j].center - cars[c].center).xy().norm() <= reach);
                match near {
                    Some(j) if np < config.fit.min_points => {
                        used[j] = true;
                        moved += 1;
                        continue;
                    }
                    _ => panic!("frame {i}: car {c} with {np} points missed"),
                }
            };
            if np >= config.fit.min_points {
                assert!(
                    iou >= min_iou,
                    "frame {i}: car {c} with {np} points: IoU {iou}"
                );
                fitted += 1;
                fitted_sum += iou;
            }
            worst = worst.min(iou);
            sum += iou;
            recovered += 1;
        }
        let spurious = used.iter().filter(|u| !**u).count();
        assert_eq!(spurious, 0, "frame {i}: a duplicate or spurious detection");
    }
    println!(
        "sim perfect network, point fit {}: {recovered} cars with >= 5 points recovered (worst BEV IoU {worst:.4}, mean {:.4}), {moved} moved off IoU 0.5; {fitted} with >= {} points, mean {:.4}",
        config.fit.enabled,
        sum / recovered as f64,
        config.fit.min_points,
        fitted_sum / fitted as f64
    );
    assert!(
        fitted_sum / fitted as f64 >= mean_iou,
        "mean IoU {} of the cars with >= {} points",
        fitted_sum / fitted as f64,
        config.fit.min_points
    );
    assert!(recovered >= 8, "too few cars in view: {recovered}");
}

/// The sequence has parked and moving cars, some hidden for several frames behind others; a car hidden longer
/// than `max_age` frames comes back under a new id (a switch in CLEAR-MOT terms).
#[test]
fn tracker_on_a_simulated_sequence() {
    let proj = default_projector();
    let sim = Simulator::new(SimConfig::default(), 80).unwrap();
    let mut det = Detector::new(DetectConfig::default()).unwrap();
    for max_age in [2, 10] {
        let mut seq = sim.sequence(0);
        let mut tracker = Tracker::new(TrackerConfig {
            max_age,
            ..Default::default()
        })
        .unwrap();
        let mut counter = mot::MotCounter::default();
        for k in 0..30 {
            let f = seq.frame(k);
            let (cars, ids, ignored) = split(&f);
            let m = perfect_maps(&proj, &f.points, &cars, &ignored);
            let per = points_per_car(&m, cars.len());
            let dets = det.detect(m.map.view(), &m.objectness, &m.boxes).unwrap();
            let out = tracker.update(dets, k as f64 * 0.1);
            // Truth: the cars the detector can see (>= 5 points in the front view).
            let truth: Vec<(u64, Box3)> = (0..cars.len())
                .filter(|&c| per[c] >= 5)
                .map(|c| (ids[c], cars[c]))
                .collect();
            counter.frame(&truth, out, 2.0);
        }
        let m = counter.mot;
        println!(
            "sim sequence (30 frames, perfect network, max_age {max_age}): {m:?} MOTA {:.3} switches {:?}",
            m.mota(),
            counter.switches
        );
        assert!(m.gt > 30, "{m:?}");
        assert_eq!(m.fp, 0, "{m:?}");
        assert!(m.idsw * 50 < m.matches, "{m:?}");
        if max_age >= 10 {
            // Long enough to bridge this sequence's occlusions: no switch at all.
            assert_eq!(m.idsw, 0, "{m:?}");
        }
    }
}

/// With the front/rear planes of a perfect network (the true side of each car cell's canonical heading), every
/// recovered car gets its true heading, not only its axis, with full confidence; without them about half the
/// headings are a half-turn off (the canonical box is chosen by the view, not by the car's front).
#[test]
fn the_front_rear_planes_give_each_car_its_true_heading() {
    let proj = default_projector();
    let mut sim = Simulator::new(SimConfig::default(), 2024).unwrap();
    let mut det = Detector::new(DetectConfig::default()).unwrap();
    let (mut right, mut right_without, mut total) = (0, 0, 0);
    for i in 0..4 {
        let f = sim.frame(i);
        let (cars, _, ignored) = split(&f);
        let m = perfect_maps(&proj, &f.points, &cars, &ignored);
        let n = m.labels.len();
        let mut boxes = m.boxes.clone();
        boxes.resize(26 * n, 0.5);
        for k in 0..n {
            if m.labels[k] == velofcn_geom::CellLabel::Vehicle {
                let b = &cars[m.owner[k] as usize];
                let flipped =
                    velofcn_geom::wrap_angle(b.canonical_for_view().yaw - b.yaw).abs() > 1.0;
                boxes[24 * n + k] = if flipped { 0.0 } else { 1.0 };
                boxes[25 * n + k] = if flipped { 1.0 } else { 0.0 };
            }
        }
        let without: Vec<Box3> = detect_boxes(&mut det, &m);
        let with: Vec<_> = det
            .detect(m.map.view(), &m.objectness, &boxes)
            .unwrap()
            .to_vec();
        let (matched, _) = match_bev(&cars, &with.iter().map(|d| d.bbox).collect::<Vec<_>>(), 0.5);
        let (matched_without, _) = match_bev(&cars, &without, 0.5);
        let off = |a: f64, b: f64| velofcn_geom::wrap_angle(a - b).abs();
        for (c, (mm, mw)) in matched.iter().zip(&matched_without).enumerate() {
            if let (Some((j, _)), Some((jw, _))) = (mm, mw) {
                total += 1;
                right += usize::from(off(with[*j].bbox.yaw, cars[c].yaw) < 0.3);
                right_without += usize::from(off(without[*jw].yaw, cars[c].yaw) < 0.3);
                assert_eq!(with[*j].heading_confidence, 1.0);
            }
        }
    }
    println!("true headings: {right}/{total} with the front/rear planes, {right_without} without");
    assert!(total >= 8, "too few cars: {total}");
    assert_eq!(right, total);
    assert!(right_without < total);
}
