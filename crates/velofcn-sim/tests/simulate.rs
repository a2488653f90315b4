//! End-to-end checks of the simulator: determinism, the KITTI tree read back, realism against the real scans'
//! statistics, occlusion from the ray casting, sequences.

use nalgebra::Vector3;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use std::path::{Path, PathBuf};
use velofcn_kitti::{Dataset, ObjectType};
use velofcn_sim::ground::{Ground, Road};
use velofcn_sim::realism::{REAL_MEDIAN_POINTS, car_point_counts, intensity_summary, table};
use velofcn_sim::world::{Actor, World};
use velofcn_sim::{
    Caster, FRAME_PERIOD_S, Scene, SimConfig, Simulator, labels, objects, write_sequence_tree,
    write_tree,
};

fn tmp(name: &str) -> PathBuf {
    let p = std::env::temp_dir().join(format!("velofcn-sim-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&p);
    p
}

fn files(root: &Path) -> Vec<(PathBuf, Vec<u8>)> {
    let mut out = Vec::new();
    let mut stack = vec![root.to_path_buf()];
    while let Some(d) = stack.pop() {
        for e in std::fs::read_dir(&d).unwrap() {
            let p = e.unwrap().path();
            if p.is_dir() {
                stack.push(p);
            } else {
                out.push((
                    p.strip_prefix(root).unwrap().to_path_buf(),
                    std::fs::read(&p).unwrap(),
                ));
            }
        }
    }
    out.sort();
    out
}

#[test]
fn same_seed_same_bytes_and_the_tree_reads_back() {
    let (a, b, c) = (tmp("a"), tmp("b"), tmp("c"));
    let mut progress = Vec::new();
    write_tree(
        &a,
        &mut Simulator::new(SimConfig::default(), 42).unwrap(),
        3,
        |n| progress.push(n),
    )
    .unwrap();
    write_tree(
        &b,
        &mut Simulator::new(SimConfig::default(), 42).unwrap(),
        3,
        |_| {},
    )
    .unwrap();
    write_tree(
        &c,
        &mut Simulator::new(SimConfig::default(), 43).unwrap(),
        3,
        |_| {},
    )
    .unwrap();
    assert_eq!(progress, vec![1, 2, 3]);
    let (fa, fb, fc) = (files(&a), files(&b), files(&c));
    assert_eq!(fa.len(), 9);
    assert!(fa == fb, "same seed, different bytes");
    assert!(
        fa.iter().zip(&fc).any(|(x, y)| x.1 != y.1),
        "another seed gave the same tree"
    );

    // Read back with the KITTI reader: the same points and labels the simulator produced.
    let ds = Dataset::open(a.join("training")).unwrap();
    assert_eq!(ds.ids(), &["000000", "000001", "000002"]);
    let mut sim = Simulator::new(SimConfig::default(), 42).unwrap();
    for (i, id) in ds.ids().iter().enumerate() {
        let f = ds.frame(id).unwrap();
        let g = sim.frame(i as u64);
        assert_eq!(f.points, g.points);
        assert_eq!(f.labels.len(), g.labels.len());
        for (x, y) in f.labels.iter().zip(&g.labels) {
            assert_eq!((x.kind, x.occluded), (y.kind, y.occluded));
            assert!(
                (x.location[2] - y.location[2]).abs() < 0.01
                    && (x.bbox[0] - y.bbox[0]).abs() < 0.01
            );
        }
        // The labelled 3D boxes come back in the lidar frame from the written calib.
        for (k, o) in g.objects.iter().enumerate() {
            if let Some(l) = g.label_index[k] {
                let b = f.calib.label_to_box(&f.labels[l]);
                assert!(
                    (b.center - o.bbox.center).norm() < 0.02,
                    "{b:?} vs {:?}",
                    o.bbox
                );
            }
        }
    }
    for d in [a, b, c] {
        let _ = std::fs::remove_dir_all(d);
    }
}

#[test]
fn scans_look_like_kitti_scans() {
    let mut sim = Simulator::new(SimConfig::default(), 2016).unwrap();
    let mut counts = Vec::new();
    let mut points = Vec::new();
    let (mut front_cars, mut labelled_cars) = (0, 0);
    for i in 0..14 {
        let f = sim.frame(i);
        assert!(
            (90_000..140_000).contains(&f.points.len()),
            "{} points",
            f.points.len()
        );
        let behind = f.points.iter().filter(|p| p[0] < 0.0).count() as f64 / f.points.len() as f64;
        assert!(
            (0.3..0.7).contains(&behind),
            "full 360-degree scan: {behind} behind"
        );
        assert!(
            f.points
                .iter()
                .all(|p| p.iter().all(|v| v.is_finite()) && p[3] >= 0.0 && p[3] <= 1.0)
        );
        assert!(
            f.points
                .iter()
                .all(|p| (p[0] as f64).hypot(p[1] as f64).hypot(p[2] as f64) <= 120.2)
        );
        let cars: Vec<_> = f
            .labels
            .iter()
            .filter(|l| l.kind == ObjectType::Car)
            .collect();
        assert!(cars.len() <= 25);
        labelled_cars += cars.len();
        front_cars += f
            .objects
            .iter()
            .filter(|o| {
                o.kind == ObjectType::Car
                    && o.bbox.center.x > 0.0
                    && o.bbox.center.y.atan2(o.bbox.center.x).abs() < 0.8
            })
            .count();
        counts.extend(car_point_counts(&f));
        if i < 6 {
            points.extend_from_slice(&f.points);
        }
    }
    assert!(
        labelled_cars >= 40,
        "{labelled_cars} labelled cars in 14 frames"
    );
    assert!(front_cars >= labelled_cars);
    // Points per car by distance within a factor of 2.5 of the real KITTI medians where the real table has at
    // least 4 cars and so do we.
    for (k, (n, median, _, _)) in table(&counts).iter().enumerate().take(5) {
        if *n >= 4 {
            let ratio = median / REAL_MEDIAN_POINTS[k];
            assert!(
                (0.4..2.5).contains(&ratio),
                "bin {k}: median {median} vs real {}",
                REAL_MEDIAN_POINTS[k]
            );
        }
    }
    let s = intensity_summary(&points);
    assert!((s.mean - 0.25).abs() < 0.04, "{s:?}");
    assert!((s.median - 0.28).abs() < 0.05, "{s:?}");
    assert!((s.zero_fraction - 0.12).abs() < 0.05, "{s:?}");
}

fn flat_world(actors: Vec<Actor>) -> World {
    let road = Road {
        origin: [0.0, 0.0],
        dir: [1.0, 0.0],
        half_width: 7.0,
        lane_width: 3.5,
    };
    World {
        ground: Ground::new(1.73, [0.0; 2], [[0.0; 4]; 2], road),
        actors,
    }
}

fn actor(model: objects::Model, x: f64, y: f64, id: u64) -> Actor {
    Actor {
        model,
        pos: [x, y],
        yaw: 0.0,
        speed: 0.0,
        yaw_rate: 0.0,
        track_id: id,
    }
}

/// The scene of `actors` on flat ground at time 0, cast with the default sensor (the rng carries on from the
/// actors' making): the scene, the caster (for its per-object stats) and the points.
fn cast_flat(actors: Vec<Actor>, rng: &mut ChaCha8Rng) -> (Scene, Caster, Vec<[f32; 4]>) {
    let world = flat_world(actors);
    let mut scene = Scene {
        ground: world.ground,
        prims: Vec::new(),
        objects: Vec::new(),
    };
    world.scene_at(0.0, &mut scene);
    let mut caster = Caster::new(&SimConfig::default().sensor);
    let mut points = Vec::new();
    caster.cast(&scene, rng, &mut points);
    (scene, caster, points)
}

#[test]
fn occlusion_comes_from_the_ray_casting() {
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    let front = objects::van(&mut rng);
    let hidden = objects::car(&mut rng);
    let alone = objects::car(&mut rng);
    let actors = vec![
        actor(front, 10.0, 0.0, 1),
        actor(hidden, 18.0, 0.3, 2),
        actor(alone, 15.0, -8.0, 3),
    ];
    let (scene, caster, points) = cast_flat(actors, &mut rng);
    let st = caster.stats();
    assert_eq!(labels::occlusion_level(&st[0]), Some(0));
    assert_eq!(labels::occlusion_level(&st[2]), Some(0));
    assert!(st[1].visible < st[1].potential / 3, "{:?}", st[1]);
    assert!(labels::occlusion_level(&st[1]) != Some(0));
    // Every point of an object lies in (or within noise of) its box, and the counts agree with the points.
    for (k, o) in scene.objects.iter().enumerate() {
        let inside = points
            .iter()
            .filter(|p| {
                o.bbox
                    .contains(&Vector3::new(p[0] as f64, p[1] as f64, p[2] as f64), 0.08)
            })
            .count();
        assert!(
            inside as u32 >= st[k].points,
            "object {k}: {inside} points in box, {} from it",
            st[k].points
        );
    }
    // A lone car at 15 m returns hundreds of points, but its glass far fewer than its body.
    assert!(st[2].points > 300, "{:?}", st[2]);
    let b = scene.objects[2].bbox;
    let z_of = |f: f64| b.center.z - b.height / 2.0 + f * b.height;
    let band = |lo: f64, hi: f64| {
        points
            .iter()
            .filter(|p| {
                let q = Vector3::new(p[0] as f64, p[1] as f64, p[2] as f64);
                b.contains(&q, 0.05) && q.z > z_of(lo) && q.z < z_of(hi)
            })
            .count()
    };
    let (body, glass) = (band(0.3, 0.55), band(0.68, 0.9));
    assert!(
        glass * 3 < body,
        "body band {body} points, window band {glass}"
    );
}

#[test]
fn a_car_s_windows_show_its_cabin_not_what_is_behind_it() {
    // A car at 12 m with a van parked 10 m behind it on the same bearing: no pulse reaches the van through the
    // car's windows (the glass returns a few, the seats some, and the cabin loses the rest), while the van shows
    // above the car.
    let mut rng = ChaCha8Rng::seed_from_u64(5);
    let (car, van) = (objects::car(&mut rng), objects::van(&mut rng));
    let broadside = objects::car(&mut rng);
    let actors = vec![
        actor(car, 12.0, 0.0, 1),
        actor(van, 22.0, 0.0, 2),
        actor(broadside, 0.0, -8.0, 3),
    ];
    let (scene, _, points) = cast_flat(actors, &mut rng);
    let (c, v) = (scene.objects[0].bbox, scene.objects[1].bbox);
    let points: Vec<Vector3<f64>> = points
        .iter()
        .map(|p| Vector3::new(p[0] as f64, p[1] as f64, p[2] as f64))
        .collect();
    let on_van: Vec<&Vector3<f64>> = points
        .iter()
        .filter(|q| v.contains(q, 0.05) && (q.y / q.x).abs() < 0.6 * v.width / 2.0 / v.center.x)
        .collect();
    // Where each van point's ray crossed the car's centre plane, as a fraction of the car's height.
    let crossing =
        |q: &Vector3<f64>| (q.z * c.center.x / q.x - (c.center.z - c.height / 2.0)) / c.height;
    let through_windows = on_van
        .iter()
        .filter(|q| (0.72..0.86).contains(&crossing(q)))
        .count();
    let above_roof = on_van.iter().filter(|q| crossing(q) > 1.1).count();
    assert_eq!(through_windows, 0, "{} van points", on_van.len());
    assert!(above_roof > 20, "{above_roof} van points above the car");
    // A car broadside at 8 m: its side windows return from the glass (at the side wall) and from the seats (well
    // inside the cabin).
    let side = scene.objects[2].bbox;
    let near = side.center.y + side.width / 2.0;
    let (glass, seats) = points
        .iter()
        .filter(|q| {
            let f = (q.z - (side.center.z - side.height / 2.0)) / side.height;
            (q.x - side.center.x).abs() < 0.5 && (0.72..0.86).contains(&f)
        })
        .fold((0, 0), |(g, s), q| match near - q.y {
            d if (0.0..0.2).contains(&d) => (g + 1, s),
            d if (0.2..side.width).contains(&d) => (g, s + 1),
            _ => (g, s),
        });
    assert!(
        glass > 0 && seats > 0,
        "{glass} points on the glass, {seats} on the seats"
    );
}

#[test]
fn sequences_move_cars_at_10_hz_with_stable_track_ids() {
    let sim = Simulator::new(SimConfig::default(), 9).unwrap();
    let dir = tmp("seq");
    let mut seq = sim.sequence(0);
    write_sequence_tree(&dir, &mut seq, 2, |_| {}).unwrap();
    let tracks = std::fs::read_to_string(dir.join("training/tracks/000001.txt")).unwrap();
    assert!(tracks.lines().count() > 1);
    let _ = std::fs::remove_dir_all(&dir);
    let mut seq = sim.sequence(1);
    let (f0, f1) = (seq.frame(0), seq.frame(1));
    assert!((f1.stamp_s - FRAME_PERIOD_S).abs() < 1e-12);
    assert_eq!(f0.objects.len(), f1.objects.len());
    let mut moving = 0;
    for (a, b) in f0.objects.iter().zip(&f1.objects) {
        assert_eq!(a.track_id, b.track_id);
        let step = (b.bbox.center - a.bbox.center).xy();
        let expect = a.velocity.xy() * FRAME_PERIOD_S;
        assert!(
            (step - expect).norm() < 0.01 + 0.002 * a.velocity.norm(),
            "{step:?} vs {expect:?}"
        );
        if a.velocity.norm() > 2.0 {
            moving += 1;
        }
    }
    assert!(moving > 0, "no moving object in the sequence");
    assert_eq!(seq.frame(1), f1, "sequence frames are deterministic");
    assert_ne!(f0.points, f1.points);
}

#[test]
fn bad_configs_are_rejected() {
    let mut cfg = SimConfig::default();
    cfg.sensor.elevations_deg = vec![0.0; 65];
    assert!(Simulator::new(cfg, 1).is_err());
    let mut cfg = SimConfig::default();
    cfg.sensor.elevations_deg.swap(0, 1);
    assert!(Simulator::new(cfg, 1).is_err());
    let mut cfg = SimConfig::default();
    cfg.scene.vehicle_range = [30.0, 10.0];
    assert!(Simulator::new(cfg, 1).is_err());
}

#[test]
fn foliage_is_noisy_and_partly_transparent() {
    use velofcn_sim::shape::{Material, Shape, Surface};
    let leaves = Material {
        reflectance: 0.4,
        spread: 0.1,
        surface: Surface::Foliage {
            mean_free_path: 1.5,
        },
    };
    let crown = objects::Model {
        kind: None,
        parts: vec![objects::Part {
            shape: Shape::Ellipsoid {
                c: [0.0, 0.0, 2.5],
                r: [1.5, 1.5, 1.5],
                rot: [1.0, 0.0],
            },
            material: leaves,
        }],
        size: [3.0, 3.0, 4.0],
    };
    let mut rng = ChaCha8Rng::seed_from_u64(5);
    let wall = objects::building(&mut rng, 30.0, 1.0);
    let mut wall = actor(wall, 20.0, 0.0, 2);
    wall.yaw = std::f64::consts::FRAC_PI_2;
    let (_, _, points) = cast_flat(vec![actor(crown, 10.0, 0.0, 1), wall], &mut rng);
    // Rays through the crown's silhouette (elevation above 0 at 10 m: the crown spans z 1..4 above the ground).
    let through: Vec<_> = points
        .iter()
        .filter(|p| {
            p[1].atan2(p[0]).abs() < 0.1
                && (p[2] as f64).atan2((p[0] as f64).hypot(p[1] as f64)) > 0.0
        })
        .collect();
    let in_crown: Vec<f32> = through
        .iter()
        .filter(|p| p[0] < 12.0)
        .map(|p| p[0])
        .collect();
    let at_wall = through.iter().filter(|p| p[0] > 19.0).count();
    assert!(
        in_crown.len() > 20 && at_wall > 5,
        "{} in the crown, {at_wall} at the wall behind",
        in_crown.len()
    );
    // Returns are spread through the crown's depth, not on one surface.
    let (lo, hi) = in_crown
        .iter()
        .fold((f32::MAX, f32::MIN), |(a, b), &x| (a.min(x), b.max(x)));
    assert!(hi - lo > 0.8, "crown returns span {lo}..{hi}");
}

/// Elevations (degrees) of the points of a scan within `half` degrees of azimuth `at`.
fn elevations_near(points: &[[f32; 4]], at: f64, half: f64) -> Vec<f64> {
    points
        .iter()
        .filter_map(|p| {
            let (x, y, z) = (p[0] as f64, p[1] as f64, p[2] as f64);
            let mut d = y.atan2(x).to_degrees() - at;
            d = (d + 540.0) % 360.0 - 180.0;
            (d.abs() < half).then(|| z.atan2(x.hypot(y)).to_degrees())
        })
        .collect()
}

#[test]
fn the_ego_body_empties_the_lowest_rows_ahead_as_in_kitti() {
    let with = Simulator::new(SimConfig::default(), 5)
        .unwrap()
        .frame(0)
        .points;
    let mut bare = SimConfig::default();
    bare.sensor.ego_body = None;
    let without = Simulator::new(bare, 5).unwrap().frame(0).points;
    let lowest = |pts: &[[f32; 4]], at| {
        elevations_near(pts, at, 3.0)
            .into_iter()
            .fold(f64::INFINITY, f64::min)
    };
    // Straight ahead the real scans' lowest return is at about -20.1 degrees: the hood takes the rest (with the
    // calibrated lasers, whose origins sit above the sensor's, the lowest one ahead is at about -21.4).
    assert!(lowest(&with, 0.0) > -21.6, "{}", lowest(&with, 0.0));
    // Without the body the lowest laser (-24.85 degrees, its origin 0.105 m above the sensor's) lands on the
    // ground about 4 m out, seen from the sensor origin at about -23.6 degrees.
    assert!(lowest(&without, 0.0) < -23.0, "{}", lowest(&without, 0.0));
    // To the sides every laser still reaches the ground.
    assert!(lowest(&with, 90.0) < -23.0, "{}", lowest(&with, 90.0));
    assert!(with.len() < without.len());
    // An ego body around the sensor is refused.
    let mut bad = SimConfig::default();
    bad.sensor.ego_body = Some(velofcn_sim::EgoBody {
        min: [-1.0; 3],
        max: [1.0; 3],
    });
    assert!(Simulator::new(bad, 5).is_err());
}
