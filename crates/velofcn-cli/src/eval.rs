//! `velofcn eval`: KITTI-style Car AP/AOS, and an all-points AP, of a model (or of an existing results folder) on a
//! KITTI tree.

use std::collections::BTreeSet;
use std::path::{Path, PathBuf};

use anyhow::{Context, bail};
use clap::ValueEnum;
use indicatif::{ProgressBar, ProgressStyle};
use velofcn_detector::{DetectConfig, Detector, PointFitConfig, Refine};
use velofcn_eval::plot::{Fig1, write_fig1};
use velofcn_eval::{
    Object, RunNames, evaluate, file_safe, parse_object_line, read_objects, result_label,
};
use velofcn_fcn::{BoxHeadContext, Fcn, Int8Calibration};
use velofcn_geom::{Box3, PLANES, Plane, PointMapRef, Projector, ProjectorConfig};
use velofcn_kitti::{Dataset, KITTI_IMAGE_SIZE, ObjectType};

/// Evaluate Car detections the way the KITTI object devkit does: AP/AOS in image space, bird's-eye view and 3D,
/// Easy/Moderate/Hard, 11- and 40-point AP, at IoU 0.7 and 0.5; beside them an all-points AP (every detection,
/// no sampled thresholds: the devkit's AP_R40 on N < 40 cars cannot exceed (N - 1) / 40) with its recall, true
/// and false positives and false positives a frame.
///
/// With `--model`, runs the network and a detection stage on every frame: by default the pipeline's, the
/// `[detect]` table of `config/pipeline.toml` (relative to the current folder) or of `--pipeline-config`; with
/// `--paper-nms`, the paper's ("Testing Phase": candidates, count-neighbours NMS, removal of the points inside
/// each pick, nothing else). It writes the 16-column devkit result lines (the 2D box from the projected 3D box),
/// then evaluates those files. With `--results`, evaluates an existing results folder against `DATA/label_2` (to
/// compare with the official devkit or any other evaluator on the same files).
///
/// File names carry the data set (`--name`, by default the data folder's, `kitti` for `.../kitti/training`) with
/// its frame count, and the stage (`-pipeline`, the TOML's name; none for the paper's; `-custom` for the paper's
/// with flags; `-results`), so runs into one folder do not collide: `OUT/kitti13-metrics-pipeline.json`,
/// `OUT/kitti13-data-pipeline/NNNNNN.txt`, `OUT/kitti13-pr_{metric}_{iou}-pipeline.png` and, per
/// `--figure-frame`, the four panels of Fig. 1 as `OUT/kitti-ID-{a_depth,b_objectness}.png` and
/// `OUT/kitti-ID-{c_candidates,d_detections}-pipeline.png`.
#[derive(clap::Args, Debug)]
#[command(
    after_help = "Examples (from the repository root):\n  velofcn eval --data ../shared/data/kitti/training \
--model models/velofcn-sim.safetensors --out eval/kitti --figure-frame 000008\n  velofcn eval --data \
../shared/data/kitti/training --model models/velofcn-sim.safetensors --out eval/kitti --paper-nms\n  velofcn eval \
--data ../shared/data/kitti/training --results eval/kitti/kitti13-data-pipeline --out eval/recheck"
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
    /// The data set's name in the output file names [default: the data folder's name, or its parent's when it
    /// is `training`].
    #[arg(long)]
    pub name: Option<String>,
    /// Frame-id list (one id a line): evaluate only these frames.
    #[arg(long)]
    pub ids: Option<PathBuf>,
    /// Draw the four panels of Fig. 1 for this frame (repeatable; needs `--model`).
    #[arg(long = "figure-frame")]
    pub figure_frames: Vec<String>,
    /// Detection confidence written as the 16th column (the devkit ranks by it).
    #[arg(long, value_enum, default_value_t = ScoreArg::Detector)]
    pub score: ScoreArg,
    /// The pipeline TOML whose `[detect]` table is the detection stage [default: config/pipeline.toml].
    #[arg(long, value_name = "TOML", conflicts_with_all = ["paper_nms", "results"])]
    pub pipeline_config: Option<PathBuf>,
    /// Run the paper's detection stage instead of the pipeline's: the count-neighbours NMS (delta 1 m, at least
    /// 5 neighbours) with no box-size gate (`min_extent` 0) and no margin around a pick's box (`inside_margin`
    /// 0); the flags below change it.
    #[arg(long, conflicts_with = "results")]
    pub paper_nms: bool,
    /// With `--paper-nms`: the vehicle probability a cell needs to become a candidate [default: 0.5].
    #[arg(long, requires = "paper_nms")]
    pub objectness_threshold: Option<f32>,
    /// With `--paper-nms`: the NMS radius delta, the L2 distance between two candidates' 24-d corner vectors,
    /// metres [default: 1].
    #[arg(long, requires = "paper_nms")]
    pub delta: Option<f64>,
    /// With `--paper-nms`: how a picked box is made, `none` (the paper: the pick's own corners) or `mean` (the
    /// mean of the corner vectors of its neighbours within delta; not in the paper) [default: none].
    #[arg(long, value_enum, requires = "paper_nms")]
    pub refine: Option<RefineArg>,
    /// With `--paper-nms`: also remove, after each pick, the candidates whose own box centre lies inside the
    /// picked box, searching this many metres around it (0: off, the paper; see `DetectConfig::centre_reach`).
    #[arg(long, requires = "paper_nms")]
    pub centre_reach: Option<f64>,
    /// With `--paper-nms`: refit each detection's heading, size and sensor-facing faces to the scan's points
    /// inside it, with the default `[detect.fit]` settings (not in the paper; see
    /// `velofcn_detector::PointFitConfig`).
    #[arg(long, requires = "paper_nms")]
    pub point_fit: bool,
    /// Threads for the network's matrix products (1 = sequential).
    #[arg(long, default_value_t = 1)]
    pub threads: usize,
    /// How the box map is computed: `sparse`, deconv6b only at the candidate cells (what infer runs with the
    /// shipped config), or `dense`, every cell. Default: the pipeline TOML's `[infer] box_head` for the
    /// pipeline's stage, `dense` with --paper-nms. The detections are the same up to f32 rounding.
    #[arg(long, value_enum, conflicts_with = "results")]
    pub box_head: Option<BoxHeadArg>,
}

