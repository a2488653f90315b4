//! The comparison on hand-made trees: zero distance for equal inputs, growing distances and the right verdicts
//! as the simulated side moves.

use super::*;
use crate::realism::tests::scan;
use crate::realism::{CarSample, StatsBuilder};
use std::path::Path;
use velofcn_geom::{Projector, ProjectorConfig};

/// A tree of two frames of `points`.
fn tree(points: &[[f32; 4]]) -> TreeStats {
    let p = Projector::new(ProjectorConfig::default()).unwrap();
    let mut b = StatsBuilder::new(Path::new("t"), p);
    b.add_frame("a", points, None).unwrap();
    b.add_frame("b", points, None).unwrap();
    b.finish()
}

fn get<'a>(rows: &'a [Comparison], key: &str) -> &'a Comparison {
    rows.iter().find(|c| c.key == key).unwrap()
}

fn with_intensity(v: f32) -> Vec<[f32; 4]> {
    scan().into_iter().map(|p| [p[0], p[1], p[2], v]).collect()
}

#[test]
fn identical_trees_are_at_distance_zero() {
    let t = tree(&scan());
    let rows = compare(&t, &t);
    assert_eq!(rows.len(), 10);
    for c in &rows {
        if c.key.starts_with("car_") {
            assert_eq!(c.distance, None);
            assert!(c.verdict.starts_with("n/a"), "{c:?}");
        } else {
            assert_eq!(c.distance, Some(0.0), "{c:?}");
            assert!(c.verdict.ends_with("close"), "{c:?}");
        }
    }
}

#[test]
fn intensity_distance_is_the_shift_and_grows_with_it() {
    let real = tree(&with_intensity(0.3));
    let mut last = 0.0;
    for shift in [0.1, 0.2, 0.4] {
        let rows = compare(&real, &tree(&with_intensity(0.3 + shift)));
        let c = get(&rows, "intensity");
        let d = c.distance.unwrap();
        // Every point moves `shift`; the bins are 0.02 wide.
        assert!((d - f64::from(shift)).abs() < 0.021, "{shift}: {d}");
        assert!(d > last);
        last = d;
        assert!(c.verdict.ends_with("too bright"), "{}", c.verdict);
        // Nothing else moved.
        assert_eq!(get(&rows, "range").distance, Some(0.0));
    }
    let small = compare(&real, &tree(&with_intensity(0.31)));
    assert!(get(&small, "intensity").distance.unwrap() <= 0.02);
    assert!(get(&small, "intensity").verdict.ends_with("close"));
    let c = get(&compare(&real, &tree(&with_intensity(0.1))), "intensity")
        .verdict
        .clone();
    assert_eq!(c, "sim mean intensity 0.11 vs real 0.31: too dark");
}

#[test]
fn a_scaled_scene_is_too_far_and_its_ground_too_low() {
    let real = tree(&scan());
    let mut last = 0.0;
    for s in [1.1f32, 1.25, 1.5] {
        let far: Vec<[f32; 4]> = scan()
            .iter()
            .map(|p| [p[0] * s, p[1] * s, p[2] * s, p[3]])
            .collect();
        let rows = compare(&real, &tree(&far));
        let r = get(&rows, "range");
        let d = r.distance.unwrap();
        assert!(d > last, "{s}: {d}");
        last = d;
        assert!(r.verdict.ends_with("too far"), "{}", r.verdict);
        assert!(get(&rows, "farthest_per_row").verdict.ends_with("too far"));
        let g = get(&rows, "ground_height");
        // -1.73 m scaled: the ground moves down by 0.73 (s - 1) m... within the patch's 2..20 m.
        assert!(g.verdict.ends_with("too low"), "{}", g.verdict);
        assert!(g.distance.unwrap() > 0.1);
    }
}

#[test]
fn dropped_columns_are_too_empty_with_too_many_holes() {
    let real = tree(&scan());
    // Every other azimuth ray of each row lost (530 rays a row in the synthetic scan).
    let holes: Vec<[f32; 4]> = scan()
        .into_iter()
        .enumerate()
        .filter(|(k, _)| k % 530 % 2 == 0)
        .map(|(_, p)| p)
        .collect();
    let rows = compare(&real, &tree(&holes));
    let fill = get(&rows, "row_fill");
    assert!(fill.verdict.ends_with("too empty"), "{}", fill.verdict);
    assert!(fill.distance.unwrap() > 0.1);
    let runs = get(&rows, "empty_runs");
    assert!(runs.verdict.ends_with("too many holes"), "{}", runs.verdict);
    assert!(runs.distance.unwrap() > 0.0);
    // And the other way round.
    let back = compare(&tree(&holes), &real);
    assert!(get(&back, "row_fill").verdict.ends_with("too full"));
    assert!(get(&back, "empty_runs").verdict.ends_with("too few holes"));
}

