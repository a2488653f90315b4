//! NMS cost against the number of candidates: the indexed neighbour count, the whole NMS (count + picks), and
//! the quadratic reference count for the peer comparison. Workload: cars of 250 candidates each (a typical
//! near car in the 64 x 512 KITTI front view), corner noise sigma = 0.1 m, plus 5% uniform outliers.

use criterion::{BenchmarkId, Criterion, criterion_group, criterion_main};
use std::hint::black_box;
use velofcn_detector::index::{NeighbourIndex, neighbour_counts_naive};
use velofcn_detector::{DetectConfig, Detector};

#[path = "../tests/support/synth.rs"]
mod synth;

const PER_CAR: usize = 250;

fn workload(n: usize) -> Vec<velofcn_detector::Candidate> {
    let cars = (n * 95 / 100).div_ceil(PER_CAR);
    let (_, mut c) = synth::clustered_candidates(11, cars, PER_CAR, 0.1, n / 20);
    c.truncate(n);
    c
}

fn bench(c: &mut Criterion) {
    let mut g = c.benchmark_group("nms");
    g.sample_size(20);
    for n in [1_000usize, 5_000, 10_000, 20_000, 50_000] {
        let cands = workload(n);
        let vecs: Vec<[f64; 24]> = cands.iter().map(|c| c.corners).collect();
        let delta = DetectConfig::default().delta;
        let mut idx = NeighbourIndex::new();
        let mut counts = Vec::new();
        g.bench_with_input(BenchmarkId::new("indexed_count", n), &n, |b, _| {
            b.iter(|| {
                idx.count(black_box(&vecs), delta, &mut counts);
                black_box(counts.len())
            })
        });
        let mut det = Detector::new(DetectConfig::default()).unwrap();
        g.bench_with_input(BenchmarkId::new("full_nms", n), &n, |b, _| {
            b.iter(|| black_box(det.run_nms(black_box(&cands)).len()))
        });
        if n <= 5_000 {
            g.bench_with_input(BenchmarkId::new("naive_count", n), &n, |b, _| {
                b.iter(|| black_box(neighbour_counts_naive(black_box(&vecs), delta).len()))
            });
        }
    }
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
