//! A whole frame through `Detector::detect` on four simulated HDL-64E scans with the perfect network's maps: the
//! paper's NMS with centre suppression, plus the point fit, and the pipeline's stage (`DetectConfig::pipeline`:
//! also the gates and the purity ranking). Each stage's cost is the difference between rows.

use criterion::{BenchmarkId, Criterion, criterion_group, criterion_main};
use std::hint::black_box;
use velofcn_detector::{DetectConfig, Detector, PointFitConfig};
use velofcn_kitti::ObjectType;
use velofcn_sim::{SimConfig, Simulator};

#[path = "../tests/support/maps.rs"]
mod maps;

fn bench(c: &mut Criterion) {
    let proj = maps::default_projector();
    let mut sim = Simulator::new(SimConfig::default(), 2024).unwrap();
    let frames: Vec<maps::PerfectMaps> = (0..4)
        .map(|i| {
            let f = sim.frame(i);
            let boxes = |k: &[ObjectType]| {
                f.objects
                    .iter()
                    .filter(|o| k.contains(&o.kind))
                    .map(|o| o.bbox)
                    .collect::<Vec<_>>()
            };
            let (cars, ignored) = (
                boxes(&[ObjectType::Car]),
                boxes(&[ObjectType::Van, ObjectType::Truck]),
            );
            maps::perfect_maps(&proj, &f.points, &cars, &ignored)
        })
        .collect();
    let mut g = c.benchmark_group("detect_frame");
    g.sample_size(30);
    let fit = DetectConfig {
        centre_reach: 3.0,
        fit: PointFitConfig {
            enabled: true,
            ..Default::default()
        },
        ..Default::default()
    };
    let rows = [
        (
            "paper_nms",
            DetectConfig {
                centre_reach: 3.0,
                ..Default::default()
            },
        ),
        ("point_fit", fit),
        ("pipeline", DetectConfig::pipeline()),
    ];
    for (name, config) in rows {
        let mut det = Detector::new(config).unwrap();
        g.bench_function(BenchmarkId::new(name, "4 frames"), |b| {
            b.iter(|| {
                let mut n = 0;
                for m in &frames {
                    n += det
                        .detect(m.map.view(), &m.objectness, &m.boxes)
                        .unwrap()
                        .len();
                }
                black_box(n)
            })
        });
    }
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
