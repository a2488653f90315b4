//! The index against the quadratic reference.

use super::*;
use proptest::prelude::*;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};

/// Clusters of noisy copies of random boxes, plus exact duplicates and uniform outliers.
fn clustered(
    seed: u64,
    clusters: usize,
    per: usize,
    sigma: f64,
    outliers: usize,
) -> Vec<[f64; CODE]> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let noise = Normal::new(0.0, sigma).unwrap();
    let mut out = Vec::new();
    for _ in 0..clusters {
        let base: [f64; CODE] = {
            let (cx, cy) = (rng.random_range(-30.0..30.0), rng.random_range(0.0..60.0));
            std::array::from_fn(|k| match k % 3 {
                0 => cx + rng.random_range(-2.0..2.0),
                1 => cy + rng.random_range(-1.0..1.0),
                _ => rng.random_range(-1.8..0.0),
            })
        };
        for j in 0..per {
            if j % 7 == 3 {
                out.push(base);
            } else {
                out.push(base.map(|v| v + noise.sample(&mut rng)));
            }
        }
    }
    for _ in 0..outliers {
        out.push(std::array::from_fn(|_| rng.random_range(-50.0..50.0)));
    }
    out
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(48))]
    #[test]
    fn index_matches_the_quadratic_reference(seed in 0u64..1_000_000, clusters in 0usize..6,
                                             per in 1usize..60, sigma in 0.0..0.6f64,
                                             outliers in 0usize..20, delta in 0.05..3.0f64) {
        let v = clustered(seed, clusters, per, sigma, outliers);
        let mut idx = NeighbourIndex::new();
        let mut counts = Vec::new();
        idx.count(&v, delta, &mut counts);
        let naive = neighbour_counts_naive(&v, delta);
        prop_assert_eq!(&counts, &naive);
        // The portable kernel too, where the CPU picked the AVX2 one above.
        idx.count_with(&v, delta, &mut counts, false);
        prop_assert_eq!(&counts, &naive);
    }
}

#[test]
fn pairs_at_exactly_delta_are_not_neighbours_and_self_counts() {
    let a = [0.0; CODE];
    let mut b = [0.0; CODE];
    b[0] = 1.0; // distance exactly 1
    let mut c = [0.0; CODE];
    c[0] = 0.999_999;
    let v = vec![a, b, c];
    let mut idx = NeighbourIndex::new();
    let mut counts = Vec::new();
    idx.count(&v, 1.0, &mut counts);
    assert_eq!(counts, vec![2, 2, 3]);
    assert_eq!(counts, neighbour_counts_naive(&v, 1.0));
}

#[test]
fn cell_index_is_floor() {
    for v in [
        -2.5,
        -2.0,
        -1e-300,
        -0.0,
        0.0,
        0.3,
        1.0,
        7.999_999,
        1e15 + 0.5,
        -1e15 - 0.5,
    ] {
        assert_eq!(
            cell_index(v, 1.0),
            (v.floor() as i64).clamp(-LIM, LIM),
            "{v}"
        );
    }
    assert_eq!(cell_index(f64::NEG_INFINITY, 1.0), -LIM);
    assert_eq!(cell_index(f64::INFINITY, 1.0), LIM);
    assert_eq!(cell_index(-0.75, 4.0), -3);
}

#[test]
fn far_apart_and_clamped_coordinates_still_agree() {
    let mut v = clustered(7, 3, 30, 0.1, 5);
    v.push([9.0e5; CODE]);
    v.push([-9.0e5; CODE]);
    v.push([9.0e5 - 0.1; CODE]);
    let mut idx = NeighbourIndex::new();
    let mut counts = Vec::new();
    for delta in [0.001, 0.5, 1.0, 1000.0] {
        idx.count(&v, delta, &mut counts);
        assert_eq!(counts, neighbour_counts_naive(&v, delta), "delta {delta}");
    }
    idx.count(&[], 1.0, &mut counts);
    assert!(counts.is_empty());
}