fn with_cars(cars: &[(f64, usize, usize)]) -> TreeStats {
    let mut t = tree(&scan());
    t.labelled_frames = 1;
    t.cars = cars
        .iter()
        .map(|&(d, points, empty)| CarSample {
            frame: "a".into(),
            distance_m: d,
            points,
            cells: 100,
            empty_cells: empty,
        })
        .collect();
    t
}

#[test]
fn car_statistics_compare_bin_by_bin() {
    // Real: two cars at 15 m (99 and 999 points, 40 and 60 empty cells of 100) and one at 50 m.
    let real = with_cars(&[(15.0, 99, 40), (15.5, 999, 60), (50.0, 9, 80)]);
    let rows = compare(&real, &real);
    assert_eq!(get(&rows, "car_points").distance, Some(0.0));
    assert_eq!(get(&rows, "car_empty_cells").distance, Some(0.0));
    assert!(get(&rows, "car_points").verdict.contains("1.00x"));
    // Sim: ten times the points in the 10-20 m bin (nothing at 50 m), 0.2 fewer empty cells.
    let sim = with_cars(&[(12.0, 999, 20), (18.0, 9999, 40)]);
    let rows = compare(&real, &sim);
    let p = get(&rows, "car_points");
    // log10(1 + n) moves by exactly one decade for both cars; only the shared bin counts.
    assert!((p.distance.unwrap() - 1.0).abs() < 1e-9, "{p:?}");
    assert!(
        p.verdict.starts_with("sim cars have 10.00x") && p.verdict.ends_with("too many"),
        "{}",
        p.verdict
    );
    assert_eq!(p.real, "median 99 (3 cars)");
    let e = get(&rows, "car_empty_cells");
    assert!((e.distance.unwrap() - 0.2).abs() < 1e-9, "{e:?}");
    assert!(e.verdict.ends_with("too solid"), "{}", e.verdict);
    let (r, m) = (e.real_value.unwrap(), e.sim_value.unwrap());
    assert!((r - 0.6).abs() < 1e-12 && (m - 0.3).abs() < 1e-12, "{e:?}");
    // No Car in the simulated labels: the car rows say so.
    let rows = compare(&real, &with_cars(&[]));
    assert_eq!(
        get(&rows, "car_points").verdict,
        "n/a: the simulated tree's labels hold no Car"
    );
}

#[test]
fn the_table_aligns_its_columns() {
    let t = tree(&scan());
    let table = format_table(&compare(&t, &t));
    let lines: Vec<&str> = table.lines().collect();
    assert_eq!(lines.len(), 11);
    let at = lines[0].find("verdict").unwrap();
    for l in &lines[1..] {
        assert!(
            l[at..].starts_with("sim ") || l[at..].starts_with("n/a"),
            "{table}"
        );
    }
}

#[test]
fn verdicts_name_the_direction_and_a_shape_that_is_off() {
    let j = Judge::new("rows fill", (2, ""), (0.02, 0.0), ("too full", "too empty")).shape(0.05);
    assert_eq!(
        j.say(Some(0.71), Some(0.93), Some(0.2)),
        "sim rows fill 0.93 vs real 0.71: too full"
    );
    assert!(j.say(Some(0.71), Some(0.5), None).ends_with("too empty"));
    assert!(
        j.say(Some(0.71), Some(0.72), Some(0.01))
            .ends_with(": close")
    );
    // Equal means, different rows.
    assert_eq!(
        j.say(Some(0.75), Some(0.74), Some(0.184)),
        "sim rows fill 0.74 vs real 0.75: close on average, but the shape is off (d 0.184)"
    );
    assert_eq!(
        j.say(None, Some(0.5), None),
        "n/a: no data in the real tree"
    );
    assert_eq!(
        j.say(Some(0.5), None, None),
        "n/a: no data in the simulated tree"
    );
    // A relative tolerance scales with the real value.
    let r = Judge::new(
        "median range",
        (1, " m"),
        (0.0, 0.05),
        ("too far", "too near"),
    );
    assert!(r.say(Some(100.0), Some(104.0), None).ends_with("close"));
    assert!(r.say(Some(100.0), Some(106.0), None).ends_with("too far"));
}
