//! End to end: two tiny trees on disk, measured, compared and written.

use super::*;
use nalgebra::Vector3;
use velofcn_geom::Box3;
use velofcn_kitti::{Calib, KITTI_IMAGE_SIZE, write_labels, write_velodyne};

/// The two real KITTI frames shipped as fixtures (000008 and 000217, labelled).
fn fixtures() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../velofcn-kitti/tests/fixtures/training")
}

/// A synthetic scan: rays every 0.4 deg of elevation (-24..2 deg) and 0.17 deg of azimuth over the front view,
/// hitting flat ground 1.73 m below the sensor or a wall 30 m ahead, and a car-sized block at 12 m.
pub(super) fn scan() -> Vec<[f32; 4]> {
    let car = Box3::new(Vector3::new(12.0, 0.0, -0.98), 4.0, 1.8, 1.5, 0.0);
    let mut pts = Vec::new();
    for i in 0..66 {
        let e = (-24.0 + 0.4 * f64::from(i)).to_radians();
        for j in 0..530 {
            let a = (-45.0 + 0.17 * f64::from(j)).to_radians();
            let dir = Vector3::new(e.cos() * a.cos(), e.cos() * a.sin(), e.sin());
            let ground = if dir.z < 0.0 {
                1.73 / -dir.z
            } else {
                f64::INFINITY
            };
            let wall = 30.0 / dir.x;
            let mut t = ground.min(wall);
            // The block's front face, 5 cm inside its box (x = 10 .. 14).
            let front = 10.05 / dir.x;
            if car.contains(&(dir * front), 1e-6) {
                t = t.min(front);
            }
            let p = dir * t;
            pts.push([p.x as f32, p.y as f32, p.z as f32, 0.3]);
        }
    }
    pts
}

fn write_tree(root: &Path, labelled: bool) {
    let _ = std::fs::remove_dir_all(root);
    for d in ["velodyne", "calib", "label_2"] {
        if d != "label_2" || labelled {
            std::fs::create_dir_all(root.join(d)).unwrap();
        }
    }
    let calib = Calib::kitti_like();
    let car = Box3::new(Vector3::new(12.0, 0.0, -0.98), 4.0, 1.8, 1.5, 0.0);
    let mut label = crate::result_label(&calib, &car, 1.0, KITTI_IMAGE_SIZE).unwrap();
    label.score = None;
    for id in ["000000", "000001"] {
        write_velodyne(root.join(format!("velodyne/{id}.bin")), &scan()).unwrap();
        calib.write(root.join(format!("calib/{id}.txt"))).unwrap();
    }
    if labelled {
        // Frame 000001 has no label file: it skips the car statistics.
        write_labels(root.join("label_2/000000.txt"), &[label]).unwrap();
    }
}

fn tmp(name: &str) -> PathBuf {
    std::env::temp_dir().join(format!("velofcn-realism-{name}-{}", std::process::id()))
}

