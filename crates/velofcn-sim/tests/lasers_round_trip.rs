//! The calibrated HDL-64E lasers of the simulator against velofcn-velodyne's decoder: a simulated turn becomes
//! real-format packets (encoder azimuth, laser id and raw distance per return) and decodes, with the same
//! ros-drivers calibration (the S2.1's file, and for the default KITTI table `64e_utexas.yaml` with the S2.1's
//! origin offsets), to the simulator's own points. This checks each laser's ray origin, azimuth and
//! elevation, and its distance bias, against the calibration.

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use std::collections::HashMap;
use std::f64::consts::{PI, TAU};
use std::path::Path;
use velofcn_sim::ground::{Ground, Road};
use velofcn_sim::lasers::{
    HDL64E_KITTI_LASERS, HDL64E_S2_LASERS, LaserGeometry, encoder_to_azimuth,
};
use velofcn_sim::raycast::RayReturn;
use velofcn_sim::scene::{NO_OWNER, Primitive};
use velofcn_sim::shape::{Material, Shape, vertical_hit};
use velofcn_sim::{Caster, Scene, SensorConfig, SimConfig, Simulator};
use velofcn_velodyne::encode::{Firing, encode_firings};
use velofcn_velodyne::{Calibration, Decoder, DecoderConfig, Point};

const FIXTURES: &str = "../velofcn-velodyne/fixtures/calibration";

/// A fixture, without its two-point distance correction (which the simulator does not model).
fn fixture(name: &str) -> Calibration {
    let path = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join(FIXTURES)
        .join(name);
    let mut calib = Calibration::load(&path).unwrap();
    for l in &mut calib.lasers {
        l.two_pt_correction_available = false;
    }
    calib
}

/// The S2.1's file.
fn s2_calibration() -> Calibration {
    fixture("rosdrivers_64e_s2.1-sztaki.yaml")
}

/// KITTI's sensor as `velofcn_sim::lasers` builds it: `64e_utexas.yaml` with the S2.1's origin offsets by laser id.
fn kitti_calibration() -> Calibration {
    let s2 = s2_calibration();
    let mut calib = fixture("rosdrivers_64e_utexas.yaml");
    for (l, o) in calib.lasers.iter_mut().zip(&s2.lasers) {
        assert_eq!(l.laser_id, o.laser_id);
        l.vert_offset_correction = o.vert_offset_correction;
        l.horiz_offset_correction = o.horiz_offset_correction;
    }
    calib
}

/// One turn of a sensor with `lasers` over frame `index`'s street, with where each point came from.
fn cast_turn(lasers: &[LaserGeometry], index: u64) -> (Caster, Vec<[f32; 4]>, Vec<RayReturn>) {
    let sensor = SensorConfig {
        lasers: Some(lasers.to_vec()),
        elevations_deg: velofcn_sim::config::elevations_of(lasers),
        ..SensorConfig::default()
    };
    let cfg = SimConfig {
        sensor,
        ..SimConfig::default()
    };
    let sim = Simulator::new(cfg.clone(), 21).unwrap();
    let world = sim.world(index);
    let mut scene = Scene {
        ground: world.ground,
        prims: Vec::new(),
        objects: Vec::new(),
    };
    world.scene_at(0.0, &mut scene);
    let mut caster = Caster::new(&cfg.sensor);
    let (mut points, mut trace) = (Vec::new(), Vec::new());
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    caster.cast_traced(&scene, &mut rng, &mut points, Some(&mut trace));
    (caster, points, trace)
}

#[test]
fn the_tables_are_the_fixtures() {
    for (table, calib) in [
        (&HDL64E_S2_LASERS, s2_calibration()),
        (&HDL64E_KITTI_LASERS, kitti_calibration()),
    ] {
        check_table(table, &calib);
    }
    assert_eq!(
        SensorConfig::default().lasers.as_deref(),
        Some(&HDL64E_KITTI_LASERS[..])
    );
}

