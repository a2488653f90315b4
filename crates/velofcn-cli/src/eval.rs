//! `velofcn eval`: KITTI-style Car AP/AOS of a model (or of an existing results folder) on a KITTI tree.

use std::collections::BTreeSet;
use std::path::{Path, PathBuf};

use anyhow::{Context, bail};
use clap::ValueEnum;
use indicatif::{ProgressBar, ProgressStyle};
use velofcn_detect::{DetectConfig, Detector, PointFitConfig, Refine};
use velofcn_eval::plot::{Fig1, write_fig1};
use velofcn_eval::{Object, evaluate, parse_object_line, read_objects, result_label};
use velofcn_fcn::{Fcn, InferenceContext, Par};
use velofcn_geom::{Box3, PLANES, PointMapRef, Projector, ProjectorConfig};
use velofcn_kitti::{Dataset, KITTI_IMAGE_SIZE, ObjectType};

/// Evaluate Car detections the way the KITTI object devkit does: AP/AOS in image space, bird's-eye view and 3D,
/// Easy/Moderate/Hard, 11- and 40-point AP, at IoU 0.7 and 0.5.
///
/// With `--model`, runs the network and the detector on every frame and writes `OUT/data/NNNNNN.txt` (16-column
/// devkit result lines, the 2D box from the projected 3D box), then evaluates those files. With `--results`,
/// evaluates an existing results folder against `DATA/label_2` (to compare with the official devkit or any
/// other evaluator on the same files). Writes `OUT/metrics.json`, `OUT/pr_{metric}_{iou}.png` and, for each
/// `--figure-frame`, the four panels of Fig. 1 as `OUT/fig1_ID_{a,b,c,d}_*.png`.
#[derive(clap::Args, Debug)]
#[command(
    after_help = "Examples:\n  velofcn eval --data ../shared/data/kitti --model models/velofcn.safetensors --out eval/kitti \
--figure-frame 000008\n  velofcn eval --data kitti/training --results eval/kitti/data --out eval/recheck"
)]
pub struct Args {
    /// KITTI `training/` tree: `velodyne/`, `calib/`, `label_2/`.
    #[arg(long)]
    pub data: PathBuf,
    /// Model weights (safetensors, as written by `velofcn train`).
    #[arg(long, required_unless_present = "results", conflicts_with = "results")]
    pub model: Option<PathBuf>,
    /// Evaluate this folder of result files (`NNNNNN.txt`, 16 columns) instead of running a model.
    #[arg(long)]
    pub results: Option<PathBuf>,
    /// Output folder.
    #[arg(long)]
    pub out: PathBuf,
    /// Frame-id list (one id a line): evaluate only these frames.
    #[arg(long)]
    pub ids: Option<PathBuf>,
    /// Draw the four panels of Fig. 1 for this frame (repeatable; needs `--model`).
    #[arg(long = "figure-frame")]
    pub figure_frames: Vec<String>,
    /// Detection confidence written as the 16th column (the devkit ranks by it).
    #[arg(long, value_enum, default_value_t = ScoreArg::Detector)]
    pub score: ScoreArg,
    /// Vehicle probability a cell needs to become a candidate.
    #[arg(long, default_value_t = DetectConfig::default().objectness_threshold)]
    pub objectness_threshold: f32,
    /// NMS radius delta: L2 distance between two candidates' 24-d corner vectors, metres.
    #[arg(long, default_value_t = DetectConfig::default().delta)]
    pub delta: f64,
    /// How a picked box is made: `none` (the paper: the pick's own corners) or `mean` (the mean of the
    /// corner vectors of its neighbours within delta; not in the paper).
    #[arg(long, value_enum, default_value_t = RefineArg::None)]
    pub refine: RefineArg,
    /// Also remove, after each pick, the candidates whose own box centre lies inside the picked box, searching
    /// this many metres around it (0: off, the paper; see `DetectConfig::centre_reach`).
    #[arg(long, default_value_t = DetectConfig::default().centre_reach)]
    pub centre_reach: f64,
    /// Refit each detection's heading, size and sensor-facing faces to the scan's points inside it, with the
    /// default `[detect.fit]` settings (not in the paper; see `velofcn_detect::PointFitConfig`).
    #[arg(long)]
    pub point_fit: bool,
    /// Take every detection setting from this pipeline TOML's `[detect]` table (e.g. config/pipeline.toml, so
    /// the figures are the pipeline's) instead of the flags above.
    #[arg(long, value_name = "TOML", conflicts_with_all = ["objectness_threshold", "delta", "refine", "centre_reach", "point_fit"])]
    pub pipeline_config: Option<PathBuf>,
    /// Threads for the network's matrix products (1 = sequential).
    #[arg(long, default_value_t = 1)]
    pub threads: usize,
}

