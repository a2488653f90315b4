use super::*;
use proptest::prelude::*;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use velofcn_geom::bev_iou;

/// Points on the faces of `b` that the sensor at the origin sees (outward normal towards it), 5 cm apart with
/// 2 cm noise, from 0.4 m above the bottom to 0.1 m below the top; plus ground points under the box.
fn scan_of(b: &Box3, rng: &mut ChaCha8Rng) -> Vec<Vector3<f64>> {
    let (s, c) = b.yaw.sin_cos();
    let (u, v) = ([c, s], [-s, c]);
    let faces = [
        (u, v, b.length / 2.0, b.width),
        ([-u[0], -u[1]], v, b.length / 2.0, b.width),
        (v, u, b.width / 2.0, b.length),
        ([-v[0], -v[1]], u, b.width / 2.0, b.length),
    ];
    let bottom = b.center.z - b.height / 2.0;
    let mut pts = Vec::new();
    for (n, t, off, span) in faces {
        let fc = [b.center.x + n[0] * off, b.center.y + n[1] * off];
        if n[0] * -fc[0] + n[1] * -fc[1] <= 0.0 {
            continue;
        }
        let mut e = -span / 2.0;
        while e <= span / 2.0 {
            for k in 0..4 {
                let z = bottom + 0.4 + k as f64 * (b.height - 0.5) / 3.0;
                let noise = |r: &mut ChaCha8Rng| r.random_range(-0.02..0.02);
                pts.push(Vector3::new(
                    fc[0] + t[0] * e + noise(rng),
                    fc[1] + t[1] * e + noise(rng),
                    z,
                ));
            }
            e += 0.05;
        }
    }
    for i in 0..200 {
        let (a, w) = ((i % 20) as f64 / 19.0 - 0.5, (i / 20) as f64 / 9.0 - 0.5);
        let (dx, dy) = (a * b.length * 1.4, w * b.width * 1.4);
        pts.push(Vector3::new(
            b.center.x + c * dx - s * dy,
            b.center.y + s * dx + c * dy,
            bottom + 0.05,
        ));
    }
    pts
}

fn fitter_over(pts: &[Vector3<f64>]) -> PointFitter {
    fitter_cut_at(pts, f64::MIN)
}

/// The points with x > `x_min`, those within 5 cm of the cut marked as the map's edge column.
fn fitter_cut_at(pts: &[Vector3<f64>], x_min: f64) -> PointFitter {
    let mut f = PointFitter::default();
    pts.iter()
        .filter(|p| p.x > x_min)
        .for_each(|&p| f.push(p, p.x < x_min + 0.05, 1.0));
    f.index();
    f
}

/// A car at 8-40 m in any direction within 69 degrees of ahead, of any heading and a car's size.
fn random_car(rng: &mut ChaCha8Rng) -> Box3 {
    let (r, az) = (rng.random_range(8.0..40.0), rng.random_range(-1.2..1.2f64));
    Box3::new(
        Vector3::new(r * az.cos(), r * az.sin(), -0.9),
        rng.random_range(3.6..4.8),
        rng.random_range(1.6..1.9),
        1.5,
        rng.random_range(-3.1..3.1),
    )
}

fn fitting() -> PointFitConfig {
    PointFitConfig {
        enabled: true,
        ..Default::default()
    }
}

/// A network-like box (heading off by 8-14 degrees, centre off by 0.4-0.5 m, 0.3 m short, 0.1 m narrow)
/// around a car seen from any side at 8-40 m is refitted to BEV IoU >= 0.85 with the truth, from below 0.8.
#[test]
fn refits_a_perturbed_box_onto_the_l_shape() {
    let mut rng = ChaCha8Rng::seed_from_u64(5);
    for trial in 0..40 {
        let truth = random_car(&mut rng);
        let pts = scan_of(&truth, &mut rng);
        let mut guess = truth;
        let sign = if trial % 2 == 0 { 1.0 } else { -1.0 };
        guess.yaw += sign * rng.random_range(8.0..14.0f64).to_radians();
        let (off, dir) = (rng.random_range(0.4..0.5), rng.random_range(-3.1..3.1f64));
        guess.center.x += off * dir.cos();
        guess.center.y += off * dir.sin();
        guess.length -= 0.3;
        guess.width -= 0.1;
        let before = bev_iou(&guess, &truth);
        let fitted = fitter_over(&pts)
            .fit(&fitting(), &guess)
            .expect("enough points");
        let after = bev_iou(&fitted, &truth);
        let dyaw = wrap_angle(fitted.yaw - truth.yaw).abs().to_degrees();
        assert!(
            before < 0.8,
            "trial {trial}: the guess is already good ({before})"
        );
        assert!(
            after >= 0.85,
            "trial {trial}: IoU {before:.3} -> {after:.3}, heading off by {dyaw:.1} deg"
        );
        assert!(dyaw <= 1.5, "trial {trial}: heading off by {dyaw:.1} deg");
        assert_eq!(fitted.height, guess.height);
        assert_eq!(fitted.center.z, guess.center.z);
    }
}

