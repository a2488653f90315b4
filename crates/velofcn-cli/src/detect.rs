//! `velofcn detect`: the network and the pipeline's detection stage on a folder of scans, to KITTI result files,
//! bird's-eye-view pictures and a JSON summary.

use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::{Context, bail};
use serde::Serialize;
use velofcn_config::PipelineConfig;
use velofcn_detector::Detector;
use velofcn_eval::plot::{BevView, BoxLayer, DETECTION, bev_png};
use velofcn_eval::result_label;
use velofcn_fcn::{BoxHeadContext, Fcn, FcnConfig, Int8Calibration};
use velofcn_geom::{Box3, Plane, PointMapRef, Projector};
use velofcn_kitti::{Calib, KITTI_IMAGE_SIZE, Label, ObjectType, read_velodyne, velodyne_scans};

use crate::pseudo::{PseudoCounts, PseudoLabels};

/// Filled map cells below which a scan does not look like a 64-laser sensor's (an HDL-64E fills about 20,000
/// of the 32,768 cells of the 64 x 512 front view; a VLP-16 about 1,700).
pub const SPARSE_CELLS: usize = 10_000;

/// Detect cars in a folder of scans (or a KITTI tree): KITTI result files, bird's-eye views, a JSON summary.
///
/// Runs the projection, the network and the pipeline's detection stage (the `[projection]` and `[detect]`
/// tables of the pipeline config, as `velofcn eval` runs them) on every scan.
///
/// DATA is a folder of KITTI velodyne `.bin` scans (float32 x y z reflectance, as `velofcn decode --out DATA`
/// writes them), or a KITTI tree with `velodyne/` (and optionally `calib/`, as `velofcn simulate` writes it).
/// Writes into OUT:
///
/// - `data/NNNNNN.txt`: one KITTI result file per scan, 16 columns, one `Car` line per detection, score last
///   (the detector's). With `DATA/calib/NNNNNN.txt` the boxes are in KITTI's camera frame (location the bottom
///   centre in the rectified camera frame, rotation_y about camera y, the 2D box in the left image; `-1 -1 -1 -1`
///   when the box does not reach the image), the files `velofcn eval --results` and the KITTI devkit read.
///   Without `calib/` they are in the lidar frame: location the bottom-face centre (x forward, y left, z up,
///   metres), rotation_y the yaw about +z from +x, alpha -10 and the 2D box `-1 -1 -1 -1`.
/// - `bev/NNNNNN.png`: a bird's-eye view of the scan's points in the map and the detections (blue), 0-70 m
///   ahead, 40 m either side.
/// - `summary.json`: the model, the config, the frame of the boxes, and per frame the points, filled map
///   cells, detections and the milliseconds of projection, network, detection and in all.
///
/// Warns when scans fill fewer than 10,000 of the map's cells: the network was made for a 64-laser sensor
/// (an HDL-64E fills about 20,000 of the 32,768 cells, a VLP-16 about 1,700).
#[derive(clap::Args, Debug)]
#[command(
    after_help = "Examples (from the repository root):\n  velofcn simulate --out /tmp/sim --frames 2\n  \
velofcn detect --data /tmp/sim/training --out /tmp/det          (camera frame: the tree has calib/)\n  \
velofcn decode --source pcap:drive.pcap --calib 64e_s3.xml --out scans/\n  \
velofcn detect --data scans --out det                          (lidar frame)"
)]
pub struct Args {
    /// A folder of `.bin` scans, or a KITTI tree with `velodyne/` (and `calib/`).
    #[arg(long)]
    pub data: PathBuf,
    /// Output folder.
    #[arg(long)]
    pub out: PathBuf,
    /// Model weights (safetensors) [default: the pipeline config's `[model] path`].
    #[arg(long)]
    pub model: Option<PathBuf>,
    /// The pipeline config whose `[projection]` and `[detect]` tables are used (found in the working folder,
    /// else beside the installation).
    #[arg(long, default_value = "config/pipeline.toml")]
    pub config: PathBuf,
    /// Threads for the network's matrix products (1 = sequential).
    #[arg(long, default_value_t = 1)]
    pub threads: usize,
    /// Self-training: also write a KITTI training tree here (`velodyne/`, `calib/`, `label_2/`) labelled by these
    /// detections, for `velofcn train --pseudo DIR`. Needs DATA/calib/.
    #[arg(long, value_name = "DIR")]
    pub pseudo_labels: Option<PathBuf>,
    /// With --pseudo-labels: detections at or above this confidence become `Car` labels.
    #[arg(long, default_value_t = 0.5, requires = "pseudo_labels")]
    pub keep_confidence: f32,
    /// With --pseudo-labels: detections at or above this confidence (and below --keep-confidence) become `Van`
    /// labels, which the loss ignores; lower ones are not written, so their cells are taught as background.
    #[arg(long, default_value_t = 0.1, requires = "pseudo_labels")]
    pub ignore_confidence: f32,
}

/// One frame of the summary.
#[derive(Serialize)]
struct FrameSummary {
    id: String,
    points: usize,
    filled_cells: usize,
    detections: usize,
    project_ms: f64,
    network_ms: f64,
    detect_ms: f64,
    total_ms: f64,
}

