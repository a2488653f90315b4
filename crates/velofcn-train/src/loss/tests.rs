use super::*;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// 2 x 4 map: cells 0-2 car A (n = 3), cell 3 car B (n = 1), cells 4-5 background, 6 ignored, 7 empty.
fn hand_made() -> Sample {
    let mut s = Sample::new(2, 4);
    use CellLabel::*;
    s.labels.copy_from_slice(&[
        Vehicle, Vehicle, Vehicle, Vehicle, Background, Background, Ignore, Empty,
    ]);
    s.owner
        .copy_from_slice(&[0, 0, 0, 1, u32::MAX, u32::MAX, u32::MAX, u32::MAX]);
    s.cells_per_car = vec![3, 1];
    s.stats = velofcn_geom::TargetStats {
        vehicle: 4,
        background: 2,
        ignored: 1,
    };
    s
}

#[test]
fn weights_match_w1_and_w2_by_hand() {
    let s = hand_made();
    let (k, n_bar) = (4.0, 2.0);
    // w1 = k |V| / (|P| - |V|) = 4 * 4 / 2 = 8 for background; w2 = n_bar / n(p): 2/3 for A, 2 for B.
    assert_eq!(
        cell_weights(CellLabel::Background, 0, n_bar, k, 4, 2),
        (8.0, 1.0)
    );
    let (wa, wa2) = cell_weights(CellLabel::Vehicle, 3, n_bar, k, 4, 2);
    assert!((wa - 2.0 / 3.0).abs() < 1e-15 && (wa2 - 2.0 / 3.0).abs() < 1e-15);
    assert_eq!(
        cell_weights(CellLabel::Vehicle, 1, n_bar, k, 4, 2),
        (2.0, 2.0)
    );
    assert_eq!(
        cell_weights(CellLabel::Ignore, 0, n_bar, k, 4, 2),
        (0.0, 0.0)
    );
    assert_eq!(
        cell_weights(CellLabel::Empty, 0, n_bar, k, 4, 2),
        (0.0, 0.0)
    );

    // Zero logits: every L_obj is ln 2. Box outputs 1, targets 0: every L_box is 24.
    let cfg = LossConfig {
        k,
        w_box: 0.5,
        w2_max: 0.0,
        w_heading: 1.0,
    };
    let logits = vec![0.0; 16];
    let boxes = vec![1.0; 24 * 8];
    let (mut gl, mut gb) = (vec![9.0; 16], vec![9.0; 24 * 8]);
    let p = Loss { cfg, n_bar }
        .frame(&s, &logits, &boxes, &mut gl, &mut gb, 1.0)
        .unwrap();
    let ln2 = std::f64::consts::LN_2;
    assert!(
        (p.obj - ln2 * (3.0 * 2.0 / 3.0 + 2.0 + 2.0 * 8.0)).abs() < 1e-9,
        "{p:?}"
    );
    assert!(
        (p.boxes - 0.5 * (3.0 * 2.0 / 3.0 * 24.0 + 2.0 * 24.0)).abs() < 1e-9,
        "{p:?}"
    );
    // Ignored and empty cells get no gradient, background no box gradient.
    for c in [6, 7] {
        assert_eq!((gl[c], gl[8 + c]), (0.0, 0.0));
    }
    for j in 0..24 {
        for c in 4..8 {
            assert_eq!(gb[j * 8 + c], 0.0);
        }
        assert!((gb[j * 8 + 3] - 2.0 * 0.5 * 2.0).abs() < 1e-6);
    }
    // A car cell pushes its vehicle logit up, a background cell pushes it down.
    assert!(gl[8] < 0.0 && gl[8 + 4] > 0.0);
}

#[test]
fn w2_max_clips_only_small_cars() {
    // n_bar = 2: car A (3 cells) has w2 = 2/3, car B (1 cell) has w2 = 2; a bound of 1 clips only B.
    let s = hand_made();
    let (logits, boxes) = (vec![0.0; 16], vec![1.0; 24 * 8]);
    let loss = |w2_max| {
        let cfg = LossConfig {
            k: 4.0,
            w_box: 0.5,
            w2_max,
            w_heading: 1.0,
        };
        let (mut gl, mut gb) = (vec![0.0; 16], vec![0.0; 24 * 8]);
        let p = Loss { cfg, n_bar: 2.0 }
            .frame(&s, &logits, &boxes, &mut gl, &mut gb, 1.0)
            .unwrap();
        (p, gb[3], gb[0])
    };
    let (free, gb_b, gb_a) = loss(0.0);
    let (clipped, gb_b_clip, gb_a_clip) = loss(1.0);
    let ln2 = std::f64::consts::LN_2;
    assert!((free.obj - clipped.obj - ln2 * (2.0 - 1.0)).abs() < 1e-9);
    assert!((free.boxes - clipped.boxes - 0.5 * 24.0 * (2.0 - 1.0)).abs() < 1e-9);
    assert!((gb_b - 2.0 * gb_b_clip).abs() < 1e-6 && gb_a == gb_a_clip);
}