/// `[infer] box_head` on the command line.
#[derive(Clone, Copy, Debug, PartialEq, Eq, ValueEnum)]
pub enum BoxHeadArg {
    /// deconv6b at the candidate cells only, deconv5b where those read.
    Sparse,
    /// Every cell.
    Dense,
}

/// How a picked box is made (`velofcn_detector::Refine`).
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

/// The pipeline TOML read when neither `--pipeline-config` nor `--paper-nms` is given.
const DEFAULT_PIPELINE: &str = "config/pipeline.toml";

/// A detection stage and the suffix of the file names it writes.
struct Stage {
    config: DetectConfig,
    /// The box map's evaluation: the sparse head's threshold, or `None` for the dense one.
    sparse: Option<f32>,
    /// The int8 trunk's calibration (`[infer] precision = "int8"` of the pipeline TOML), or `None` for f32.
    int8: Option<Int8Calibration>,
    /// For the log: what the stage is.
    label: String,
    /// `-pipeline`, `` (the paper's), `-custom`.
    suffix: String,
}

/// The paper's detection stage: `DetectConfig::default()` (the count-neighbours NMS, delta 1 m, 5 neighbours,
/// nothing added) without its two small additions, the `min_extent` gate and the `inside_margin`.
fn paper_detect() -> DetectConfig {
    DetectConfig {
        min_extent: 0.0,
        inside_margin: 0.0,
        ..DetectConfig::default()
    }
}

