#![allow(dead_code)]
//! Scenes built from boxes, and the "perfect network" maps made from them by the project's one label maker,
//! `velofcn_geom::fill_targets`.

use nalgebra::Vector3;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use velofcn_geom::{Box3, CellLabel, PointMap, Projector, ProjectorConfig, fill_targets};

/// Points on the faces of `b`, 2 cm inside it, on a `step` grid (the projector keeps the nearest per cell, so the
/// hidden faces drop out as they would in a scan).
pub fn surface_points(b: &Box3, step: f64, out: &mut Vec<[f32; 4]>) {
    let r = b.rotation();
    let half = [
        b.length / 2.0 - 0.02,
        b.width / 2.0 - 0.02,
        b.height / 2.0 - 0.02,
    ];
    for axis in 0..3 {
        let (u, v) = ((axis + 1) % 3, (axis + 2) % 3);
        let (nu, nv) = (
            (2.0 * half[u] / step).ceil() as i32,
            (2.0 * half[v] / step).ceil() as i32,
        );
        for sign in [-1.0, 1.0] {
            for i in 0..=nu {
                for j in 0..=nv {
                    let mut q = [0.0; 3];
                    q[axis] = sign * half[axis];
                    q[u] = -half[u] + 2.0 * half[u] * i as f64 / nu.max(1) as f64;
                    q[v] = -half[v] + 2.0 * half[v] * j as f64 / nv.max(1) as f64;
                    let p = b.center + r * Vector3::new(q[0], q[1], q[2]);
                    out.push([p.x as f32, p.y as f32, p.z as f32, 0.4]);
                }
            }
        }
    }
}

/// A flat ground at z = -1.73 m (the HDL-64E's mounting height) from 3 to 60 m ahead.
pub fn ground_points(out: &mut Vec<[f32; 4]>) {
    let mut x = 3.0f32;
    while x < 60.0 {
        let mut y = -50.0f32;
        while y < 50.0 {
            out.push([x, y, -1.73, 0.1]);
            y += 0.15;
        }
        x += 0.1 + x * 0.004;
    }
}

/// `n` cars at random places in the front view that do not overlap (BEV IoU 0, 1 m apart).
pub fn random_cars(seed: u64, n: usize) -> Vec<Box3> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut cars: Vec<Box3> = Vec::new();
    let mut tries = 0;
    while cars.len() < n && tries < 10_000 {
        tries += 1;
        let x = rng.random_range(6.0..45.0);
        let y = rng.random_range(-0.8 * x..0.8 * x);
        let (l, w, h) = (
            rng.random_range(3.6..4.8),
            rng.random_range(1.6..1.9),
            rng.random_range(1.4..1.6),
        );
        let b = Box3::new(
            Vector3::new(x, y, -1.72 + h / 2.0),
            l,
            w,
            h,
            rng.random_range(-3.1..3.1),
        );
        let far = cars
            .iter()
            .all(|c| (c.center - b.center).xy().norm() > (c.length + b.length) / 2.0 + 1.0);
        if far {
            cars.push(b);
        }
    }
    cars
}

/// The maps a perfect network would output for a scan: one-hot objectness from the labels (vehicle where the
/// label is Vehicle) and the box targets.
pub struct PerfectMaps {
    pub map: PointMap,
    pub objectness: Vec<f32>,
    pub boxes: Vec<f32>,
    pub labels: Vec<CellLabel>,
    pub owner: Vec<u32>,
}

pub fn perfect_maps(
    proj: &Projector,
    points: &[[f32; 4]],
    cars: &[Box3],
    ignored: &[Box3],
) -> PerfectMaps {
    let (map, _) = proj.project(points);
    let n = map.rows * map.cols;
    let mut labels = vec![CellLabel::Empty; n];
    let mut boxes = vec![0.0; 24 * n];
    let mut owner = vec![0; n];
    fill_targets(
        map.view(),
        cars,
        ignored,
        &mut labels,
        &mut boxes,
        &mut owner,
    )
    .unwrap();
    let mut objectness = vec![0.0; 2 * n];
    for (k, l) in labels.iter().enumerate() {
        let v = if *l == CellLabel::Vehicle { 1.0 } else { 0.0 };
        objectness[k] = 1.0 - v;
        objectness[n + k] = v;
    }
    PerfectMaps {
        map,
        objectness,
        boxes,
        labels,
        owner,
    }
}

pub fn default_projector() -> Projector {
    Projector::new(ProjectorConfig::default()).unwrap()
}

/// Vehicle cells per car.
pub fn points_per_car(m: &PerfectMaps, cars: usize) -> Vec<usize> {
    let mut c = vec![0; cars];
    for (l, o) in m.labels.iter().zip(&m.owner) {
        if *l == CellLabel::Vehicle {
            c[*o as usize] += 1;
        }
    }
    c
}

/// Matches detections to ground truth one to one (greedy on BEV IoU, highest first). Returns, per truth, the
/// matched detection and its IoU, and the number of unmatched detections.
pub fn match_bev(
    truth: &[Box3],
    dets: &[Box3],
    min_iou: f64,
) -> (Vec<Option<(usize, f64)>>, usize) {
    let mut pairs = Vec::new();
    for (i, t) in truth.iter().enumerate() {
        for (j, d) in dets.iter().enumerate() {
            let iou = velofcn_geom::bev_iou(t, d);
            if iou >= min_iou {
                pairs.push((iou, i, j));
            }
        }
    }
    pairs.sort_by(|a, b| b.0.total_cmp(&a.0));
    let mut m = vec![None; truth.len()];
    let mut used = vec![false; dets.len()];
    for (iou, i, j) in pairs {
        if m[i].is_none() && !used[j] {
            m[i] = Some((j, iou));
            used[j] = true;
        }
    }
    (m, used.iter().filter(|u| !**u).count())
}

/// The boxes `det` finds in the perfect maps `m`.
pub fn detect_boxes(det: &mut velofcn_detector::Detector, m: &PerfectMaps) -> Vec<Box3> {
    det.detect(m.map.view(), &m.objectness, &m.boxes)
        .unwrap()
        .iter()
        .map(|d| d.bbox)
        .collect()
}