/// How a picked box is made (`velofcn_detect::Refine`).
#[derive(Clone, Copy, Debug, PartialEq, Eq, ValueEnum)]
pub enum RefineArg {
    /// The paper: the picked candidate's own corners.
    None,
    /// The mean corner vector of the pick's neighbours within delta (not in the paper).
    Mean,
}

/// How a detection's confidence is made.
#[derive(Clone, Copy, Debug, PartialEq, Eq, ValueEnum)]
pub enum ScoreArg {
    /// The detector's score: the NMS count, unless the `[detect.rank]` table rescores it.
    Detector,
    /// The NMS count (number of candidates within delta) plus the pick's vehicle probability to break ties.
    CountObjectness,
    /// The pick's vehicle probability.
    Objectness,
    /// The NMS count alone.
    Count,
}

/// Runs the command.
pub fn run(args: Args) -> anyhow::Result<()> {
    std::fs::create_dir_all(&args.out)
        .with_context(|| format!("creating {}", args.out.display()))?;
    let frames = match &args.results {
        Some(dir) => {
            if !args.figure_frames.is_empty() {
                bail!("--figure-frame needs --model (the panels show the network's maps)");
            }
            load_results(&args, dir)?
        }
        None => run_model(&args)?,
    };
    let report = evaluate(&frames);
    let json = args.out.join("metrics.json");
    report.write_json(&json)?;
    let pngs = report.write_pr_curves(&args.out)?;
    print!("{}", report.table());
    eprintln!(
        "wrote {} and {} PR curves (Easy green, Moderate blue, Hard red) to {}",
        json.display(),
        pngs.len(),
        args.out.display()
    );
    Ok(())
}

fn progress(n: usize) -> ProgressBar {
    let bar = ProgressBar::new(n as u64);
    bar.set_style(
        ProgressStyle::with_template("{bar:40} {pos}/{len} frames  {per_sec}  eta {eta}  {msg}")
            .unwrap_or_else(|_| ProgressStyle::default_bar()),
    );
    bar
}

/// The frame ids of a run: the `--ids` list, or else every result file / every velodyne scan.
fn frame_ids(
    args: &Args,
    listed: impl FnOnce() -> anyhow::Result<Vec<String>>,
) -> anyhow::Result<Vec<String>> {
    match &args.ids {
        Some(p) => Ok(Dataset::read_id_list(p)?),
        None => listed(),
    }
}

fn load_results(args: &Args, dir: &Path) -> anyhow::Result<Vec<(Vec<Object>, Vec<Object>)>> {
    let ids = frame_ids(args, || {
        let mut ids = BTreeSet::new();
        for e in std::fs::read_dir(dir).with_context(|| format!("listing {}", dir.display()))? {
            let p = e?.path();
            if p.extension().is_some_and(|x| x == "txt")
                && let Some(s) = p.file_stem().and_then(|s| s.to_str())
            {
                ids.insert(s.to_string());
            }
        }
        Ok(ids.into_iter().collect())
    })?;
    if ids.is_empty() {
        bail!("no result files (*.txt) in {}", dir.display());
    }
    let labels = args.data.join("label_2");
    let bar = progress(ids.len());
    let mut frames = Vec::with_capacity(ids.len());
    for id in &ids {
        let gt = read_objects(&labels.join(format!("{id}.txt")), false)?;
        let det = read_objects(&dir.join(format!("{id}.txt")), true)?;
        frames.push((gt, det));
        bar.inc(1);
    }
    bar.finish();
    Ok(frames)
}