fn stage(args: &Args) -> anyhow::Result<Stage> {
    if args.paper_nms {
        let paper = paper_detect();
        let config = DetectConfig {
            objectness_threshold: args
                .objectness_threshold
                .unwrap_or(paper.objectness_threshold),
            delta: args.delta.unwrap_or(paper.delta),
            centre_reach: args.centre_reach.unwrap_or(paper.centre_reach),
            refine: match args.refine {
                Some(RefineArg::Mean) => Refine::MeanOfNeighbours,
                Some(RefineArg::None) | None => Refine::None,
            },
            fit: PointFitConfig {
                enabled: args.point_fit,
                ..paper.fit
            },
            ..paper
        };
        let (label, suffix) = if config == paper {
            ("the paper's NMS", "")
        } else {
            ("the paper's NMS, changed by flags", "-custom")
        };
        let sparse =
            (args.box_head == Some(BoxHeadArg::Sparse)).then_some(config.objectness_threshold);
        return Ok(Stage {
            config,
            sparse,
            int8: None,
            label: label.into(),
            suffix: suffix.into(),
        });
    }
    let path = args
        .pipeline_config
        .clone()
        .unwrap_or_else(|| PathBuf::from(DEFAULT_PIPELINE));
    if !path.is_file() {
        let here = std::env::current_dir().map_or("?".into(), |d| d.display().to_string());
        bail!(
            "{} not found (relative to {here}): `velofcn eval` runs the pipeline's detection stage from its \
             [detect] table. Run it from the repository root, name the file with --pipeline-config PATH, or \
             evaluate the paper's stage with --paper-nms",
            path.display()
        );
    }
    let pipeline = velofcn_config::PipelineConfig::load(&path)?;
    let config = pipeline.detect;
    let sparse = match args.box_head {
        None => pipeline.sparse_box_head(),
        Some(BoxHeadArg::Sparse) => Some(config.objectness_threshold),
        Some(BoxHeadArg::Dense) => None,
    };
    let stem = path
        .file_stem()
        .map_or("pipeline".into(), |s| s.to_string_lossy().into_owned());
    let int8 = pipeline
        .int8_act_max()
        .map(|act_max| Int8Calibration { act_max });
    Ok(Stage {
        config,
        sparse,
        int8,
        label: format!("the pipeline's ([detect] of {})", path.display()),
        suffix: format!("-{}", file_safe(&stem)),
    })
}

/// Runs the command.
pub fn run(args: Args) -> anyhow::Result<()> {
    // The stage first: a missing pipeline TOML fails before anything is written.
    let stage = match args.results {
        Some(_) => None,
        None => Some(stage(&args)?),
    };
    std::fs::create_dir_all(&args.out)
        .with_context(|| format!("creating {}", args.out.display()))?;
    let name = match &args.name {
        Some(n) => file_safe(n),
        None => RunNames::data_name(&args.data),
    };
    let (frames, suffix) = match stage {
        Some(stage) => {
            eprintln!(
                "detection stage: {}; box head: {}; network: {}",
                stage.label,
                if stage.sparse.is_some() {
                    "sparse (the candidate cells)"
                } else {
                    "dense"
                },
                match stage.int8 {
                    Some(_) => "int8 layers ([infer] precision = \"int8\")",
                    None => "f32",
                }
            );
            (run_model(&args, &stage, &name)?, stage.suffix)
        }
        None => {
            let dir = args
                .results
                .as_ref()
                .context("--model or --results is needed")?;
            if !args.figure_frames.is_empty() {
                bail!("--figure-frame needs --model (the panels show the network's maps)");
            }
            (load_results(&args, dir)?, "-results".to_string())
        }
    };
    let names = RunNames::new(&name, frames.len(), &suffix);
    let report = evaluate(&frames);
    let json = args.out.join(names.metrics());
    report.write_json(&json)?;
    let pngs = report.write_pr_curves(&args.out, &names.pr_prefix(), &names.stage)?;
    print!("{}", report.table());
    eprintln!(
        "wrote {} and {} PR curves ({}, Easy green, Moderate blue, Hard red)",
        json.display(),
        pngs.len(),
        args.out
            .join(format!("{}pr_*{}.png", names.pr_prefix(), names.stage))
            .display()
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

fn run_model(
    args: &Args,
    stage: &Stage,
    name: &str,
) -> anyhow::Result<Vec<(Vec<Object>, Vec<Object>)>> {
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
    let mut ctx = BoxHeadContext::new(fcn.config(), rows, cols, stage.sparse)?;
    ctx.set_int8(stage.int8)?;
    let (n_obj, n_box) = ctx.output_lens();
    let (mut obj, mut boxes) = (vec![0.0f32; n_obj], vec![0.0f32; n_box]);
    let mut detector = Detector::new(stage.config)?;
    let par = velofcn_fcn::par_for(args.threads);
    let names = RunNames::new(name, dataset.len(), &stage.suffix);
    let data_dir = args.out.join(names.results_dir());
    std::fs::create_dir_all(&data_dir)
        .with_context(|| format!("creating {}", data_dir.display()))?;
    let mut map = vec![0.0f32; projector.map_len()];
    let n = rows * cols;
    let bar = progress(dataset.len());
    let mut frames = Vec::with_capacity(dataset.len());
    let mut total_dets = 0usize;
    for id in dataset.ids() {
        let frame = dataset.frame(id)?;
        projector.project_into(&frame.points, &mut map)?;
        let view = PointMapRef::new(rows, cols, &map)?;
        ctx.forward_into(
            &fcn,
            view.fcn_input(),
            view.plane(Plane::Mask),
            &mut obj,
            &mut boxes,
            par,
        )?;
        detector.detect(view, &obj, &boxes)?;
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
                objectness: &obj[n..2 * n],
                candidates: &cand,
                detections: &det_boxes,
                gt_cars: &gt_cars,
                gt_other: &gt_other,
            };
            let prefix = names.figure_prefix(id);
            let paths = write_fig1(&args.out, &prefix, &names.stage, &fig)?;
            bar.println(format!(
                "frame {id}: {} candidates, {} detections, {} ground-truth cars; panels {}",
                cand.len(),
                det_boxes.len(),
                gt_cars.len(),
                paths[0].with_file_name(format!("{prefix}-*.png")).display()
            ));
        }
        frames.push((frame.labels.iter().map(Object::from).collect(), det_objects));
        bar.set_message(format!("{total_dets} detections"));
        bar.inc(1);
    }
    bar.finish();
    eprintln!("wrote the result files to {}", data_dir.display());
    Ok(frames)
}

