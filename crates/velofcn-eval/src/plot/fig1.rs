//! The four panels of the paper's Fig. 1 for one frame.

use super::{
    BevView, BoxLayer, CANDIDATE, DETECTION, GROUND_TRUTH, GROUND_TRUTH_OTHER, bev_png, map_png,
};
use crate::EvalError;
use std::path::{Path, PathBuf};
use velofcn_geom::{Box3, Plane, PointMapRef};

/// What the four panels show, beside the point map itself.
#[derive(Debug, Clone, Copy)]
pub struct Fig1<'a> {
    /// The front-view point map of the frame (panel a reads its d plane; c and d draw its points).
    pub map: PointMapRef<'a>,
    /// The vehicle-confidence plane (softmax channel 1), `rows x cols`.
    pub objectness: &'a [f32],
    /// Every candidate box before NMS (panel c).
    pub candidates: &'a [Box3],
    /// The boxes after NMS (panel d).
    pub detections: &'a [Box3],
    /// Ground-truth Car boxes, lidar frame.
    pub gt_cars: &'a [Box3],
    /// Other ground-truth vehicles (Van, Truck), lidar frame.
    pub gt_other: &'a [Box3],
}

/// The d value drawn darkest in panel (a), metres; nearer points are brighter.
pub const DEPTH_FAR_M: f64 = 80.0;

/// Writes `{prefix}-a_depth.png`, `{prefix}-b_objectness.png`, `{prefix}-c_candidates{stage}.png` and
/// `{prefix}-d_detections{stage}.png` into `dir` and returns their paths (`velofcn eval` passes
/// `kitti-000008` and `-pipeline`, say: panels c and d depend on the detection stage, a and b do not).
///
/// (a) the d channel, one cell = 2 x 4 pixels, near bright / far ([`DEPTH_FAR_M`]) dark, empty cells black;
/// (b) the vehicle confidence 0..1 on the same grid (empty cells black); (c) and (d) a bird's-eye view
/// ([`BevView::default`]) of the map's points, the candidates (c) or the detections (d), and the ground truth
/// drawn last so that it stays visible. Colours: see [`crate::plot`].
pub fn write_fig1(
    dir: &Path,
    prefix: &str,
    stage: &str,
    fig: &Fig1<'_>,
) -> Result<[PathBuf; 4], EvalError> {
    let (rows, cols) = (fig.map.rows(), fig.map.cols());
    let mask = fig.map.plane(Plane::Mask);
    let paths = [
        "a_depth".to_string(),
        "b_objectness".to_string(),
        format!("c_candidates{stage}"),
        format!("d_detections{stage}"),
    ]
    .map(|s| dir.join(format!("{prefix}-{s}.png")));
    map_png(
        &paths[0],
        &format!("(a) point map, d channel: near bright, {DEPTH_FAR_M:.0} m and beyond dark"),
        rows,
        cols,
        fig.map.plane(Plane::D),
        mask,
        DEPTH_FAR_M,
        0.0,
        (2, 4),
    )?;
    map_png(
        &paths[1],
        "(b) vehicle confidence: 0 dark blue, 1 yellow",
        rows,
        cols,
        fig.objectness,
        mask,
        0.0,
        1.0,
        (2, 4),
    )?;
    let (xs, ys) = (fig.map.plane(Plane::X), fig.map.plane(Plane::Y));
    let points: Vec<[f64; 2]> = (0..rows * cols)
        .filter(|&k| fig.map.is_valid(k))
        .map(|k| [f64::from(xs[k]), f64::from(ys[k])])
        .collect();
    let gt = [
        BoxLayer {
            boxes: fig.gt_other,
            color: GROUND_TRUTH_OTHER,
            thick: 2,
        },
        BoxLayer {
            boxes: fig.gt_cars,
            color: GROUND_TRUTH,
            thick: 2,
        },
    ];
    let view = BevView::default();
    let cand = BoxLayer {
        boxes: fig.candidates,
        color: CANDIDATE,
        thick: 1,
    };
    let truth = "ground truth green (Car), olive (Van, Truck)";
    let caption = format!("(c) {} candidate boxes red; {truth}", fig.candidates.len());
    bev_png(&paths[2], &caption, &view, &points, &[cand, gt[0], gt[1]])?;
    let det = BoxLayer {
        boxes: fig.detections,
        color: DETECTION,
        thick: 3,
    };
    let caption = format!("(d) {} boxes after NMS blue; {truth}", fig.detections.len());
    bev_png(&paths[3], &caption, &view, &points, &[det, gt[0], gt[1]])?;
    Ok(paths)
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Vector3;
    use velofcn_geom::{PLANES, Projector, ProjectorConfig};

    #[test]
    fn writes_four_panels_of_the_right_sizes() {
        let proj = Projector::new(ProjectorConfig::default()).unwrap();
        let points: Vec<[f32; 4]> = (0..200)
            .map(|i| [10.0 + i as f32 * 0.1, -2.0 + i as f32 * 0.02, -1.0, 0.3])
            .collect();
        let (map, _) = proj.project(&points);
        let view = map.view();
        assert_eq!(view.data().len(), PLANES * 64 * 512);
        let obj = vec![0.7f32; 64 * 512];
        let car = [Box3::new(Vector3::new(15.0, 0.0, -0.8), 4.0, 1.8, 1.5, 0.1)];
        let dir = std::env::temp_dir().join(format!("velofcn-eval-fig1-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let fig = Fig1 {
            map: view,
            objectness: &obj,
            candidates: &car,
            detections: &car,
            gt_cars: &car,
            gt_other: &[],
        };
        let paths = write_fig1(&dir, "f", "-pipeline", &fig).unwrap();
        assert!(
            paths[0].ends_with("f-a_depth.png")
                && paths[3].ends_with("f-d_detections-pipeline.png")
        );
        let size = |p: &Path| {
            let d = png::Decoder::new(std::io::BufReader::new(std::fs::File::open(p).unwrap()));
            let r = d.read_info().unwrap();
            (r.info().width, r.info().height)
        };
        assert_eq!(size(&paths[0]), (1024, 256));
        assert_eq!(size(&paths[1]), (1024, 256));
        assert_eq!(size(&paths[2]), (800, 700));
        let bad = Fig1 {
            objectness: &obj[..10],
            ..fig
        };
        assert!(write_fig1(&dir, "g", "", &bad).is_err());
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