#[derive(Serialize)]
struct Summary<'a> {
    data: String,
    model: String,
    config: String,
    /// `camera` or `lidar`.
    boxes_frame: &'static str,
    frames: usize,
    detections: usize,
    sparse_frames: usize,
    mean_ms: Means,
    per_frame: &'a [FrameSummary],
}

#[derive(Serialize)]
struct Means {
    project: f64,
    network: f64,
    detect: f64,
    total: f64,
}

fn ms(t: Instant) -> f64 {
    t.elapsed().as_secs_f64() * 1e3
}

/// The result line of a lidar-frame box in the lidar frame (no calibration).
fn lidar_label(b: &Box3, score: f64) -> Label {
    Label {
        kind: ObjectType::Car,
        truncated: -1.0,
        occluded: Label::OCCLUDED_UNSET,
        alpha: -10.0,
        bbox: [-1.0; 4],
        dimensions: [b.height, b.width, b.length],
        location: [b.center.x, b.center.y, b.center.z - b.height / 2.0],
        rotation_y: b.yaw,
        score: Some(score),
    }
}

/// The network as the pipeline config runs it in infer: its `[infer]` box head (dense or sparse) and precision
/// (f32, or the int8 trunk with the config's calibration).
pub(crate) fn pipeline_network(
    model: &FcnConfig,
    cfg: &PipelineConfig,
    rows: usize,
    cols: usize,
) -> anyhow::Result<BoxHeadContext> {
    let mut ctx = BoxHeadContext::new(model, rows, cols, cfg.sparse_box_head())?;
    ctx.set_int8(
        cfg.int8_act_max()
            .map(|act_max| Int8Calibration { act_max }),
    )?;
    Ok(ctx)
}

/// The result line of a lidar-frame box in the camera frame of `calib`, also when it does not reach the image.
pub(crate) fn camera_label(calib: &Calib, b: &Box3, score: f64) -> Label {
    result_label(calib, b, score, KITTI_IMAGE_SIZE).unwrap_or_else(|| {
        let (location, dimensions, rotation_y, alpha) = calib.box_to_label_fields(b);
        Label {
            kind: ObjectType::Car,
            truncated: -1.0,
            occluded: Label::OCCLUDED_UNSET,
            alpha,
            bbox: [-1.0; 4],
            dimensions,
            location,
            rotation_y,
            score: Some(score),
        }
    })
}

fn create(dir: &Path) -> anyhow::Result<()> {
    std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))
}

