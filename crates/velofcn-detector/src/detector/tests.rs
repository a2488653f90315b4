use super::*;

/// Ten candidates on a car's surface, every one predicting the same too-small box (centre 10 m ahead, 2 x 1 m)
/// that contains none of their points: the paper's removal keeps one box per candidate; `centre_reach`
/// removes them all with the first pick.
#[test]
fn centre_reach_removes_candidates_whose_box_centre_is_inside_the_pick() {
    let b = velofcn_geom::Box3::new(Vector3::new(10.0, 0.0, -1.0), 2.0, 1.0, 1.5, 0.0);
    let mut flat = [0.0; CODE];
    for (k, c) in b.corners().iter().enumerate() {
        flat[3 * k..3 * k + 3].copy_from_slice(c.as_slice());
    }
    let cands: Vec<Candidate> = (0..10)
        .map(|i| Candidate {
            cell: i,
            // On a surface 1.2-1.4 m beside the box: outside it, within 3 m of its extent.
            point: Vector3::new(8.0 + 0.4 * i as f64, 1.2 + 0.02 * i as f64, -1.0),
            objectness: 0.9,
            flip: 0.5,
            corners: flat,
            score: 0,
        })
        .collect();
    let run = |centre_reach| {
        let mut d = Detector::new(DetectConfig {
            centre_reach,
            ..DetectConfig::default()
        })
        .unwrap();
        d.run_nms(&cands).len()
    };
    assert_eq!(run(0.0), 10);
    assert_eq!(run(3.0), 1);
}
