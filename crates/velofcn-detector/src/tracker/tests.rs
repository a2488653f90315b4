use super::*;
use crate::DetectionClass;

fn det(x: f64, y: f64) -> Detection {
    Detection {
        bbox: Box3::new(Vector3::new(x, y, -0.9), 4.2, 1.8, 1.5, 0.0),
        score: 10.0,
        count: 10,
        objectness: 1.0,
        num_points: 50,
        heading_confidence: 0.5,
        confidence: 0.5,
        class: DetectionClass::Vehicle,
    }
}

#[test]
fn birth_after_min_hits_and_death_after_max_age() {
    let mut t = Tracker::new(TrackerConfig::default()).unwrap();
    let d = [det(10.0, 0.0)];
    assert!(t.update(&d, 0.0).is_empty());
    assert!(t.update(&d, 0.1).is_empty());
    let out = t.update(&d, 0.2);
    assert_eq!(out.len(), 1);
    assert_eq!((out[0].id, out[0].hits, out[0].age), (1, 3, 2));
    // Missed frames: not output (no coasting), alive for max_age = 2 frames, then gone.
    assert!(t.update(&[], 0.3).is_empty());
    assert!(t.update(&[], 0.4).is_empty());
    assert_eq!(t.live(), 1);
    assert_eq!(t.update(&d, 0.5)[0].id, 1, "the id survives a short gap");
    for k in 0..3 {
        t.update(&[], 0.6 + 0.1 * k as f64);
    }
    assert_eq!(t.live(), 0);
    // A new object later gets a new id.
    for k in 0..3 {
        t.update(&d, 1.0 + 0.1 * k as f64);
    }
    assert_eq!(t.tracks()[0].id, 2);
}

#[test]
fn two_crossing_lanes_keep_their_ids() {
    for association in [Association::BevIou, Association::CentreDistance] {
        let cfg = TrackerConfig {
            association,
            ..Default::default()
        };
        let mut t = Tracker::new(cfg).unwrap();
        let mut first = None;
        for k in 0..50 {
            let s = k as f64 * 0.1;
            // Opposite directions, 3.5 m apart laterally, 10 m/s each.
            let dets = [det(5.0 + 10.0 * s, 1.75), det(55.0 - 10.0 * s, -1.75)];
            let out = t.update(&dets, s);
            if k >= 2 {
                assert_eq!(out.len(), 2, "{association:?} frame {k}");
                let ids: Vec<(u64, bool)> =
                    out.iter().map(|o| (o.id, o.bbox.center.y > 0.0)).collect();
                match first {
                    None => first = Some(ids),
                    Some(ref f) => assert_eq!(f, &ids, "{association:?} frame {k}"),
                }
            }
        }
        let v = t.tracks()[0].velocity;
        assert!((v.x.abs() - 10.0).abs() < 0.3, "{v:?}");
    }
}

#[test]
fn empty_frames_and_bad_stamps_are_handled() {
    let mut t = Tracker::new(TrackerConfig::default()).unwrap();
    assert!(t.update(&[], 0.0).is_empty());
    assert!(t.update(&[], f64::NAN).is_empty());
    let mut bad = det(1.0, 1.0);
    bad.bbox.center.x = f64::NAN;
    assert!(t.update(&[bad], 0.1).is_empty());
    t.update(&[det(3.0, 0.0)], 0.05);
    assert_eq!(t.stats().bad_stamps, 2);
    assert_eq!(t.stats().bad_detections, 1);
    assert_eq!(t.stats().frames, 4);
}

#[test]
fn config_is_validated() {
    let c = TrackerConfig {
        min_hits: 0,
        ..Default::default()
    };
    assert!(Tracker::new(c).is_err());
    let c = TrackerConfig {
        max_distance: -1.0,
        ..Default::default()
    };
    assert!(Tracker::new(c).is_err());
}

#[test]
fn the_front_rear_votes_turn_a_track_that_started_backwards() {
    // A car driving along +x at 10 m/s (yaw 0). Its first detections come from a half-turn-ambiguous box (yaw pi,
    // confidence 0.5): the track starts facing backwards, as AB3DMOT would keep it.
    let at = |k: usize, yaw: f64, heading_confidence: f32| Detection {
        bbox: Box3::new(Vector3::new(10.0 + k as f64, 0.0, -0.9), 4.2, 1.8, 1.5, yaw),
        heading_confidence,
        ..det(0.0, 0.0)
    };
    let pi = std::f64::consts::PI;
    let mut t = Tracker::new(TrackerConfig::default()).unwrap();
    for k in 0..3 {
        t.update(&[at(k, pi, 0.5)], 0.1 * k as f64);
    }
    let yaw = |t: &Tracker| velofcn_geom::wrap_angle(t.tracks()[0].bbox.yaw);
    assert!(
        (yaw(&t).abs() - pi).abs() < 0.1,
        "starts backwards: {}",
        yaw(&t)
    );
    assert_eq!(t.tracks()[0].heading_confidence, 0.5);
    // Unknown votes change nothing; then confident ones (yaw 0, 0.8) turn it within a frame.
    t.update(&[at(3, 0.0, 0.5)], 0.3);
    assert!((yaw(&t).abs() - pi).abs() < 0.1);
    t.update(&[at(4, 0.0, 0.8)], 0.4);
    assert!(yaw(&t).abs() < 0.1, "turned: {}", yaw(&t));
    assert!(t.tracks()[0].heading_confidence > 0.75);
    // A single confident vote the other way after several agreeing ones does not turn it back.
    for k in 5..9 {
        t.update(&[at(k, 0.0, 0.9)], 0.1 * k as f64);
    }
    t.update(&[at(9, pi, 0.9)], 0.9);
    assert!(yaw(&t).abs() < 0.1);
    // The velocity is along +x whatever the heading did.
    assert!(t.tracks()[0].velocity.x > 5.0);
}