#[test]
fn no_vehicle_means_no_background_weight() {
    let mut s = hand_made();
    s.labels.iter_mut().for_each(|l| {
        if *l == CellLabel::Vehicle {
            *l = CellLabel::Background
        }
    });
    s.owner.fill(u32::MAX);
    s.stats = velofcn_geom::TargetStats {
        vehicle: 0,
        background: 6,
        ignored: 1,
    };
    let (mut gl, mut gb) = (vec![0.0; 16], vec![0.0; 24 * 8]);
    let p = Loss {
        cfg: LossConfig::default(),
        n_bar: 2.0,
    }
    .frame(&s, &[0.3; 16], &[0.0; 192], &mut gl, &mut gb, 1.0)
    .unwrap();
    assert_eq!(p.total(), 0.0);
}

#[test]
fn gradient_matches_finite_differences() {
    gradient_fd(24);
}

#[test]
fn gradient_with_the_front_rear_head_matches_finite_differences() {
    gradient_fd(26);
}

#[test]
fn the_front_rear_loss_follows_the_flip_of_each_car() {
    // Zero head logits: ln 2 per car cell, weighted by w2 (2/3 for A's 3 cells, 2 for B's one).
    let mut s = hand_made();
    s.flipped = vec![true, false];
    let cfg = LossConfig {
        w_heading: 0.5,
        ..LossConfig::default()
    };
    let (mut gl, mut gb) = (vec![0.0; 16], vec![0.0; 26 * 8]);
    let p = Loss { cfg, n_bar: 2.0 }
        .frame(&s, &[0.0; 16], &[0.0; 26 * 8], &mut gl, &mut gb, 1.0)
        .unwrap();
    let ln2 = std::f64::consts::LN_2;
    assert!((p.heading - 0.5 * ln2 * (3.0 * 2.0 / 3.0 + 2.0)).abs() < 1e-9);
    // Car A (flipped) pushes channel 25 up, car B channel 24; other cells get no head gradient.
    assert!(gb[25 * 8] < 0.0 && gb[24 * 8] > 0.0);
    assert!(gb[24 * 8 + 3] < 0.0 && gb[25 * 8 + 3] > 0.0);
    for c in 4..8 {
        assert_eq!((gb[24 * 8 + c], gb[25 * 8 + c]), (0.0, 0.0));
    }
    // The 24-channel output has no head loss.
    let mut gb24 = vec![0.0; 24 * 8];
    let p24 = Loss { cfg, n_bar: 2.0 }
        .frame(&s, &[0.0; 16], &[0.0; 24 * 8], &mut gl, &mut gb24, 1.0)
        .unwrap();
    assert_eq!(p24.heading, 0.0);
    assert_eq!(p24.obj, p.obj);
}

fn gradient_fd(channels: usize) {
    let mut s = hand_made();
    s.flipped = vec![true, false];
    let cfg = LossConfig {
        k: 4.0,
        w_box: 0.3,
        w2_max: 0.0,
        w_heading: 1.0,
    };
    let mut rng = ChaCha8Rng::seed_from_u64(1);
    let logits: Vec<f32> = (0..16).map(|_| rng.random_range(-3.0..3.0)).collect();
    s.boxes
        .iter_mut()
        .for_each(|b| *b = rng.random_range(-2.0..2.0));
    let boxes: Vec<f32> = (0..channels * 8)
        .map(|_| rng.random_range(-2.0..2.0))
        .collect();
    let scale = 0.5;
    let (mut gl, mut gb) = (vec![0.0; 16], vec![0.0; channels * 8]);
    Loss { cfg, n_bar: 2.5 }
        .frame(&s, &logits, &boxes, &mut gl, &mut gb, scale)
        .unwrap();
    let loss = |l: &[f32], b: &[f32]| {
        let (mut a, mut c) = (vec![0.0; 16], vec![0.0; channels * 8]);
        scale
            * Loss { cfg, n_bar: 2.5 }
                .frame(&s, l, b, &mut a, &mut c, 1.0)
                .unwrap()
                .total()
    };
    let h = 1e-2f32;
    // Central differences over every logit (which = 0) and every box value (which = 1).
    for (which, grad) in [(0, &gl), (1, &gb)] {
        for (i, &g) in grad.iter().enumerate() {
            let (mut up, mut dn) = (
                [logits.clone(), boxes.clone()],
                [logits.clone(), boxes.clone()],
            );
            up[which][i] += h;
            dn[which][i] -= h;
            let step = up[which][i] as f64 - dn[which][i] as f64;
            let fd = (loss(&up[0], &up[1]) - loss(&dn[0], &dn[1])) / step;
            assert!(
                (fd - g as f64).abs() < 1e-3 * (1.0 + fd.abs()),
                "{} {i}: fd {fd} vs {g}",
                ["logit", "box"][which]
            );
        }
    }
}