fn check_table(table: &[LaserGeometry], calib: &Calibration) {
    assert_eq!(calib.lasers.len(), 64);
    for (g, l) in table.iter().zip(&calib.lasers) {
        assert_eq!(usize::from(g.id), l.laser_id);
        assert!((g.rot_deg.to_radians() - l.rot_correction).abs() < 1e-12);
        assert!((g.vert_deg.to_radians() - l.vert_correction).abs() < 1e-12);
        assert!((g.vert_offset_m - l.vert_offset_correction).abs() < 1e-9);
        assert!((g.horiz_offset_m - l.horiz_offset_correction).abs() < 1e-9);
        assert!((g.dist_correction_m - l.dist_correction).abs() < 1e-9);
    }
}

/// Every simulated return, encoded as its firing's azimuth, laser id and raw count
/// `round((range - dist_correction) / 2 mm)`, decodes in the same order (firing order: rotation, then upper and
/// lower block by laser id) to the simulated point within half the 2 mm unit plus f32 arithmetic. The column
/// azimuths are whole 0.01-degree units, so the azimuth adds no error.
#[test]
fn calibrated_rays_round_trip_through_the_velodyne_decoder() {
    round_trip(&HDL64E_S2_LASERS, &s2_calibration());
    round_trip(&HDL64E_KITTI_LASERS, &kitti_calibration());
}

fn round_trip(lasers: &[LaserGeometry], calib: &Calibration) {
    let calib = calib.clone();
    let (caster, points, trace) = cast_turn(lasers, 4);
    assert_eq!(points.len(), trace.len());
    assert!(points.len() > 50_000, "{}", points.len());
    // Firings in firing order: one per column, columns from the last down to 0.
    let mut firings: Vec<Firing> = Vec::new();
    let mut column = None;
    for r in &trace {
        if column != Some(r.column) {
            if let Some(c) = column {
                assert!(r.column < c, "columns in rotation order");
            }
            column = Some(r.column);
            firings.push(Firing::empty(caster.encoder_azimuth(r.column as usize)));
        }
        let f = firings.last_mut().unwrap();
        assert_eq!(
            f.distances[usize::from(r.laser)],
            0,
            "one return a laser a firing"
        );
        f.set_range(&calib, usize::from(r.laser), r.range, 128);
        assert_ne!(f.distances[usize::from(r.laser)], 0, "{r:?} fits the count");
    }
    let packets = encode_firings(&firings, 0);
    let decoder = Decoder::new(&calib, DecoderConfig::default());
    let mut decoded: Vec<Point> = Vec::new();
    for p in &packets {
        decoder.decode(p, |q| decoded.push(q)).unwrap();
    }
    assert_eq!(decoded.len(), points.len());
    let mut worst = 0.0f64;
    let mut upper_first = 0;
    for (k, ((p, q), r)) in points.iter().zip(&decoded).zip(&trace).enumerate() {
        assert_eq!(q.laser, r.laser, "point {k}: laser order");
        assert_eq!(q.azimuth, caster.encoder_azimuth(r.column as usize));
        if k > 0 && trace[k - 1].column == r.column {
            assert!(trace[k - 1].laser < r.laser, "lasers by id within a firing");
        } else if r.laser < 32 {
            upper_first += 1;
        }
        let err = (f64::from(q.x) - f64::from(p[0]))
            .hypot(f64::from(q.y) - f64::from(p[1]))
            .hypot(f64::from(q.z) - f64::from(p[2]));
        let bound = 0.001 + 2e-7 * r.range + 1e-4;
        assert!(err <= bound, "point {k}: {q:?} vs {p:?} ({r:?}): {err} m");
        worst = worst.max(err);
    }
    assert!(upper_first > 1000, "{upper_first}");
    println!(
        "{} points, worst decoded error {:.2} mm",
        points.len(),
        worst * 1e3
    );
}

