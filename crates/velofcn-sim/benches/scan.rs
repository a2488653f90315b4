//! Bench binary: scans per second on one core (ray casting alone, with the ideal and the calibrated HDL-64E S2
//! sensor, and whole frames with scene generation and labels), then the realism statistics (points per car by distance against the real KITTI table, reflectance).
//!
//! `cargo bench -p velofcn-sim --bench scan -- [frames]`

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use std::time::Instant;
use velofcn_sim::realism::{
    DISTANCE_BINS, REAL_MEDIAN_POINTS, car_point_counts, intensity_summary, table,
};
use velofcn_sim::{Caster, Scene, SensorConfig, SimConfig, SimFrame, Simulator};

fn median(v: &mut [f64]) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

fn main() {
    let frames: u64 = std::env::args()
        .skip(1)
        .find_map(|a| a.parse().ok())
        .unwrap_or(100);
    let cfg = SimConfig::default();
    let mut sim = Simulator::new(cfg.clone(), 2016).expect("default config is valid");

    // Ray casting alone over pre-built scenes.
    let mut scenes = Vec::new();
    for i in 0..frames.min(40) {
        let world = sim.world(i);
        let mut scene = Scene {
            ground: world.ground,
            prims: Vec::new(),
            objects: Vec::new(),
        };
        world.scene_at(0.0, &mut scene);
        scenes.push(scene);
    }
    // The ideal sensor and the calibrated HDL-64E S2 (per-laser rays, the default).
    for (name, sensor) in [
        ("ideal", SensorConfig::ideal()),
        ("calibrated HDL-64E S2", SensorConfig::default()),
    ] {
        let mut caster = Caster::new(&sensor);
        let mut points = Vec::new();
        let mut rng = ChaCha8Rng::seed_from_u64(1);
        for s in scenes.iter().take(3) {
            points.clear();
            caster.cast(s, &mut rng, &mut points);
        }
        let mut cast_ms = Vec::new();
        let mut prims = 0;
        for _ in 0..3 {
            for s in &scenes {
                points.clear();
                let t = Instant::now();
                caster.cast(s, &mut rng, &mut points);
                cast_ms.push(t.elapsed().as_secs_f64() * 1e3);
                prims += s.prims.len();
            }
        }
        let cast_med = median(&mut cast_ms);
        println!(
            "ray casting, {name}: median {cast_med:.2} ms/scan = {:.1} scans/s ({} lasers x {} firings, mean {:.0} primitives)",
            1e3 / cast_med,
            sensor.laser_geometry().len(),
            sensor.firings_per_turn,
            prims as f64 / cast_ms.len() as f64
        );
    }

    // Whole frames: scene generation + casting + labels.
    let mut frame = SimFrame::default();
    let mut frame_ms = Vec::new();
    let mut counts = Vec::new();
    let mut all_points: Vec<[f32; 4]> = Vec::new();
    let (mut n_points, mut n_labels, mut n_cars_front) = (0usize, 0usize, 0usize);
    for i in 0..frames {
        let t = Instant::now();
        sim.frame_into(i, &mut frame);
        frame_ms.push(t.elapsed().as_secs_f64() * 1e3);
        n_points += frame.points.len();
        n_labels += frame.labels.len();
        n_cars_front += frame
            .labels
            .iter()
            .filter(|l| l.kind == velofcn_kitti::ObjectType::Car)
            .count();
        counts.extend(car_point_counts(&frame));
        if i < 20 {
            all_points.extend_from_slice(&frame.points);
        }
    }
    let fm = median(&mut frame_ms);
    println!("whole frame: median {fm:.2} ms = {:.1} frames/s", 1e3 / fm);
    println!(
        "{frames} frames: mean {:.0} points, {:.1} labels, {:.1} Car labels per frame",
        n_points as f64 / frames as f64,
        n_labels as f64 / frames as f64,
        n_cars_front as f64 / frames as f64
    );
    println!("| distance | sim cars | sim median | min | max | real median |");
    println!("|---|---|---|---|---|---|");
    for (k, (n, med, lo, hi)) in table(&counts).iter().enumerate() {
        let [a, b] = DISTANCE_BINS[k];
        println!(
            "| {a:.0}-{b:.0} m | {n} | {med:.0} | {lo} | {hi} | {:.0} |",
            REAL_MEDIAN_POINTS[k]
        );
    }
    let s = intensity_summary(&all_points);
    println!(
        "reflectance (20 frames): mean {:.3}, median {:.3}, p90 {:.3}, exactly 0: {:.1}% (real: 0.25, 0.28, 0.42, 12%)",
        s.mean,
        s.median,
        s.p90,
        100.0 * s.zero_fraction
    );
}