/// Runs the command.
pub fn run(args: Args) -> anyhow::Result<()> {
    let (cfg, found) = PipelineConfig::find_and_load(&args.config)?;
    let model = args.model.clone().unwrap_or_else(|| cfg.model.path.clone());
    let fcn = Fcn::load(&model).with_context(|| format!("loading model {}", model.display()))?;
    let scans = velodyne_scans(&args.data)
        .with_context(|| format!("listing the scans of {}", args.data.display()))?;
    if scans.is_empty() {
        bail!(
            "no .bin scans in {} (nor in {}/velodyne)",
            args.data.display(),
            args.data.display()
        );
    }
    let calib_dir = args.data.join("calib");
    let camera = calib_dir.is_dir();
    eprintln!(
        "config {} (from the {}), model {}; {} scans, boxes in the {} frame",
        found.path.display(),
        found.from,
        model.display(),
        scans.len(),
        if camera {
            "camera (calib/ found)"
        } else {
            "lidar (no calib/)"
        }
    );
    let projector = Projector::new(cfg.projection)?;
    let (rows, cols) = (projector.rows(), projector.cols());
    let n = rows * cols;
    let mut ctx = pipeline_network(fcn.config(), &cfg, rows, cols)
        .with_context(|| format!("the model {} at {rows} x {cols}", model.display()))?;
    let (n_obj, n_box) = ctx.output_lens();
    let (mut obj, mut boxes) = (vec![0.0f32; n_obj], vec![0.0f32; n_box]);
    let mut detector = Detector::new(cfg.detect)?;
    let par = velofcn_fcn::par_for(args.threads);
    let (data_dir, bev_dir) = (args.out.join("data"), args.out.join("bev"));
    create(&data_dir)?;
    create(&bev_dir)?;
    let pseudo = match &args.pseudo_labels {
        Some(dir) if !camera => bail!(
            "--pseudo-labels {}: {} has no calib/, and labels are written in the camera frame",
            dir.display(),
            args.data.display()
        ),
        Some(dir) => Some(PseudoLabels::create(
            dir,
            args.keep_confidence,
            args.ignore_confidence,
        )?),
        None => None,
    };
    let mut pseudo_counts = PseudoCounts::default();
    let view = BevView::default();
    let mut map = vec![0.0f32; projector.map_len()];
    let mut frames = Vec::with_capacity(scans.len());
    for scan in &scans {
        let id = scan
            .file_stem()
            .and_then(|s| s.to_str())
            .with_context(|| format!("{}: not a UTF-8 file name", scan.display()))?
            .to_string();
        let calib_file = calib_dir.join(format!("{id}.txt"));
        let calib = if camera {
            Some(
                Calib::read(&calib_file)
                    .with_context(|| format!("calibration of {}", scan.display()))?,
            )
        } else {
            None
        };
        let t0 = Instant::now();
        let points = read_velodyne(scan)?;
        let t = Instant::now();
        let stats = projector
            .project_into(&points, &mut map)
            .with_context(|| format!("projecting {}", scan.display()))?;
        let project_ms = ms(t);
        if stats.kept < SPARSE_CELLS {
            eprintln!(
                "warning: {}: {} of the {n} map cells filled (a 64-laser HDL-64E fills about 20,000, a VLP-16 \
                 about 1,700): the network was trained on 64-laser scans, its detections here are unreliable",
                scan.display(),
                stats.kept
            );
        }
        let t = Instant::now();
        let pm = PointMapRef::new(rows, cols, &map)?;
        ctx.forward_into(
            &fcn,
            pm.fcn_input(),
            pm.plane(Plane::Mask),
            &mut obj,
            &mut boxes,
            par,
        )
        .with_context(|| format!("the network on {}", scan.display()))?;
        let network_ms = ms(t);
        let t = Instant::now();
        let dets = detector
            .detect(pm, &obj, &boxes)
            .with_context(|| format!("detecting in {}", scan.display()))?;
        let detect_ms = ms(t);
        let total_ms = ms(t0);
        let mut text = String::new();
        for d in dets {
            let score = f64::from(d.score);
            let label = match &calib {
                Some(c) => camera_label(c, &d.bbox, score),
                None => lidar_label(&d.bbox, score),
            };
            text.push_str(&label.to_line());
            text.push('\n');
        }
        let txt = data_dir.join(format!("{id}.txt"));
        std::fs::write(&txt, text).with_context(|| format!("writing {}", txt.display()))?;
        if let (Some(p), Some(c)) = (&pseudo, &calib) {
            let n = p.write(&id, scan, &calib_file, c, dets)?;
            pseudo_counts.cars += n.cars;
            pseudo_counts.ignored += n.ignored;
        }
        let boxes: Vec<Box3> = dets.iter().map(|d| d.bbox).collect();
        let (xs, ys) = (pm.plane(Plane::X), pm.plane(Plane::Y));
        let cloud: Vec<[f64; 2]> = (0..n)
            .filter(|&k| pm.is_valid(k))
            .map(|k| [f64::from(xs[k]), f64::from(ys[k])])
            .collect();
        let png = bev_dir.join(format!("{id}.png"));
        let layer = BoxLayer {
            boxes: &boxes,
            color: DETECTION,
            thick: 3,
        };
        let caption = format!("{id}: {} detections (blue)", boxes.len());
        bev_png(&png, &caption, &view, &cloud, &[layer])
            .with_context(|| format!("writing {}", png.display()))?;
        println!(
            "{id}  {:>6} points  {:>5} cells  {:>3} detections  {total_ms:>7.1} ms",
            points.len(),
            stats.kept,
            boxes.len()
        );
        frames.push(FrameSummary {
            id,
            points: points.len(),
            filled_cells: stats.kept,
            detections: boxes.len(),
            project_ms,
            network_ms,
            detect_ms,
            total_ms,
        });
    }
    let k = frames.len() as f64;
    let mean = |f: fn(&FrameSummary) -> f64| frames.iter().map(f).sum::<f64>() / k;
    let summary = Summary {
        data: args.data.display().to_string(),
        model: model.display().to_string(),
        config: found.path.display().to_string(),
        boxes_frame: if camera { "camera" } else { "lidar" },
        frames: frames.len(),
        detections: frames.iter().map(|f| f.detections).sum(),
        sparse_frames: frames
            .iter()
            .filter(|f| f.filled_cells < SPARSE_CELLS)
            .count(),
        mean_ms: Means {
            project: mean(|f| f.project_ms),
            network: mean(|f| f.network_ms),
            detect: mean(|f| f.detect_ms),
            total: mean(|f| f.total_ms),
        },
        per_frame: &frames,
    };
    let json = args.out.join("summary.json");
    std::fs::write(&json, serde_json::to_string_pretty(&summary)?)
        .with_context(|| format!("writing {}", json.display()))?;
    if let Some(dir) = &args.pseudo_labels {
        eprintln!(
            "pseudo-labels in {}: {} cars (confidence >= {}), {} ignored boxes (>= {})",
            dir.display(),
            pseudo_counts.cars,
            args.keep_confidence,
            pseudo_counts.ignored,
            args.ignore_confidence
        );
    }
    if summary.sparse_frames > 0 {
        eprintln!(
            "warning: {} of {} scans filled fewer than {SPARSE_CELLS} map cells: not a 64-laser sensor?",
            summary.sparse_frames, summary.frames
        );
    }
    eprintln!(
        "{} frames, {} detections, {:.1} ms a frame (network {:.1}); wrote {}, {} and {}",
        summary.frames,
        summary.detections,
        summary.mean_ms.total,
        summary.mean_ms.network,
        data_dir.display(),
        bev_dir.display(),
        json.display()
    );
    Ok(())
}
