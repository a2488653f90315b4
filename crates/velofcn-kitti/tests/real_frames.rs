//! The readers against genuine KITTI frames: the two fixtures (always) and the 13 shared sample frames (when
//! `../shared/data/kitti` sits beside the repository).

use nalgebra::Vector3;
use std::path::{Path, PathBuf};
use velofcn_geom::Box3;
use velofcn_kitti::{Calib, Dataset, Frame, KITTI_IMAGE_SIZE, Label, ObjectType, read_labels};

fn fixtures() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures/training")
}

fn shared() -> Option<PathBuf> {
    let p = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../../shared/data/kitti/training");
    if p.is_dir() {
        Some(p)
    } else {
        println!(
            "note: {} is absent; skipping the 13-frame checks",
            p.display()
        );
        None
    }
}

fn count(labels: &[Label], kind: ObjectType) -> usize {
    labels.iter().filter(|l| l.kind == kind).count()
}

fn points_in(b: &Box3, points: &[[f32; 4]]) -> usize {
    points
        .iter()
        .filter(|p| {
            let v = Vector3::new(f64::from(p[0]), f64::from(p[1]), f64::from(p[2]));
            b.contains(&v, 0.0)
        })
        .count()
}

fn iou_2d(a: &[f64; 4], b: &[f64; 4]) -> f64 {
    let iw = (a[2].min(b[2]) - a[0].max(b[0])).max(0.0);
    let ih = (a[3].min(b[3]) - a[1].max(b[1])).max(0.0);
    let inter = iw * ih;
    let area = |r: &[f64; 4]| (r[2] - r[0]) * (r[3] - r[1]);
    inter / (area(a) + area(b) - inter)
}

fn median(v: &mut [f64]) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

/// Reads every frame, checking `points = bytes / 16` against the file size.
fn read_all(ds: &Dataset) -> Vec<Frame> {
    ds.ids()
        .iter()
        .map(|id| {
            let f = ds.frame(id).unwrap();
            let bytes = std::fs::metadata(ds.velodyne_path(id)).unwrap().len();
            assert_eq!(f.points.len() as u64, bytes / 16, "{id}");
            assert_eq!(bytes % 16, 0);
            f
        })
        .collect()
}

#[test]
fn fixture_tree_lists_and_reads_exactly() {
    let ds = Dataset::open(fixtures()).unwrap();
    assert_eq!(ds.ids(), ["000008", "000217"]);
    assert!(ds.has_labels());
    let frames = read_all(&ds);
    assert_eq!(frames[0].points.len(), 1_960_880 / 16);
    assert_eq!(frames[1].points.len(), 1_952_576 / 16);
    let (a, b) = (&frames[0].labels, &frames[1].labels);
    assert_eq!(
        (
            count(a, ObjectType::Car),
            count(a, ObjectType::DontCare),
            a.len()
        ),
        (6, 4, 10)
    );
    assert_eq!(
        (
            count(b, ObjectType::Car),
            count(b, ObjectType::Cyclist),
            count(b, ObjectType::Van),
            b.len()
        ),
        (5, 2, 1, 8)
    );
    assert_eq!(frames[0].calib, Calib::kitti_like());
    // Every coordinate of these scans is finite and the reflectance is in [0, 1].
    for f in &frames {
        assert!(f.points.iter().all(|p| p.iter().all(|v| v.is_finite())));
        assert!(f.points.iter().all(|p| (0.0..=1.0).contains(&p[3])));
    }
    assert!(matches!(
        ds.frame("000001"),
        Err(velofcn_kitti::KittiError::UnknownFrame { .. })
    ));
}

#[test]
fn label_lines_are_written_back_as_kitti_wrote_them() {
    for id in ["000008", "000217"] {
        let path = fixtures().join(format!("label_2/{id}.txt"));
        let text = std::fs::read_to_string(&path).unwrap();
        let labels = read_labels(&path).unwrap();
        for (line, l) in text.lines().zip(&labels) {
            let back = velofcn_kitti::parse_label_line(&l.to_line(), &path, 1).unwrap();
            assert_eq!(&back, l);
            if l.kind != ObjectType::DontCare {
                // KITTI writes DontCare's placeholders as "-1 -10"; every real object line is `%.2f` throughout.
                assert_eq!(l.to_line(), line);
            }
        }
    }
}

