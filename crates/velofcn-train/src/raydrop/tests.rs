use super::*;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use std::path::Path;
use velofcn_geom::ProjectorConfig;

fn sim_map(projector: &Projector) -> Vec<f32> {
    let scan = velofcn_sim::Simulator::new(velofcn_sim::SimConfig::default(), 4)
        .unwrap()
        .frame(0)
        .points;
    projector.project(&scan).0.data
}

fn filled(map: &[f32], n: usize) -> usize {
    map[Plane::Mask.index() * n..][..n]
        .iter()
        .filter(|&&m| m != 0.0)
        .count()
}

fn fixtures() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../velofcn-kitti/tests/fixtures/training")
}

#[test]
fn off_or_zero_changes_nothing() {
    let pr = Projector::new(ProjectorConfig::default()).unwrap();
    let map = sim_map(&pr);
    let mut rng = ChaCha8Rng::seed_from_u64(1);
    let off = RayDrop::new(RayDropConfig::default(), &pr).unwrap();
    let mut m = map.clone();
    assert_eq!(off.apply(&mut m, &mut rng), 0);
    assert_eq!(m, map);
    let zero = RayDropConfig {
        enabled: true,
        max_cell_drop: 0.0,
        range_noise_sd: 0.0,
        row_bias_sd: 0.0,
        ..RayDropConfig::default()
    };
    let mut m = map.clone();
    assert_eq!(RayDrop::new(zero, &pr).unwrap().apply(&mut m, &mut rng), 0);
    assert_eq!(m, map);
}

#[test]
fn dropped_cells_are_empty_in_every_plane_and_kept_points_stay_on_their_ray() {
    let pr = Projector::new(ProjectorConfig::default()).unwrap();
    let n = pr.rows() * pr.cols();
    let map = sim_map(&pr);
    let cfg = RayDropConfig {
        enabled: true,
        max_cell_drop: 0.5,
        range_noise_sd: 0.05,
        ..RayDropConfig::default()
    };
    let rd = RayDrop::new(cfg, &pr).unwrap();
    let mut m = map.clone();
    let dropped = rd.apply(&mut m, &mut ChaCha8Rng::seed_from_u64(3));
    assert_eq!(filled(&m, n), filled(&map, n) - dropped);
    assert!(dropped * 2 <= filled(&map, n) + 200, "{dropped}");
    for k in 0..n {
        let at = |p: Plane, v: &[f32]| v[p.index() * n + k];
        if at(Plane::Mask, &m) == 0.0 {
            assert!(Plane::ALL.iter().all(|&p| at(p, &m) == 0.0), "cell {k}");
            continue;
        }
        // Same direction, range within 0.5 m, d consistent with x and y.
        let (a, b) = (
            [at(Plane::X, &map), at(Plane::Y, &map), at(Plane::Z, &map)],
            [at(Plane::X, &m), at(Plane::Y, &m), at(Plane::Z, &m)],
        );
        let (ra, rb) = (
            a.iter().map(|v| v * v).sum::<f32>().sqrt(),
            b.iter().map(|v| v * v).sum::<f32>().sqrt(),
        );
        let cos = a.iter().zip(&b).map(|(p, q)| p * q).sum::<f32>() / (ra * rb);
        assert!(
            cos > 0.99999 && (ra - rb).abs() < 0.5,
            "cell {k}: {a:?} -> {b:?}"
        );
        assert!((at(Plane::D, &m) - b[0].hypot(b[1])).abs() < 1e-4);
    }
    // The same draw gives the same map.
    let mut again = map.clone();
    rd.apply(&mut again, &mut ChaCha8Rng::seed_from_u64(3));
    assert_eq!(again, m);
}

#[test]
fn real_scans_lend_their_holes() {
    let pr = Projector::new(ProjectorConfig::default()).unwrap();
    let n = pr.rows() * pr.cols();
    let cfg = RayDropConfig {
        enabled: true,
        max_cell_drop: 0.0,
        real_masks: Some(fixtures()),
        real_fraction: 1.0,
        range_noise_sd: 0.0,
        row_bias_sd: 0.0,
    };
    let rd = RayDrop::new(cfg, &pr).unwrap();
    assert_eq!(rd.real_masks(), 2);
    let map = sim_map(&pr);
    let mut m = map.clone();
    let dropped = rd.apply(&mut m, &mut ChaCha8Rng::seed_from_u64(5));
    // Real scans miss a good part of the front view: some of the simulated cells go, not all.
    assert!(dropped > n / 20 && dropped < filled(&map, n), "{dropped}");
    let missing = RayDropConfig {
        enabled: true,
        real_masks: Some("/nonexistent/scans".into()),
        ..RayDropConfig::default()
    };
    let e = RayDrop::new(missing, &pr).unwrap_err().to_string();
    assert!(e.contains("/nonexistent/scans"), "{e}");
    let bad = RayDropConfig {
        max_cell_drop: 1.5,
        ..RayDropConfig::default()
    };
    assert!(
        RayDrop::new(bad, &pr)
            .unwrap_err()
            .to_string()
            .contains("raydrop.max_cell_drop")
    );
}
