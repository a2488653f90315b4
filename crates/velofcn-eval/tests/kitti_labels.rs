//! The evaluator on genuine KITTI labels: the 13 shared sample frames (when `../shared/data/kitti` sits beside
//! the repository; KITTI is (c) Geiger, Lenz, Stiller, Urtasun, CC BY-NC-SA 3.0, "Are we ready for Autonomous
//! Driving? The KITTI Vision Benchmark Suite", CVPR 2012).

use std::path::{Path, PathBuf};
use velofcn_eval::{
    Difficulty, Kind, Metric, N_SAMPLE_PTS, Object, average_precision, evaluate, read_objects,
};

fn shared() -> Option<PathBuf> {
    let p =
        Path::new(env!("CARGO_MANIFEST_DIR")).join("../../../shared/data/kitti/training/label_2");
    if p.is_dir() {
        Some(p)
    } else {
        eprintln!("note: {} is absent; skipping", p.display());
        None
    }
}

fn frames(dir: &Path) -> Vec<Vec<Object>> {
    let mut names: Vec<PathBuf> = std::fs::read_dir(dir)
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|x| x == "txt"))
        .collect();
    names.sort();
    names
        .iter()
        .map(|p| read_objects(p, false).unwrap())
        .collect()
}

#[test]
fn ground_truth_as_results_on_the_13_frames() {
    let Some(dir) = shared() else { return };
    let gt = frames(&dir);
    assert_eq!(gt.len(), 13);
    let as_results = |keep: &dyn Fn(&Object) -> bool| -> Vec<(Vec<Object>, Vec<Object>)> {
        gt.iter()
            .map(|g| {
                let dets = g
                    .iter()
                    .filter(|o| keep(o))
                    .enumerate()
                    .map(|(k, o)| Object {
                        kind: Kind::Car,
                        score: 0.5 + 0.01 * k as f64,
                        ..*o
                    })
                    .collect();
                (g.clone(), dets)
            })
            .collect()
    };
    // Every Car found exactly: the counts of the three levels, recall 1, and the devkit's cap: n counted cars
    // reach n of the 41 recall samples, so AP11 = #{0, 4, ..} below n / 11 and AP40 = (n - 1) / 40.
    let r = evaluate(&as_results(&|o| o.kind == Kind::Car));
    let capped = |n: usize| {
        average_precision(&std::array::from_fn::<f64, N_SAMPLE_PTS, _>(|i| {
            f64::from(u8::from(i < n))
        }))
    };
    assert_eq!(capped(6), (18.181818, 12.5));
    for m in Metric::ALL {
        for (d, n) in Difficulty::ALL.iter().zip([6, 20, 22]) {
            let x = r.get(m, 0.7, *d).unwrap();
            assert_eq!((x.gt_count, x.tp, x.fp, x.fn_), (n, n, 0, 0), "{m:?} {d:?}");
            assert_eq!((x.ap11, x.ap40), capped(n), "{m:?} {d:?}");
            // The all-points AP reads the whole curve: every car found, 100 whatever n.
            let a = &x.all_points;
            assert_eq!(
                (a.ap, a.max_recall, a.tp, a.fp),
                (100.0, 1.0, n, 0),
                "{m:?} {d:?}"
            );
        }
    }
    // Vans and DontCare lines reported as cars too. The Vans are neither hits nor false positives (every
    // metric). The DontCare copies are swallowed in image space, and in BEV too: the devkit's ground polygon of a
    // DontCare line (l = w = -1 at x = z = -1000) is a unit square, so a copy covers it completely. In 3D its
    // height is -1, the vertical overlap max(0, min(y) - max(y - h)) is 0, and the copy is a false positive
    // (when tall enough in the image for the level).
    let with_vans = evaluate(&as_results(&|o| o.kind != Kind::Other));
    let n_dc: usize = gt
        .iter()
        .flatten()
        .filter(|o| o.kind == Kind::DontCare)
        .count();
    assert!(n_dc > 0);
    for d in Difficulty::ALL {
        let plain = r.get(Metric::Image, 0.7, d).unwrap();
        let tall_dc = gt
            .iter()
            .flatten()
            .filter(|o| {
                o.kind == Kind::DontCare && ((o.bbox[3] - o.bbox[1]).abs() as i32) >= d.min_height()
            })
            .count();
        assert!(tall_dc > 0, "{d:?}");
        for (m, fp) in [
            (Metric::Image, 0),
            (Metric::Bev, 0),
            (Metric::Box3d, tall_dc),
        ] {
            let x = with_vans.get(m, 0.7, d).unwrap();
            assert_eq!((x.tp, x.fp), (plain.tp, fp), "{m:?} {d:?}");
            // The same ignore rules in the all-points matching.
            let a = &x.all_points;
            assert_eq!((a.tp, a.fp), (plain.tp, fp), "{m:?} {d:?}");
            assert!(fp > 0 || a.ap == 100.0, "{m:?} {d:?}");
        }
    }
}
