use super::*;
use crate::DetectionClass;

fn det(x: f64, y: f64) -> Detection {
    Detection {
        bbox: Box3::new(Vector3::new(x, y, -0.9), 4.2, 1.8, 1.5, 0.0),
        score: 10.0,
        count: 10,
        objectness: 1.0,
        num_points: 50,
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
