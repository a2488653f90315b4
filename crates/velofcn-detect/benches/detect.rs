//! A whole frame through `Detector::detect` (candidates, the NMS with centre suppression, and the point fit or
//! not), on four simulated HDL-64E scans with the perfect network's maps: the point fit's cost is the difference
//! between the two rows.

use criterion::{BenchmarkId, Criterion, criterion_group, criterion_main};
use std::hint::black_box;
use velofcn_detect::{DetectConfig, Detector, PointFitConfig};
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
    for fit in [false, true] {
        let mut det = Detector::new(DetectConfig {
            centre_reach: 3.0,
            fit: PointFitConfig {
                enabled: fit,
                ..Default::default()
            },
            ..Default::default()
        })
        .unwrap();
        let name = if fit { "point_fit" } else { "paper_nms" };
        g.bench_with_input(BenchmarkId::new(name, "4 frames"), &fit, |b, _| {
            b.iter(|| {
                let mut n = 0;
                for m in &frames {
                    n += det
                        .detect(&m.map.data, m.map.rows, m.map.cols, &m.objectness, &m.boxes)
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