/// Stopping once a pass leaves the box in place gives the box of every pass run (to 1 mm and 0.01 degrees), on
/// network-like boxes around cars from all sides; and some fits do stop early.
#[test]
fn the_fit_stops_when_a_pass_changes_nothing() {
    let mut rng = ChaCha8Rng::seed_from_u64(12);
    let cfg = PointFitConfig {
        passes: 5,
        ..fitting()
    };
    let mut early = 0;
    for _ in 0..30 {
        let truth = random_car(&mut rng);
        let mut guess = truth;
        guess.yaw += rng.random_range(-0.2..0.2);
        guess.center.x += rng.random_range(-0.4..0.4);
        guess.length -= 0.3;
        let mut f = fitter_over(&scan_of(&truth, &mut rng));
        let fitted = f.fit(&cfg, &guess).expect("enough points");
        // Every pass, no stop.
        let mut all = f.fit_once(&cfg, &guess).expect("enough points");
        let mut passes_to_settle = None;
        for k in 1..cfg.passes {
            let next = f.fit_once(&cfg, &all).expect("enough points");
            if passes_to_settle.is_none() && same_box(&next, &all) {
                passes_to_settle = Some(k + 1);
            }
            all = next;
        }
        assert!(same_box(&fitted, &all), "{fitted:?} against {all:?}");
        early += usize::from(passes_to_settle.is_some_and(|k| k < cfg.passes));
    }
    assert!(early > 0, "no fit settled before its last pass");
}

/// The gap cut: inside the faces everything; beyond a face away from the sensor, what a chain of steps of at
/// most `gap` reaches; beyond a face towards the sensor, everything.
#[test]
fn linked_keeps_what_a_chain_of_small_steps_reaches() {
    let mut tail = Vec::new();
    let v = [-2.6, -2.2, -1.9, 0.0, 1.9, 2.1, 2.3, 2.5, 3.0, 3.1];
    // The sensor between the faces (half 2): +side chain 2.1, 2.3, 2.5, then 3.0 is 0.5 away; -side: -2.2
    // is 0.2 from the face, -2.6 then 0.4 away.
    assert_eq!(linked(&v, 2.0, 0.0, 0.3, &mut tail), (-2.2, 2.5));
    // The sensor beyond the +face: that side keeps everything.
    assert_eq!(linked(&v, 2.0, 10.0, 0.3, &mut tail), (-2.2, f64::INFINITY));
    assert_eq!(
        linked(&v, 2.0, -10.0, 0.3, &mut tail),
        (f64::NEG_INFINITY, 2.5)
    );
    // Nothing beyond a face: the face.
    assert_eq!(linked(&[0.5], 1.0, 0.0, 0.3, &mut tail), (-1.0, 1.0));
}

/// A car seen broadside with another parked 0.4 m behind it, inside the gather margin (0.5 m): the box keeps
/// this car's length instead of growing into the neighbour (it does with the cut off).
#[test]
fn a_car_parked_behind_is_not_taken_for_this_ones_end() {
    let mut rng = ChaCha8Rng::seed_from_u64(8);
    let car = Box3::new(Vector3::new(0.0, 12.0, -0.9), 3.4, 1.6, 1.5, 0.0);
    let behind = Box3::new(
        Vector3::new(1.7 + 0.4 + 2.1, 12.0, -0.9),
        4.2,
        1.7,
        1.5,
        0.0,
    );
    let mut pts = scan_of(&car, &mut rng);
    pts.extend(scan_of(&behind, &mut rng));
    let mut f = fitter_over(&pts);
    let fitted = f.fit(&fitting(), &car).expect("enough points");
    assert!((fitted.length - car.length).abs() < 0.1, "{fitted:?}");
    assert!(bev_iou(&fitted, &car) > 0.9, "{fitted:?}");
    let off = PointFitConfig {
        gap: 0.0,
        ..fitting()
    };
    let grown = f.fit(&off, &car).expect("enough points");
    assert!(grown.length > car.length + 0.3, "{grown:?}");
}

