//! The tracker on synthetic 10 Hz sequences of cars moving at constant velocity: detections are the true boxes
//! with Gaussian noise; the hard sequence adds occlusion (a car hidden behind a nearer one on the same bearing is
//! not detected), random misses and false positives. Prints CLEAR-MOT counts
//! (`cargo test -p velofcn-detector --test tracking -- --nocapture`).

#[path = "support/mot.rs"]
mod mot;

use mot::MotCounter;
use nalgebra::Vector3;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};
use velofcn_detector::{Association, Detection, DetectionClass, Tracker, TrackerConfig};
use velofcn_geom::Box3;

struct Car {
    id: u64,
    start: Vector3<f64>,
    vel: Vector3<f64>,
    size: [f64; 3],
}

impl Car {
    fn at(&self, t: f64) -> Box3 {
        let c = self.start + self.vel * t;
        Box3::new(
            c,
            self.size[0],
            self.size[1],
            self.size[2],
            self.vel.y.atan2(self.vel.x),
        )
    }
}

/// Cars in `lanes` lanes 3.5 m apart, alternate directions, 6-15 m/s, staggered along x.
fn traffic(seed: u64, lanes: usize, per_lane: usize) -> Vec<Car> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut cars = Vec::new();
    for lane in 0..lanes {
        let y = -3.5 * (lanes as f64 - 1.0) / 2.0 + 3.5 * lane as f64;
        let dir = if lane % 2 == 0 { 1.0 } else { -1.0 };
        let speed = rng.random_range(6.0..15.0);
        for k in 0..per_lane {
            let x0 = if dir > 0.0 { 2.0 } else { 70.0 } - dir * 12.0 * k as f64;
            cars.push(Car {
                id: cars.len() as u64,
                start: Vector3::new(x0, y, -0.95),
                vel: Vector3::new(dir * speed, 0.0, 0.0),
                size: [rng.random_range(3.8..4.8), rng.random_range(1.6..1.9), 1.5],
            });
        }
    }
    cars
}

/// Whether `b` is hidden by a nearer box on an overlapping bearing (by more than half its angular width).
fn occluded(b: &Box3, others: &[Box3]) -> bool {
    let span = |x: &Box3| {
        let az: Vec<f64> = x.bev_corners().iter().map(|c| c[1].atan2(c[0])).collect();
        (
            az.iter().cloned().fold(f64::MAX, f64::min),
            az.iter().cloned().fold(f64::MIN, f64::max),
        )
    };
    let (a0, a1) = span(b);
    let r = b.center.xy().norm();
    others.iter().any(|o| {
        let (o0, o1) = span(o);
        let overlap = a1.min(o1) - a0.max(o0);
        o.center.xy().norm() + 1.0 < r && overlap > 0.8 * (a1 - a0)
    })
}

struct Setup {
    noise_pos: f64,
    miss: f64,
    false_per_frame: f64,
    occlusion: bool,
}

/// Detections with position noise `noise_pos` (m), a miss rate, false alarms a frame, and occlusions or not.
const fn setup(noise_pos: f64, miss: f64, false_per_frame: f64, occlusion: bool) -> Setup {
    Setup {
        noise_pos,
        miss,
        false_per_frame,
        occlusion,
    }
}

fn run(cars: &[Car], frames: usize, s: &Setup, cfg: TrackerConfig, seed: u64) -> (mot::Mot, usize) {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let g = Normal::new(0.0, 1.0).unwrap();
    let mut tracker = Tracker::new(cfg).unwrap();
    let mut counter = MotCounter::default();
    let in_view =
        |b: &Box3| b.center.x > 1.0 && b.center.x < 75.0 && b.center.x.abs() > b.center.y.abs();
    let mut dets = Vec::new();
    let mut detected = 0;
    for k in 0..frames {
        let t = k as f64 * 0.1;
        let truth: Vec<(u64, Box3)> = cars
            .iter()
            .map(|c| (c.id, c.at(t)))
            .filter(|(_, b)| in_view(b))
            .collect();
        let boxes: Vec<Box3> = truth.iter().map(|x| x.1).collect();
        dets.clear();
        for (i, (_, b)) in truth.iter().enumerate() {
            if rng.random_bool(s.miss) {
                continue;
            }
            if s.occlusion {
                let others: Vec<Box3> = boxes
                    .iter()
                    .enumerate()
                    .filter(|(j, _)| *j != i)
                    .map(|x| *x.1)
                    .collect();
                if occluded(b, &others) {
                    continue;
                }
            }
            let mut d = *b;
            d.center += Vector3::new(
                g.sample(&mut rng),
                g.sample(&mut rng),
                0.3 * g.sample(&mut rng),
            ) * s.noise_pos;
            d.yaw += 0.05 * g.sample(&mut rng);
            // Front and back look alike: a quarter of the headings come out flipped.
            if rng.random_bool(0.25) {
                d.yaw += std::f64::consts::PI;
            }
            d.length += 0.1 * g.sample(&mut rng);
            dets.push(det(d));
            detected += 1;
        }
        if rng.random_bool(s.false_per_frame.min(1.0)) {
            let c = Vector3::new(
                rng.random_range(5.0..60.0),
                rng.random_range(-20.0..20.0),
                -0.9,
            );
            dets.push(det(Box3::new(c, 4.0, 1.8, 1.5, 0.0)));
        }
        let out = tracker.update(&dets, t);
        counter.frame(&truth, out, 2.0);
    }
    (counter.mot, detected)
}

fn det(b: Box3) -> Detection {
    Detection {
        bbox: b,
        score: 20.0,
        count: 20,
        objectness: 0.9,
        num_points: 40,
        heading_confidence: 0.5,
        confidence: 0.5,
        class: DetectionClass::Vehicle,
    }
}

#[test]
fn easy_sequence_has_no_id_switches() {
    let cars = traffic(1, 4, 3);
    let easy = setup(0.1, 0.0, 0.0, false);
    for association in [Association::CentreDistance, Association::BevIou] {
        let cfg = TrackerConfig {
            association,
            ..Default::default()
        };
        let (m, _) = run(&cars, 100, &easy, cfg, 7);
        println!("easy  {association:?}: {m:?} MOTA {:.3}", m.mota());
        assert_eq!(m.idsw, 0, "{association:?}");
        assert!(m.fp == 0, "{association:?}: {m:?}");
        // The only misses: the first min_hits - 1 frames of each car.
        assert!(m.mota() > 0.95, "{association:?}: {m:?}");
    }
}

#[test]
fn hard_sequence_with_occlusions_is_reported() {
    let cars = traffic(2, 4, 5);
    let hard = setup(0.25, 0.1, 0.5, true);
    for association in [Association::CentreDistance, Association::BevIou] {
        for (max_age, output_coasting) in [(2, false), (5, false), (5, true)] {
            let cfg = TrackerConfig {
                association,
                max_age,
                output_coasting,
                ..Default::default()
            };
            let (m, detected) = run(&cars, 150, &hard, cfg, 9);
            println!(
                "hard  {association:?} max_age {max_age} coasting {output_coasting}: {m:?} detected {detected} MOTA {:.3}",
                m.mota()
            );
            assert!(m.mota() > 0.3, "{m:?}");
            assert!(m.idsw * 20 < m.gt, "{m:?}");
        }
    }
}
