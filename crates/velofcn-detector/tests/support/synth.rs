#![allow(dead_code)]
//! Synthetic candidate sets for benchmarks and tests: clusters of noisy candidates around car boxes, with their
//! points on the boxes' visible surfaces, plus uniform outliers.

use nalgebra::Vector3;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};
use velofcn_detector::Candidate;
use velofcn_geom::Box3;

/// `cars` non-overlapping cars on a grid 10 m apart, `per_car` candidates each with Gaussian noise `sigma` on
/// every corner coordinate, and `outliers` candidates with random corners. Returns the cars and the candidates.
pub fn clustered_candidates(
    seed: u64,
    cars: usize,
    per_car: usize,
    sigma: f64,
    outliers: usize,
) -> (Vec<Box3>, Vec<Candidate>) {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let noise = Normal::new(0.0, sigma.max(0.0)).unwrap();
    let side = (cars as f64).sqrt().ceil().max(1.0) as usize;
    let mut boxes = Vec::with_capacity(cars);
    let mut out = Vec::with_capacity(cars * per_car + outliers);
    for c in 0..cars {
        let (gx, gy) = ((c / side) as f64, (c % side) as f64);
        let b = Box3::new(
            Vector3::new(5.0 + 10.0 * gx, -5.0 * side as f64 + 10.0 * gy, -0.9),
            rng.random_range(3.5..5.0),
            rng.random_range(1.6..2.0),
            rng.random_range(1.4..1.7),
            rng.random_range(-3.1..3.1),
        );
        let truth = b.corners();
        for _ in 0..per_car {
            // A point inside the box, near its surface.
            let (u, v, w): (f64, f64, f64) = (
                rng.random_range(-0.48..0.48),
                rng.random_range(-0.48..0.48),
                rng.random_range(-0.48..0.48),
            );
            let p = b.center + b.rotation() * Vector3::new(u * b.length, v * b.width, w * b.height);
            let mut corners = [0.0; 24];
            for (i, t) in truth.iter().enumerate() {
                for a in 0..3 {
                    corners[3 * i + a] = t[a] + noise.sample(&mut rng);
                }
            }
            out.push(Candidate {
                cell: out.len() as u32,
                point: p,
                objectness: 0.9,
                flip: 0.5,
                corners,
                score: 0,
            });
        }
        boxes.push(b);
    }
    let extent = 10.0 * side as f64;
    for _ in 0..outliers {
        let p = Vector3::new(
            rng.random_range(0.0..extent),
            rng.random_range(-extent / 2.0..extent / 2.0),
            rng.random_range(-2.0..1.0),
        );
        let corners = std::array::from_fn(|k| p[k % 3] + rng.random_range(-3.0..3.0));
        out.push(Candidate {
            cell: out.len() as u32,
            point: p,
            objectness: 0.6,
            flip: 0.5,
            corners,
            score: 0,
        });
    }
    (boxes, out)
}