/// A car's points span its box; a pedestrian's, given a car's box, do not.
#[test]
fn span_tells_a_car_from_a_person_in_a_car_box() {
    let mut rng = ChaCha8Rng::seed_from_u64(4);
    let car = Box3::new(Vector3::new(15.0, 3.0, -0.9), 4.3, 1.8, 1.5, 0.7);
    let mut f = fitter_over(&scan_of(&car, &mut rng));
    f.fit(&fitting(), &car).unwrap();
    assert!(f.span() > 0.9, "car span {}", f.span());
    let person = Box3::new(Vector3::new(15.0, 3.0, -0.9), 0.6, 0.6, 1.5, 0.0);
    let mut f = fitter_over(&scan_of(&person, &mut rng));
    f.fit(&fitting(), &car).unwrap();
    assert!(f.span() < 0.5, "person span {}", f.span());
}

#[test]
fn ground_points_do_not_move_the_box() {
    let mut rng = ChaCha8Rng::seed_from_u64(9);
    let truth = Box3::new(Vector3::new(12.0, -4.0, -0.9), 4.2, 1.8, 1.5, 0.4);
    let pts = scan_of(&truth, &mut rng);
    let above: Vec<_> = pts.iter().copied().filter(|p| p.z > -1.5).collect();
    assert!(above.len() < pts.len());
    let mut guess = truth;
    guess.yaw += 0.1;
    let a = fitter_over(&pts).fit(&fitting(), &guess).unwrap();
    let b = fitter_over(&above).fit(&fitting(), &guess).unwrap();
    assert_eq!(a, b);
}

#[test]
fn too_few_points_keep_the_network_box() {
    let b = Box3::new(Vector3::new(20.0, 0.0, -0.9), 4.0, 1.7, 1.5, 0.0);
    let pts: Vec<_> = (0..9)
        .map(|i| Vector3::new(18.0, -0.8 + 0.2 * i as f64, -0.5))
        .collect();
    assert!(fitter_over(&pts).fit(&fitting(), &b).is_none());
    let mut more = pts.clone();
    more.push(Vector3::new(18.0, 0.9, -0.5));
    assert!(fitter_over(&more).fit(&fitting(), &b).is_some());
}

/// The seen face goes onto the points; a car seen broadside (the sensor between its end faces) is centred on
/// its points along its length when they span enough of it, and kept otherwise.
#[test]
fn face_shift_follows_the_seen_face() {
    let close = |a: f64, b: f64| (a - b).abs() < 1e-12;
    let both = [false, false];
    assert!(close(face_shift(-1.5, 1.9, 30.0, 4.0, 0.8, both), -0.1));
    assert!(close(face_shift(-1.5, 1.9, -30.0, 4.0, 0.8, both), 0.5));
    assert!(close(face_shift(-1.5, 1.9, 0.3, 4.0, 0.8, both), 0.2));
    assert_eq!(face_shift(-1.5, 1.0, 0.3, 4.0, 0.8, both), 0.0);
    // An extreme that is the field of view's cut is no face.
    assert_eq!(face_shift(-1.5, 1.9, 30.0, 4.0, 0.8, [false, true]), 0.0);
    assert!(close(
        face_shift(-1.5, 1.9, -30.0, 4.0, 0.8, [false, true]),
        0.5
    ));
}

/// A car cut by the field of view (its side face from x = 3.9 m on, its rear face at x = 3.0 m gone, the points
/// at the cut in the map's edge column): the cut is not taken for the rear face, and the box stays within 0.1 m
/// of the truth along its length; without the edge marks it would be pulled 0.8 m forward.
#[test]
fn a_cut_car_is_not_pulled_onto_the_cut() {
    let mut rng = ChaCha8Rng::seed_from_u64(2);
    let truth = Box3::new(Vector3::new(5.0, -6.0, -0.9), 4.0, 1.7, 1.5, 0.0);
    let pts = scan_of(&truth, &mut rng);
    let fitted = fitter_cut_at(&pts, 3.9).fit(&fitting(), &truth).unwrap();
    assert!((fitted.center.x - truth.center.x).abs() < 0.1, "{fitted:?}");
    let unmarked: Vec<_> = pts.into_iter().filter(|p| p.x > 3.9).collect();
    let pulled = fitter_over(&unmarked).fit(&fitting(), &truth).unwrap();
    assert!(pulled.center.x - truth.center.x > 0.5, "{pulled:?}");
}

/// The size gate on (its default bounds), and the fit with `quarter_turn`.
fn gate_and_turning() -> (SizeGate, PointFitConfig) {
    let gate = SizeGate {
        enabled: true,
        ..SizeGate::default()
    };
    let turning = PointFitConfig {
        quarter_turn: true,
        ..fitting()
    };
    (gate, turning)
}