#[cfg(test)]
mod tests {
    use super::*;
    use clap::Parser;

    #[derive(Parser)]
    struct Cli {
        #[command(flatten)]
        args: Args,
    }

    fn parse(extra: &[&str]) -> Result<Args, clap::Error> {
        let base = ["eval", "--data", "d/training", "--model", "m", "--out", "o"];
        Cli::try_parse_from(base.iter().chain(extra)).map(|c| c.args)
    }

    #[test]
    fn the_paper_stage_is_the_paper_and_flags_need_it() {
        let paper = paper_detect();
        assert_eq!(
            (paper.min_extent, paper.inside_margin, paper.centre_reach),
            (0.0, 0.0, 0.0)
        );
        assert_eq!(
            (paper.delta, paper.min_score, paper.refine),
            (1.0, 5, Refine::None)
        );
        assert!(!paper.fit.enabled && !paper.size_gate.enabled && paper.rank.is_paper());
        let s = stage(&parse(&["--paper-nms"]).unwrap()).unwrap();
        assert_eq!((s.config, s.suffix.as_str()), (paper, ""));
        let s = stage(&parse(&["--paper-nms", "--centre-reach", "3"]).unwrap()).unwrap();
        assert_eq!((s.config.centre_reach, s.suffix.as_str()), (3.0, "-custom"));
        assert!(parse(&["--centre-reach", "3"]).is_err());
        assert!(parse(&["--paper-nms", "--pipeline-config", "p.toml"]).is_err());
    }

    #[test]
    fn the_default_stage_is_the_pipelines_and_a_missing_toml_is_named() {
        // cargo runs tests in the crate's folder: the default relative path is not there.
        let err = stage(&parse(&[]).unwrap()).err().unwrap().to_string();
        assert!(
            err.contains("config/pipeline.toml not found") && err.contains("--paper-nms"),
            "{err}"
        );
        let toml = concat!(env!("CARGO_MANIFEST_DIR"), "/../../config/pipeline.toml");
        let s = stage(&parse(&["--pipeline-config", toml]).unwrap()).unwrap();
        assert_eq!(
            (s.config, s.suffix.as_str()),
            (DetectConfig::pipeline(), "-pipeline")
        );
    }
}