/// The calibrated sensor's points are not those of a single-origin sensor: lasers with a large rotational
/// correction are seen at their own azimuths, and each row's origin sits 10-21 cm above the sensor origin.
#[test]
fn calibrated_points_lie_on_their_own_rays() {
    let (caster, points, trace) = cast_turn(&HDL64E_KITTI_LASERS, 5);
    let n = SensorConfig::default().firings_per_turn;
    let mut by_id = HDL64E_KITTI_LASERS;
    by_id.sort_by_key(|l| l.id);
    for (p, r) in points.iter().zip(&trace).step_by(97) {
        let g = by_id[usize::from(r.laser)];
        let a = encoder_to_azimuth(caster.encoder_azimuth(r.column as usize));
        let (o, d) = g.ray(a);
        for k in 0..3 {
            let want = o[k] + r.range * d[k];
            assert!((f64::from(p[k]) - want).abs() < 1e-4 * (1.0 + want.abs()));
        }
        // The point's azimuth seen from the sensor is the laser's, not the column's.
        let seen = f64::from(p[1]).atan2(f64::from(p[0]));
        let h = f64::from(p[0]).hypot(f64::from(p[1]));
        let off = (seen - a - g.rot_deg.to_radians() + std::f64::consts::PI)
            .rem_euclid(std::f64::consts::TAU)
            - std::f64::consts::PI;
        assert!((off * h).abs() < 0.03 + 1e-3, "{off} rad at {h} m");
    }
    assert!(n > 2000);
}

#[test]
fn calibrated_simulator_is_deterministic_and_validated() {
    let cfg = SimConfig {
        sensor: SensorConfig::default(),
        ..SimConfig::default()
    };
    let a = Simulator::new(cfg.clone(), 9).unwrap().frame(2);
    let b = Simulator::new(cfg.clone(), 9).unwrap().frame(2);
    assert!(a == b, "same seed, same frame");
    let bytes = |f: &velofcn_sim::SimFrame| {
        f.points
            .iter()
            .flat_map(|p| p.iter().flat_map(|v| v.to_le_bytes()))
            .collect::<Vec<u8>>()
    };
    assert_eq!(bytes(&a), bytes(&b));
    let ideal = SimConfig {
        sensor: SensorConfig::ideal(),
        ..SimConfig::default()
    };
    let ideal = Simulator::new(ideal, 9).unwrap().frame(2);
    assert_ne!(bytes(&a), bytes(&ideal));
    // Elevations that disagree with the lasers are an error naming the field; `lasers = []` is the ideal sensor.
    let mut mixed = cfg.clone();
    mixed.sensor.elevations_deg = velofcn_sim::HDL64E_ELEVATIONS_DEG.to_vec();
    let err = Simulator::new(mixed.clone(), 1)
        .err()
        .expect("mixed elevations are an error")
        .to_string();
    assert!(err.contains("sensor.elevations_deg"), "{err}");
    mixed.sensor.lasers = Some(Vec::new());
    assert!(!mixed.sensor.is_calibrated());
    assert!(bytes(&Simulator::new(mixed, 9).unwrap().frame(2)) == bytes(&ideal));
    let mut bad = cfg.clone();
    if let Some(l) = bad.sensor.lasers.as_mut() {
        l[3].id = l[4].id;
    }
    assert!(Simulator::new(bad, 1).is_err());
    let mut bad = cfg;
    if let Some(l) = bad.sensor.lasers.as_mut() {
        l[0].rot_deg = f64::NAN;
    }
    assert!(Simulator::new(bad, 1).is_err());
}