/// A network box lying across its car (turned 90 degrees, a car's length and width) fits into a box as long as
/// the car both ways, which the size gate drops: the L-shape cost cannot tell the two axes apart. With
/// `quarter_turn` the fit from the box turned back is used: it fits the car (BEV IoU >= 0.85, heading within
/// 1.5 degrees up to a half-turn), on cars seen from any side at 8-40 m (at least 25 of 30 show two faces).
#[test]
fn a_box_across_its_car_is_turned_when_the_gate_drops_its_fit() {
    let mut rng = ChaCha8Rng::seed_from_u64(21);
    let (gate, turning) = gate_and_turning();
    let mut turned = 0;
    for trial in 0..30 {
        let truth = random_car(&mut rng);
        let mut across = truth;
        across.yaw += std::f64::consts::FRAC_PI_2 + rng.random_range(-0.1..0.1);
        let mut f = fitter_over(&scan_of(&truth, &mut rng));
        // A car seen end-on shows one face, which fits either way: skipped.
        let Some(Err(dropped)) = f.fit_gated(&fitting(), &gate, &across) else {
            continue;
        };
        turned += 1;
        assert!(dropped.width > gate.max_width, "trial {trial}: {dropped:?}");
        let Some(Ok(fitted)) = f.fit_gated(&turning, &gate, &across) else {
            panic!("trial {trial}: the turned fit is not admitted");
        };
        let iou = bev_iou(&fitted, &truth);
        let dyaw = wrap_angle(2.0 * (fitted.yaw - truth.yaw))
            .abs()
            .to_degrees()
            / 2.0;
        assert!(iou >= 0.85, "trial {trial}: IoU {iou:.3}");
        assert!(dyaw <= 1.5, "trial {trial}: heading off by {dyaw:.1} deg");
    }
    assert!(
        turned >= 25,
        "only {turned} of 30 fits dropped without the turn"
    );
}

/// The turn changes nothing for a fit the gate admits, and a fit the gate drops either way comes back as the
/// first one (`Err`); without the gate nothing is dropped.
#[test]
fn the_quarter_turn_acts_only_on_fits_the_gate_drops() {
    let mut rng = ChaCha8Rng::seed_from_u64(22);
    let (gate, turning) = gate_and_turning();
    let truth = random_car(&mut rng);
    let mut f = fitter_over(&scan_of(&truth, &mut rng));
    let plain = f.fit(&fitting(), &truth).unwrap();
    assert_eq!(f.fit_gated(&turning, &gate, &truth), Some(Ok(plain)));
    // A 9 m bus: too long whichever way it is turned.
    let bus = Box3 {
        length: 9.0,
        width: 2.5,
        ..truth
    };
    let mut f = fitter_over(&scan_of(&bus, &mut rng));
    let first = f.fit(&fitting(), &bus).unwrap();
    assert_eq!(f.fit_gated(&turning, &gate, &bus), Some(Err(first)));
    let open = SizeGate::default();
    assert_eq!(f.fit_gated(&turning, &open, &bus), Some(Ok(first)));
    // Too few points: no fit.
    let mut empty = fitter_over(&[]);
    assert_eq!(empty.fit_gated(&turning, &gate, &bus), None);
}

/// Stopping the passes once a box is too long or too wide gives the verdict of every pass, and within the bounds
/// the same box: on network-like boxes around random cars, with bounds that some fits cross.
#[test]
fn stopping_at_the_bounds_keeps_the_verdict_and_the_box() {
    let mut rng = ChaCha8Rng::seed_from_u64(23);
    let cfg = PointFitConfig {
        passes: 4,
        ..fitting()
    };
    let (mut inside, mut outside) = (0, 0);
    for _ in 0..40 {
        let truth = random_car(&mut rng);
        let mut guess = truth;
        guess.yaw += rng.random_range(-0.3..0.3);
        guess.center.x += rng.random_range(-0.5..0.5);
        guess.length -= rng.random_range(0.0..0.6);
        let mut f = fitter_over(&scan_of(&truth, &mut rng));
        let (max_length, max_width) = (rng.random_range(3.8..4.6), rng.random_range(1.6..1.9));
        let all = f.fit(&cfg, &guess).unwrap();
        let early = f.fit_within(&cfg, &guess, max_length, max_width).unwrap();
        if all.length <= max_length && all.width <= max_width {
            assert_eq!(early, all);
            inside += 1;
        } else {
            assert!(
                early.length > max_length || early.width > max_width,
                "{early:?}"
            );
            outside += 1;
        }
    }
    assert!(
        inside >= 5 && outside >= 5,
        "{inside} within, {outside} beyond"
    );
}