fn run_model(args: &Args) -> anyhow::Result<Vec<(Vec<Object>, Vec<Object>)>> {
    let model = args
        .model
        .as_ref()
        .context("--model or --results is needed")?;
    let fcn = Fcn::load(model).with_context(|| format!("loading model {}", model.display()))?;
    let dataset = Dataset::open(&args.data)?;
    if !dataset.has_labels() {
        bail!(
            "{} has no label_2/: nothing to evaluate against",
            args.data.display()
        );
    }
    let ids = frame_ids(args, || Ok(dataset.ids().to_vec()))?;
    let dataset = dataset.select(&ids)?;
    for f in &args.figure_frames {
        if !dataset.ids().contains(f) {
            bail!("--figure-frame {f} is not among the evaluated frames");
        }
    }
    let projector = Projector::new(ProjectorConfig::default())?;
    let (rows, cols) = (projector.rows(), projector.cols());
    let mut ctx = InferenceContext::new(fcn.config(), 1, rows, cols)?;
    let detect = match &args.pipeline_config {
        Some(path) => velofcn_service::PipelineConfig::load(path)?.detect,
        None => DetectConfig {
            objectness_threshold: args.objectness_threshold,
            delta: args.delta,
            centre_reach: args.centre_reach,
            refine: match args.refine {
                RefineArg::None => Refine::None,
                RefineArg::Mean => Refine::MeanOfNeighbours,
            },
            fit: PointFitConfig {
                enabled: args.point_fit,
                ..PointFitConfig::default()
            },
            ..DetectConfig::default()
        },
    };
    let mut detector = Detector::new(detect)?;
    let par = if args.threads > 1 {
        Par::rayon(args.threads)
    } else {
        Par::Seq
    };
    let data_dir = args.out.join("data");
    std::fs::create_dir_all(&data_dir)?;
    let mut map = vec![0.0f32; projector.map_len()];
    let n = rows * cols;
    let bar = progress(dataset.len());
    let mut frames = Vec::with_capacity(dataset.len());
    let mut total_dets = 0usize;
    for id in dataset.ids() {
        let frame = dataset.frame(id)?;
        projector.project_into(&frame.points, &mut map)?;
        let out = ctx.forward(&fcn, &map[..2 * n], par)?;
        detector.detect(&map, rows, cols, out.objectness, out.boxes)?;
        let dets = detector.detections();
        // Result lines, then the evaluator reads exactly what the files say (two decimals), like the devkit.
        let mut text = String::new();
        let mut det_objects = Vec::with_capacity(dets.len());
        let path = data_dir.join(format!("{id}.txt"));
        for d in dets {
            let score = match args.score {
                ScoreArg::Detector => f64::from(d.score),
                ScoreArg::CountObjectness => f64::from(d.count) + f64::from(d.objectness),
                ScoreArg::Objectness => f64::from(d.objectness),
                ScoreArg::Count => f64::from(d.count),
            };
            if let Some(label) = result_label(&frame.calib, &d.bbox, score, KITTI_IMAGE_SIZE) {
                let line = label.to_line();
                det_objects.push(parse_object_line(&line, &path, det_objects.len() + 1)?);
                text.push_str(&line);
                text.push('\n');
            }
        }
        std::fs::write(&path, text).with_context(|| format!("writing {}", path.display()))?;
        total_dets += det_objects.len();
        if args.figure_frames.contains(id) {
            let det_boxes: Vec<Box3> = dets.iter().map(|d| d.bbox).collect();
            let cand: Vec<Box3> = detector.candidates().iter().map(|c| c.bbox()).collect();
            let gt_box = |keep: &dyn Fn(ObjectType) -> bool| -> Vec<Box3> {
                frame
                    .labels
                    .iter()
                    .filter(|l| keep(l.kind))
                    .map(|l| frame.calib.label_to_box(l))
                    .collect()
            };
            let gt_cars = gt_box(&|k| k == ObjectType::Car);
            let gt_other = gt_box(&|k| matches!(k, ObjectType::Van | ObjectType::Truck));
            let fig = Fig1 {
                map: PointMapRef::new(rows, cols, &map[..PLANES * n])?,
                objectness: &out.objectness[n..2 * n],
                candidates: &cand,
                detections: &det_boxes,
                gt_cars: &gt_cars,
                gt_other: &gt_other,
            };
            let paths = write_fig1(&args.out, &format!("fig1_{id}"), &fig)?;
            bar.println(format!(
                "frame {id}: {} candidates, {} detections, {} ground-truth cars; panels {}",
                cand.len(),
                det_boxes.len(),
                gt_cars.len(),
                paths[0]
                    .with_file_name(format!("fig1_{id}_*.png"))
                    .display()
            ));
        }
        frames.push((frame.labels.iter().map(Object::from).collect(), det_objects));
        bar.set_message(format!("{total_dets} detections"));
        bar.inc(1);
    }
    bar.finish();
    Ok(frames)
}
