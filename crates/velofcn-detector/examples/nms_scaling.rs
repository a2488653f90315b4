//! The NMS on the bench workload (cars of 250 candidates, corner noise 0.1 m, 5% outliers), `iters` times, for
//! CPU-time measurement on a shared machine:
//! `perf stat -e task-clock target/release/examples/nms_scaling <candidates> <iters> [count|full|naive]`;
//! subtract the run with `iters = 0` (the workload's generation) and divide by `iters`.

use velofcn_detector::index::{NeighbourIndex, neighbour_counts_naive};
use velofcn_detector::{DetectConfig, Detector};

#[path = "../tests/support/synth.rs"]
mod synth;

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let n: usize = args.get(1).and_then(|s| s.parse().ok()).unwrap_or(5000);
    let iters: usize = args.get(2).and_then(|s| s.parse().ok()).unwrap_or(100);
    let what = args.get(3).map(String::as_str).unwrap_or("full");
    let cars = (n * 95 / 100).div_ceil(250);
    let (_, mut cands) = synth::clustered_candidates(11, cars, 250, 0.1, n / 20);
    cands.truncate(n);
    let vecs: Vec<[f64; 24]> = cands.iter().map(|c| c.corners).collect();
    let mut det = Detector::new(DetectConfig::default()).expect("default config");
    let mut idx = NeighbourIndex::new();
    let mut counts = Vec::new();
    let mut sink = 0usize;
    for _ in 0..iters {
        sink += match what {
            "count" => {
                idx.count(&vecs, 1.0, &mut counts);
                counts[0] as usize
            }
            "naive" => neighbour_counts_naive(&vecs, 1.0)[0] as usize,
            _ => det.run_nms(&cands).len(),
        };
    }
    println!("{n} candidates, {iters} x {what}: {sink}");
}