/// The culled caster (sector bins, laser ranges by elevation, per-laser azimuth checks) finds the same nearest
/// surface as a brute-force test of every primitive on every ray, for the calibrated sensor (whose rays leave
/// from their own origins, 10-21 cm above the sensor's, at their own azimuths) and for the ideal one. The
/// scene puts thin bars and small boxes where a cull that ignored the origin offsets would miss them.
#[test]
fn culled_casting_equals_brute_force() {
    let solid = Material::solid(0.5, 0.0);
    let mut prims = Vec::new();
    for k in 0..36 {
        let a = f64::from(k) * 10f64.to_radians();
        let d = 1.6 + f64::from(k % 6) * 4.0;
        let (cx, cy) = (d * a.cos(), d * a.sin());
        let shape = match k % 3 {
            // Thin bars at the height of the origins' offsets, level with the highest lasers.
            0 => Shape::prism(cx, cy, 0.3, 0.1, a, 0.12, 0.22),
            1 => Shape::Cylinder {
                c: [cx, cy],
                r: 0.08,
                z: [-1.73, -1.2 + 0.1 * f64::from(k % 4)],
            },
            _ => Shape::Ellipsoid {
                c: [cx, cy, 0.4],
                r: [0.3, 0.2, 0.15],
                rot: [a.cos(), a.sin()],
            },
        };
        prims.push(Primitive {
            shape,
            material: solid,
            owner: NO_OWNER,
        });
    }
    let road = Road {
        origin: [0.0, 0.0],
        dir: [1.0, 0.0],
        half_width: 5.0,
        lane_width: 3.5,
    };
    let waves = [[0.3, 0.1, 0.03, 0.5], [0.05, 0.2, 0.02, 1.0]];
    let scene = Scene {
        ground: Ground::new(1.73, [0.01, -0.004], waves, road),
        prims,
        objects: Vec::new(),
    };
    for mut sensor in [SensorConfig::default(), SensorConfig::ideal()] {
        sensor.firings_per_turn = 720;
        sensor.range_noise_sd = 0.0;
        sensor.dropout = 0.0;
        sensor.signal_noise = 0.0;
        sensor.detect_range = 1e6;
        sensor.ego_body = None;
        let mut caster = Caster::new(&sensor);
        let (mut points, mut trace) = (Vec::new(), Vec::new());
        let mut rng = ChaCha8Rng::seed_from_u64(1);
        caster.cast_traced(&scene, &mut rng, &mut points, Some(&mut trace));
        let got: HashMap<(u32, u8), f64> = trace
            .iter()
            .map(|r| ((r.column, r.laser), r.range))
            .collect();
        let lasers = sensor.laser_geometry();
        let n = sensor.firings_per_turn;
        let mut hits = [0usize; 2];
        for c in 0..n {
            let a = if sensor.is_calibrated() {
                encoder_to_azimuth(caster.encoder_azimuth(c))
            } else {
                -PI + (c as f64 + 0.5) * TAU / n as f64
            };
            for g in &lasers {
                let (o, d) = g.ray(a);
                let h = d[0].hypot(d[1]);
                let u = [d[0] / h, d[1] / h];
                let (sv, cv) = (d[2], h);
                let mut best = f64::INFINITY;
                let mut on_prim = false;
                for p in &scene.prims {
                    let s = velofcn_sim::lasers::shifted(&p.shape, o);
                    let hit = match s {
                        Shape::Ellipsoid { .. } => s.ellipsoid_hit(d),
                        _ => s
                            .span(u[0], u[1])
                            .and_then(|sp| vertical_hit(&sp, s.z_range(), sv / cv, sv, cv)),
                    };
                    if let Some(hit) = hit
                        && hit.t_in < best
                    {
                        best = hit.t_in;
                        on_prim = true;
                    }
                }
                // The ground seen from the ray's origin.
                let mut gr = scene.ground;
                gr.base += gr.slope[0] * o[0] + gr.slope[1] * o[1] - o[2];
                for w in &mut gr.waves {
                    w[3] += w[0] * o[0] + w[1] * o[1];
                }
                gr.road.origin = [gr.road.origin[0] - o[0], gr.road.origin[1] - o[1]];
                if let Some((t, _)) = gr.hit(u, sv, cv)
                    && t < best
                {
                    best = t;
                    on_prim = false;
                }
                let min = (g.dist_correction_m + 0.002).max(0.9);
                let want = (best >= min && best <= sensor.max_range).then_some(best);
                let have = got.get(&(c as u32, g.id)).copied();
                match (want, have) {
                    (Some(w), Some(h)) => assert!((w - h).abs() < 1e-9, "{c} {g:?}: {w} vs {h}"),
                    (None, None) => {}
                    _ => panic!(
                        "column {c}, laser {}: brute force {want:?}, caster {have:?}",
                        g.id
                    ),
                }
                if want.is_some() {
                    hits[usize::from(on_prim)] += 1;
                }
            }
        }
        assert!(hits[1] > 300 && hits[0] > 10_000, "{hits:?}");
    }
}
