//! Bench binary: the projection of eq. (1) of a full 360-degree HDL-64E-like turn (64 rings x 2083 azimuth
//! steps, ~133k points) into the default 64 x 512 front view, median over the runs.
//!
//! `cargo bench -p velofcn-geom --bench project -- [runs]`

use std::time::Instant;
use velofcn_geom::{PLANES, Projector, ProjectorConfig};

fn main() {
    let runs: usize = std::env::args()
        .skip(1)
        .find_map(|a| a.parse().ok())
        .unwrap_or(200);
    let mut points = Vec::new();
    for ring in 0..64 {
        let phi = (-24.8 + 26.8 * ring as f64 / 63.0).to_radians();
        for step in 0..2083 {
            let theta = (step as f64 / 2083.0) * std::f64::consts::TAU - std::f64::consts::PI;
            // Ground-like ranges below the horizon, walls at 10-60 m above it.
            let r = if phi < 0.0 {
                (1.73 / (-phi).tan()).min(80.0)
            } else {
                10.0 + 50.0 * ((step * 7 + ring * 13) % 97) as f64 / 97.0
            };
            let (h, z) = (r * phi.cos(), r * phi.sin());
            points.push([
                (h * theta.cos()) as f32,
                (h * theta.sin()) as f32,
                z as f32,
                0.5,
            ]);
        }
    }
    let proj = Projector::new(ProjectorConfig::default()).expect("default config");
    let mut out = vec![0.0f32; PLANES * proj.rows() * proj.cols()];
    let mut ms = Vec::with_capacity(runs);
    let mut kept = 0;
    for _ in 0..runs {
        let t = Instant::now();
        kept = proj.project_into(&points, &mut out).expect("sized").kept;
        ms.push(t.elapsed().as_secs_f64() * 1e3);
    }
    ms.sort_by(f64::total_cmp);
    println!(
        "project_into: {} points -> {kept} cells, median {:.3} ms, p90 {:.3} ms over {runs} runs",
        points.len(),
        ms[runs / 2],
        ms[runs * 9 / 10]
    );
}