/// Checks the conversions on real frames and returns (points in each Car box with its distance, 2D IoUs).
fn check_cars(frames: &[Frame]) -> (Vec<(f64, usize)>, Vec<f64>) {
    let mut in_box = Vec::new();
    let mut ious = Vec::new();
    let (mut right, mut turned) = (0usize, 0usize);
    for f in frames {
        for l in f.labels.iter().filter(|l| l.kind == ObjectType::Car) {
            let b = f.calib.label_to_box(l);
            let n = points_in(&b, &f.points);
            in_box.push((b.center.xy().norm(), n));
            right += n;
            turned += points_in(
                &Box3 {
                    yaw: b.yaw + std::f64::consts::FRAC_PI_2,
                    ..b
                },
                &f.points,
            );
            // alpha as KITTI computes it, up to the labels' two decimals (0.005 each on alpha and rotation_y).
            let (loc, dims, ry, alpha) = f.calib.box_to_label_fields(&b);
            let d_alpha = velofcn_geom::wrap_angle(alpha - l.alpha).abs();
            assert!(d_alpha < 0.0105, "{}: alpha {alpha} vs {}", f.id, l.alpha);
            assert!(velofcn_geom::wrap_angle(ry - l.rotation_y).abs() < 1e-3);
            for k in 0..3 {
                assert!((loc[k] - l.location[k]).abs() < 1e-9 && dims[k] == l.dimensions[k]);
            }
            let bb = f.calib.project_box_to_image(&b, KITTI_IMAGE_SIZE).unwrap();
            ious.push(iou_2d(&bb, &l.bbox));
        }
    }
    // The right heading puts far more of each car's points inside its box than a box turned by 90 degrees.
    assert!(right as f64 > 1.3 * turned as f64, "{right} vs {turned}");
    (in_box, ious)
}

#[test]
fn car_boxes_hold_their_points_and_project_onto_their_2d_boxes() {
    let ds = Dataset::open(fixtures()).unwrap();
    let (in_box, mut ious) = check_cars(&read_all(&ds));
    assert_eq!(in_box.len(), 11);
    for &(d, n) in &in_box {
        assert!(n >= 1, "an empty Car box at {d:.1} m");
        if d < 20.0 {
            assert!(n >= 200, "only {n} points in a Car box at {d:.1} m");
        }
    }
    let m = median(&mut ious);
    println!("fixtures: median 2D IoU (projected 3D box vs label bbox) over 11 Cars: {m:.3}");
    assert!(m > 0.7, "median IoU {m}");
}

#[test]
fn the_thirteen_shared_frames_read_exactly() {
    let Some(root) = shared() else { return };
    let ds = Dataset::open(&root).unwrap();
    assert_eq!(ds.len(), 13);
    let frames = read_all(&ds);
    let cars: usize = frames
        .iter()
        .map(|f| count(&f.labels, ObjectType::Car))
        .sum();
    let vans: usize = frames
        .iter()
        .map(|f| count(&f.labels, ObjectType::Van))
        .sum();
    assert_eq!((cars, vans), (35, 1));
    let (mut in_box, mut ious) = check_cars(&frames);
    in_box.sort_by(|a, b| a.0.total_cmp(&b.0));
    println!("points inside each Car box by distance (13 shared frames):");
    for (lo, hi) in [
        (0.0, 10.0),
        (10.0, 20.0),
        (20.0, 30.0),
        (30.0, 40.0),
        (40.0, 60.0),
        (60.0, 100.0),
    ] {
        let mut n: Vec<f64> = in_box
            .iter()
            .filter(|(d, _)| (lo..hi).contains(d))
            .map(|&(_, n)| n as f64)
            .collect();
        if n.is_empty() {
            continue;
        }
        let (min, max) = (
            n.iter().cloned().fold(f64::MAX, f64::min),
            n.iter().cloned().fold(0.0, f64::max),
        );
        let k = n.len();
        println!(
            "  {lo:>3}-{hi:<3} m: {k} cars, median {}, min {min}, max {max}",
            median(&mut n)
        );
    }
    assert!(in_box.iter().all(|&(_, n)| n >= 1));
    let m = median(&mut ious);
    let worst = ious.first().copied().unwrap_or(0.0);
    println!("13 frames: median 2D IoU over 35 Cars: {m:.3} (lowest {worst:.3})");
    assert!(m > 0.7);
    // calib/000000.txt lacks the final empty line and still reads.
    let c0 = std::fs::read_to_string(ds.calib_path("000000")).unwrap();
    assert!(!c0.ends_with("\n\n"));
    assert!(Calib::read(ds.calib_path("000000")).is_ok());
}
