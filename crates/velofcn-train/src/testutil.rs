//! Test helpers: a tiny network and map, and a minimal ray-cast scene (flat ground plus boxes) for tests that
//! must not depend on the simulator's realism.

use nalgebra::Vector3;
use velofcn_fcn::{ConvSpec, FcnConfig};
use velofcn_geom::{Box3, ProjectorConfig};

use crate::sample::{GroundTruth, TrainFrame};
use crate::trainer::TrainConfig;

/// A 16 x 64 front view over the usual 90 x 27.2 degrees.
pub fn tiny_projector() -> ProjectorConfig {
    ProjectorConfig {
        delta_theta_deg: 90.0 / 64.0,
        delta_phi_deg: 27.2 / 16.0,
        rows: 16,
        cols: 64,
        ..ProjectorConfig::default()
    }
}

/// The default architecture with narrow layers.
pub fn tiny_model() -> FcnConfig {
    let d = FcnConfig::default();
    let w = |s: ConvSpec, c: usize| ConvSpec {
        out_channels: c,
        ..s
    };
    FcnConfig {
        conv1: w(d.conv1, 6),
        conv2: w(d.conv2, 8),
        conv3: w(d.conv3, 8),
        deconv4: w(d.deconv4, 8),
        deconv5a: w(d.deconv5a, 6),
        deconv5b: w(d.deconv5b, 6),
        ..d
    }
}

/// A tiny training config.
pub fn tiny_config() -> TrainConfig {
    TrainConfig {
        model: tiny_model(),
        projector: tiny_projector(),
        batch: 2,
        steps: 50,
        ..TrainConfig::default()
    }
}

/// Casts one ray per cell centre of `proj` (plus `sub` x `sub` sub-rays) against the ground `z = -1.7` and
/// `boxes`, nearest hit wins.
pub fn cast_scene(proj: &ProjectorConfig, sub: usize, boxes: &[Box3]) -> Vec<[f32; 4]> {
    let mut pts = Vec::new();
    let (t0, p0) = (proj.azimuth_fov_deg[1], proj.elevation_range_deg[1]);
    for r in 0..proj.rows * sub {
        for c in 0..proj.cols * sub {
            let el = (p0 - (r as f64 + 0.5) * proj.delta_phi_deg / sub as f64).to_radians();
            let az = (t0 - (c as f64 + 0.5) * proj.delta_theta_deg / sub as f64).to_radians();
            let d = Vector3::new(el.cos() * az.cos(), el.cos() * az.sin(), el.sin());
            let mut best = if d.z < -1e-6 {
                -1.7 / d.z
            } else {
                f64::INFINITY
            };
            best = best.min(80.0);
            for b in boxes {
                if let Some(t) = ray_box(&d, b) {
                    best = best.min(t);
                }
            }
            if best < 80.0 {
                let p = d * best;
                pts.push([p.x as f32, p.y as f32, p.z as f32, 0.5]);
            }
        }
    }
    pts
}

/// Slab intersection of the ray `t d` (t > 0) with an upright box; shrunk a hair so hits lie inside.
fn ray_box(d: &Vector3<f64>, b: &Box3) -> Option<f64> {
    let rt = b.rotation().transpose();
    let o = rt * (-b.center);
    let dl = rt * d;
    let half = [
        b.length / 2.0 - 1e-6,
        b.width / 2.0 - 1e-6,
        b.height / 2.0 - 1e-6,
    ];
    let (mut tmin, mut tmax) = (0.0f64, f64::INFINITY);
    for i in 0..3 {
        if dl[i].abs() < 1e-12 {
            if o[i].abs() > half[i] {
                return None;
            }
        } else {
            let (a, c) = ((-half[i] - o[i]) / dl[i], (half[i] - o[i]) / dl[i]);
            tmin = tmin.max(a.min(c));
            tmax = tmax.min(a.max(c));
        }
    }
    (tmin <= tmax && tmin > 0.0).then_some(tmin)
}

/// Frame `i` of a toy set: one to three cars and sometimes a van at varying places.
pub fn toy_frame(proj: &ProjectorConfig, i: usize) -> TrainFrame {
    let f = i as f64;
    let car = |x: f64, y: f64, yaw: f64| Box3::new(Vector3::new(x, y, -0.9), 4.2, 1.8, 1.5, yaw);
    let mut cars = vec![car(8.0 + (f * 3.7) % 12.0, -3.0 + (f * 1.3) % 6.0, f * 0.7)];
    if i.is_multiple_of(2) {
        cars.push(car(
            15.0 + (f * 2.1) % 10.0,
            4.0 + (f * 0.9) % 3.0,
            -f * 0.4,
        ));
    }
    let ignored = if i.is_multiple_of(3) {
        vec![Box3::new(
            Vector3::new(20.0, -6.0, -0.7),
            5.0,
            2.0,
            2.0,
            0.1,
        )]
    } else {
        vec![]
    };
    let all: Vec<Box3> = cars.iter().chain(&ignored).copied().collect();
    TrainFrame {
        points: cast_scene(proj, 2, &all),
        truth: GroundTruth {
            cars,
            ignored,
            labelled: None,
        },
    }
}