#[test]
fn bad_settings_are_named() {
    assert!(PointFitConfig::default().validate().is_ok());
    let bad = PointFitConfig {
        yaw_step_deg: 0.0,
        ..Default::default()
    };
    let err = bad.validate().unwrap_err().to_string();
    assert!(err.contains("fit.yaw_step_deg"), "{err}");
    let bad = PointFitConfig {
        min_points: 2,
        ..Default::default()
    };
    assert!(bad.validate().is_err());
}

proptest! {
    #[test]
    fn trimmed_extent_matches_a_sort(mut v in proptest::collection::vec(-50.0f64..50.0, 1..200),
                                      trim in 0.0f64..0.25) {
        let mut sorted = v.clone();
        sorted.sort_by(f64::total_cmp);
        let lo = (trim * (v.len() - 1) as f64).round() as usize;
        let want = (sorted[lo], sorted[v.len() - 1 - lo]);
        prop_assert_eq!(trimmed_extent(&mut v, trim), want);
    }

    /// The closeness cost is invariant to a quarter turn of the heading, and zero for points on two lines.
    #[test]
    fn closeness_is_zero_on_an_l_and_quarter_turn_invariant(yaw in -3.0f64..3.0, n in 3usize..40) {
        let (s, c) = yaw.sin_cos();
        let mut l = Vec::new();
        for i in 0..n {
            let t = i as f64 * 0.1;
            l.push([c * t, s * t]);
            l.push([-s * t * 0.5, c * t * 0.5]);
        }
        let (xs, ys): (Vec<f64>, Vec<f64>) = l.iter().map(|p| (p[0], p[1])).unzip();
        let cost = |yaw: f64| closeness(false, &xs, &ys, yaw);
        prop_assert!(cost(yaw) < 1e-9);
        let q = cost(yaw + 0.3);
        prop_assert!((cost(yaw + 0.3 + std::f64::consts::FRAC_PI_2) - q).abs() < 1e-9 * (1.0 + q));
    }
}

/// The near faces of a car along x centred at (`x`, 0), its lower body's end at `x - 2` (towards the sensor at the
/// origin), its cabin's end `step` further away: a grid of points 5 cm apart on each face.
fn profile_scan(x: f64, step: f64) -> Vec<Vector3<f64>> {
    let bottom = -1.73;
    let mut pts = Vec::new();
    for i in 0..32 {
        let y = -0.8 + i as f64 * 0.05;
        for k in 0..8 {
            // lower body: 0.35-0.85 m; cabin: 0.95-1.45 m above the bottom
            pts.push(Vector3::new(x - 2.0, y, bottom + 0.35 + k as f64 * 0.07));
            pts.push(Vector3::new(
                x - 2.0 + step,
                y,
                bottom + 0.95 + k as f64 * 0.07,
            ));
        }
    }
    pts
}

#[test]
fn the_end_step_is_the_distance_from_the_near_face_to_the_cabin() {
    let cfg = PointFitConfig::default();
    // margin 0.25, high 0.72, 3 high points
    let profile = crate::ProfileConfig::default();
    for step in [0.3, 1.2] {
        let f = fitter_over(&profile_scan(15.0, step));
        // Either way the box is turned, the axis and the side the sensor lies on are the same.
        for yaw in [0.0, std::f64::consts::PI, 0.05] {
            let b = Box3::new(Vector3::new(15.0, 0.0, -1.73 + 0.75), 4.0, 1.7, 1.5, yaw);
            let got = f.end_step(&cfg, &profile, &b).unwrap();
            assert!((got - step).abs() < 0.12, "step {step} yaw {yaw}: {got}");
        }
    }
    // A box where there are no points: no step.
    let f = fitter_over(&profile_scan(15.0, 0.3));
    let b = Box3::new(Vector3::new(-15.0, 0.0, -0.98), 4.0, 1.7, 1.5, 0.0);
    assert_eq!(f.end_step(&cfg, &profile, &b), None, "no points there");
    // Too few high points (or points): no step.
    let low: Vec<_> = profile_scan(15.0, 0.3)
        .into_iter()
        .filter(|p| p.z < -1.73 + 1.0)
        .collect();
    let f = fitter_over(&low);
    let b = Box3::new(Vector3::new(15.0, 0.0, -0.98), 4.0, 1.7, 1.5, 0.0);
    assert_eq!(f.end_step(&cfg, &profile, &b), None);
}