#[test]
fn two_trees_give_every_statistic_a_json_and_a_picture() {
    let sim_root = tmp("sim");
    write_tree(&sim_root, true);
    let mut ticks = Vec::new();
    let real = measure_tree(&fixtures(), |i, n| ticks.push((i, n))).unwrap();
    assert_eq!(ticks, vec![(1, 2), (2, 2)]);
    assert_eq!(
        (real.frames, real.labelled_frames, real.cars.len()),
        (2, 2, 11)
    );
    let sim = measure_tree(&sim_root, |_, _| {}).unwrap();
    assert_eq!((sim.frames, sim.labelled_frames, sim.cars.len()), (2, 1, 1));
    // The synthetic block's front face fills its cells; the camera-view labels of the real cars hold points.
    assert!(sim.cars[0].points > 100, "{:?}", sim.cars[0]);
    assert!(real.cars.iter().any(|c| c.points > 100));
    let report = RealismReport::new(real, sim);
    assert_eq!(report.statistics.len(), 10);
    assert!(
        report.statistics.iter().all(|c| c.distance.is_some()),
        "{:#?}",
        report.statistics
    );
    assert_eq!(report.skipped().len(), 1);
    assert!(report.skipped()[0].starts_with("sim: 1 of 2 frames unlabelled"));
    let out = tmp("out");
    let _ = std::fs::remove_dir_all(&out);
    let (json, png) = write_report(&out, &report).unwrap();
    assert_eq!(
        (json.clone(), png.clone()),
        (out.join("realism.json"), out.join("realism.png"))
    );
    let back: RealismReport =
        serde_json::from_str(&std::fs::read_to_string(&json).unwrap()).unwrap();
    // Every number comes back (serde_json's float parsing may differ in the last bit).
    assert_eq!(back.statistics.len(), report.statistics.len());
    for (a, b) in back.statistics.iter().zip(&report.statistics) {
        assert_eq!(
            (&a.key, &a.verdict, &a.real, &a.sim),
            (&b.key, &b.verdict, &b.real, &b.sim)
        );
        assert!((a.distance.unwrap() - b.distance.unwrap()).abs() < 1e-12);
    }
    assert_eq!(back.real.map.row_fill.len(), 64);
    let text = std::fs::read_to_string(&json).unwrap();
    for key in [
        "row_fill",
        "empty_runs",
        "car_points",
        "ground_roughness",
        "intensity",
        "shadow_rows",
    ] {
        assert!(text.contains(key), "{key}");
    }
    let dec = png::Decoder::new(std::io::BufReader::new(std::fs::File::open(&png).unwrap()));
    let info = dec.read_info().unwrap();
    assert_eq!(
        (info.info().width, info.info().height),
        (1360, 34 + 3 * 240)
    );
    let table = format_table(&report.statistics);
    assert_eq!(table.lines().count(), 11);
    assert!(table.starts_with("statistic"));
    std::fs::remove_dir_all(&sim_root).unwrap();
    std::fs::remove_dir_all(&out).unwrap();
}

#[test]
fn unlabelled_trees_skip_the_car_statistics_and_say_so() {
    let root = tmp("testing");
    write_tree(&root, false);
    let real = measure_tree(&root, |_, _| {}).unwrap();
    assert_eq!((real.frames, real.labelled_frames), (2, 0));
    let sim = measure_tree(&fixtures(), |_, _| {}).unwrap();
    let report = RealismReport::new(real, sim);
    for c in report
        .statistics
        .iter()
        .filter(|c| c.key.starts_with("car_"))
    {
        assert_eq!(c.distance, None);
        assert_eq!(c.verdict, "n/a: the real tree has no labelled frames");
        assert_eq!(c.real, "unlabelled");
    }
    assert!(report.skipped()[0].starts_with("real: 2 of 2 frames unlabelled"));
    // The same tree against itself: every other distance is 0 and every verdict close.
    let same = RealismReport::new(report.real.clone(), report.real.clone());
    for c in same
        .statistics
        .iter()
        .filter(|c| !c.key.starts_with("car_"))
    {
        assert_eq!(c.distance, Some(0.0), "{c:?}");
        assert!(c.verdict.ends_with(": close"), "{c:?}");
    }
    let out = tmp("out-testing");
    write_report(&out, &report).unwrap();
    assert!(out.join("realism.png").is_file() && out.join("realism.json").is_file());
    std::fs::remove_dir_all(&root).unwrap();
    std::fs::remove_dir_all(&out).unwrap();
}

#[test]
fn an_unwritable_output_names_the_path() {
    let root = tmp("blocked");
    let _ = std::fs::remove_dir_all(&root);
    std::fs::create_dir_all(&root).unwrap();
    // A file where the output folder should be.
    let out = root.join("out");
    std::fs::write(&out, b"x").unwrap();
    let t = measure_tree(&fixtures(), |_, _| {}).unwrap();
    let e = write_report(&out, &RealismReport::new(t.clone(), t))
        .unwrap_err()
        .to_string();
    assert!(e.contains("velofcn-realism-blocked"), "{e}");
    std::fs::remove_dir_all(&root).unwrap();
}
