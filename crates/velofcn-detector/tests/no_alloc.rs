//! After warm-up, `Detector::detect` allocates nothing: a counting global allocator watches the hot call.

#[path = "support/maps.rs"]
mod maps;

use std::sync::atomic::Ordering;

#[path = "../../../tests/support/counting_alloc.rs"]
mod counting_alloc;
use counting_alloc::ALLOCS;

/// With the paper's NMS alone, with the point fit, and with the pipeline's stage (fit, gates, ranking).
#[test]
fn detect_allocates_nothing_after_warm_up() {
    let fit = velofcn_detector::DetectConfig {
        fit: velofcn_detector::PointFitConfig {
            enabled: true,
            ..Default::default()
        },
        ..Default::default()
    };
    for config in [
        velofcn_detector::DetectConfig::default(),
        fit,
        velofcn_detector::DetectConfig::pipeline(),
    ] {
        check(config);
    }
}

fn check(config: velofcn_detector::DetectConfig) {
    use maps::*;
    let proj = default_projector();
    let frames: Vec<PerfectMaps> = (0..3)
        .map(|s| {
            let cars = random_cars(100 + s, 10);
            let mut pts = Vec::new();
            ground_points(&mut pts);
            cars.iter().for_each(|c| surface_points(c, 0.05, &mut pts));
            perfect_maps(&proj, &pts, &cars, &[])
        })
        .collect();
    let mut det = velofcn_detector::Detector::new(config).unwrap();
    for m in &frames {
        det.detect(m.map.view(), &m.objectness, &m.boxes).unwrap();
    }
    // This test binary runs this one test, so no other thread allocates meanwhile.
    let before = ALLOCS.load(Ordering::SeqCst);
    let mut found = 0;
    for m in frames.iter().rev() {
        found += det
            .detect(m.map.view(), &m.objectness, &m.boxes)
            .unwrap()
            .len();
    }
    let after = ALLOCS.load(Ordering::SeqCst);
    assert!(found > 10);
    assert_eq!(
        after - before,
        0,
        "detect allocated {} times ({config:?})",
        after - before,
    );
}
