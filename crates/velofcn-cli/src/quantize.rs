//! `velofcn quantize`: the int8 trunk's calibration (`[infer] int8_act_max`) of a model, from its f32 forwards
//! on simulated tuning frames.

use std::path::PathBuf;

use anyhow::bail;
use indicatif::{ProgressBar, ProgressStyle};
use velofcn_config::PipelineConfig;
use velofcn_fcn::{Fcn, InferenceContext};
use velofcn_geom::Projector;
use velofcn_sim::{SimConfig, Simulator};

/// The held-out simulated test seed and the training seed: never calibrated on.
const REFUSED_SEEDS: [u64; 2] = [7, 1];

/// Calibrate the int8 trunk of a model (`[infer] precision = "int8"`).
///
/// Simulates FRAMES scans of SEED, projects them with the pipeline's `[projection]`, runs the model's f32
/// forward on each and prints the largest output of conv1, conv2, conv3, deconv4 and deconv5b over them all: the
/// `[infer] int8_act_max` to paste into the pipeline TOML beside `precision = "int8"`. infer then quantizes each
/// of those outputs with scale max / 127 (u8, 0..127) where the int8 layers (conv2 to deconv6b, but deconv6a)
/// read them.
/// The values belong to the model, as `[detect.confidence]` does: rerun after a retrain.
#[derive(clap::Args, Debug)]
#[command(verbatim_doc_comment)]
pub struct Args {
    /// The model (default: the pipeline config's `[model] path`).
    #[arg(long)]
    pub model: Option<PathBuf>,
    /// Pipeline config whose `[projection]` and `[model]` are used.
    #[arg(long, default_value = "config/pipeline.toml")]
    pub config: PathBuf,
    /// Simulator seed of the calibration frames (not 1, the training seed, nor 7, the test seed).
    #[arg(long, default_value_t = 11)]
    pub seed: u64,
    /// Calibration frames.
    #[arg(long, default_value_t = 32)]
    pub frames: u64,
    /// Threads for the forward.
    #[arg(long, default_value_t = 2)]
    pub threads: usize,
}

/// Runs the command.
pub fn run(args: Args) -> anyhow::Result<()> {
    if REFUSED_SEEDS.contains(&args.seed) {
        bail!(
            "--seed {}: seed 7 is the held-out test set and seed 1 the training set; calibrate on another (the \
             tuning set is seed 11)",
            args.seed
        );
    }
    if args.frames == 0 {
        bail!("--frames must be at least 1");
    }
    let (cfg, found) = PipelineConfig::find_and_load(&args.config)?;
    let model = args.model.clone().unwrap_or_else(|| cfg.model.path.clone());
    let fcn = Fcn::load(&model)?;
    let projector = Projector::new(cfg.projection)?;
    let (rows, cols) = (projector.rows(), projector.cols());
    eprintln!(
        "config {}, model {}: {} frames of seed {}",
        found.path.display(),
        model.display(),
        args.frames,
        args.seed
    );
    let mut sim = Simulator::new(SimConfig::default(), args.seed)?;
    let mut frame = velofcn_sim::SimFrame::default();
    let mut map = vec![0.0f32; projector.map_len()];
    let mut maps = Vec::with_capacity(args.frames as usize);
    let bar = ProgressBar::new(args.frames);
    bar.set_style(ProgressStyle::with_template(
        "simulating [{bar:40}] {pos}/{len} frames",
    )?);
    for i in 0..args.frames {
        sim.frame_into(i, &mut frame);
        projector.project_into(&frame.points, &mut map)?;
        maps.push(map[..2 * rows * cols].to_vec());
        bar.inc(1);
    }
    bar.finish_and_clear();
    let mut ctx = InferenceContext::new(fcn.config(), 1, rows, cols)?;
    let refs: Vec<&[f32]> = maps.iter().map(Vec::as_slice).collect();
    let cal = ctx.calibrate_int8(&fcn, &refs, velofcn_fcn::par_for(args.threads))?;
    let m = cal.act_max;
    println!("precision = \"int8\"");
    println!(
        "int8_act_max = [{:.4}, {:.4}, {:.4}, {:.4}, {:.4}]  # conv1, conv2, conv3, deconv4, deconv5b: maxima \
         over {} frames of seed {} (velofcn quantize)",
        m[0], m[1], m[2], m[3], m[4], args.frames, args.seed
    );
    Ok(())
}
