use super::*;
use rand::SeedableRng;

fn straight_road(hw: f64) -> Road {
    Road {
        origin: [0.0, 3.0],
        dir: [0.1f64.cos(), 0.1f64.sin()],
        half_width: hw,
        lane_width: 3.5,
    }
}

fn slot_box(s: &Slot, grow: f64) -> Box3 {
    let [l, w, h] = s.model.as_ref().expect("rows carry their models").size;
    let c = nalgebra::Vector3::new(s.pos[0], s.pos[1], 0.0);
    Box3::new(c, l + 2.0 * grow, w + 2.0 * grow, h, s.yaw)
}

#[test]
fn parked_rows_are_dense_and_their_cars_do_not_overlap() {
    let mut sc = SceneConfig {
        parked_occupancy: [1.0, 1.0],
        double_parked_probability: 0.0,
        ..SceneConfig::default()
    };
    let road = straight_road(7.0);
    for seed in 0..20 {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let row = if seed % 2 == 0 {
            Row::Parallel
        } else {
            Row::Angled(0.7 + 0.04 * seed as f64)
        };
        let side = if seed % 4 < 2 { 1.0 } else { -1.0 };
        let slots = parked_row(&mut rng, &sc, &road, side, row, 7.0);
        assert!(slots.len() > 15, "seed {seed}: {} cars", slots.len());
        for (i, a) in slots.iter().enumerate() {
            // Inside the parking lane, on its side of the road.
            let (_, across) = road.local(a.pos[0], a.pos[1]);
            assert!(across * side > 7.0 - row.lane_width() && across * side < 7.0);
            for b in &slots[i + 1..] {
                // Even grown by their clearances the boxes stay apart, so the placer keeps every car.
                let (ba, bb) = (slot_box(a, a.margin), slot_box(b, b.margin));
                assert!(
                    bev_intersection_area(&ba, &bb) == 0.0,
                    "seed {seed} car {i}"
                );
            }
        }
        if row == Row::Parallel {
            for pair in slots.windows(2) {
                let (a0, _) = road.local(pair[0].pos[0], pair[0].pos[1]);
                let (a1, _) = road.local(pair[1].pos[0], pair[1].pos[1]);
                let half = |s: &Slot| s.model.as_ref().unwrap().size[0] / 2.0;
                let gap = a1 - a0 - half(&pair[0]) - half(&pair[1]);
                assert!((0.49..=1.51).contains(&gap), "seed {seed}: gap {gap}");
            }
        }
    }
    // Double parking puts a second car beside a parked one.
    sc.double_parked_probability = 1.0;
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    let slots = parked_row(&mut rng, &sc, &road, -1.0, Row::Parallel, 7.0);
    let doubled = slots.iter().filter(|s| s.margin > 0.15).count();
    assert!(doubled * 2 == slots.len(), "{doubled} of {}", slots.len());
}

#[test]
fn generated_streets_are_deterministic_with_rows_kerbs_and_near_scenery() {
    let cfg = SimConfig::default();
    let sc = &cfg.scene;
    let world = |seed| generate(&cfg, &mut ChaCha8Rng::seed_from_u64(seed));
    assert_eq!(world(9), world(9));
    assert_ne!(world(9), world(10));
    let (mut lined, mut hedges, mut fences, mut scenery, mut near) = (0, 0, 0, 0, 0);
    for seed in 0..40 {
        let w = world(seed);
        for k in w.ground.kerb {
            assert!(k == 0.0 || (sc.kerb_height[0]..=sc.kerb_height[1]).contains(&k));
        }
        let road = w.ground.road;
        // A side with at least six parked cars within 40 m, nose to tail.
        for side in [-1.0, 1.0] {
            let parked = w
                .actors
                .iter()
                .filter(|a| a.model.kind.is_some() && a.speed == 0.0)
                .filter(|a| {
                    let (along, across) = road.local(a.pos[0], a.pos[1]);
                    along.abs() < 40.0 && across * side > road.half_width - 2.6
                })
                .count();
            lined += usize::from(parked >= 6);
        }
        for a in w.actors.iter().filter(|a| a.model.kind.is_none()) {
            scenery += 1;
            near += usize::from(a.pos[0].hypot(a.pos[1]) <= sc.scenery_range);
            assert!(a.pos[0].hypot(a.pos[1]) < 1.5 * sc.scenery_range);
            let ellipsoids = a
                .model
                .parts
                .iter()
                .filter(|p| matches!(p.shape, crate::shape::Shape::Ellipsoid { .. }))
                .count();
            hedges += usize::from(ellipsoids == a.model.parts.len() && ellipsoids > 4);
            fences += usize::from(a.model.size[1] < 0.11 && a.model.parts.len() > 2);
        }
    }
    assert!(
        lined >= 20,
        "{lined} of 80 street sides lined with parked cars"
    );
    assert!(
        hedges >= 20 && fences >= 20,
        "{hedges} hedges, {fences} fences"
    );
    assert!(
        near as f64 >= 0.9 * scenery as f64,
        "{near} of {scenery} within range"
    );
}
