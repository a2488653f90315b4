//! `velofcn simulate`: write synthetic HDL-64E scans with KITTI ground truth as a `training/` tree.

use anyhow::{Context, Result};
use clap::Args as ClapArgs;
use indicatif::{ProgressBar, ProgressStyle};
use std::collections::BTreeMap;
use std::path::PathBuf;
use std::time::Instant;
use velofcn_kitti::Dataset;
use velofcn_sim::{SimConfig, Simulator, write_sequence_tree, write_tree};

/// Arguments of `velofcn simulate`.
#[derive(ClapArgs, Debug)]
#[command(
    about = "Write simulated Velodyne HDL-64E scans with ground truth as a KITTI training/ tree",
    long_about = "Write simulated Velodyne HDL-64E scans with ground truth as a KITTI training/ tree.\n\n\
        Each frame is a street scene (sloped, undulating ground with a road; cars, vans, trucks, pedestrians, \
        cyclists; poles, trees, buildings, walls) ray-cast with the 64 lasers of an HDL-64E at the 10 Hz azimuth \
        step from 1.73 m above the ground, with range noise, dropout and glass/foliage transmission. It writes \
        OUT/training/velodyne/NNNNNN.bin (float32 x, y, z, reflectance), label_2/NNNNNN.txt (objects in the \
        camera's image only, with truncation, occlusion from the ray casting and the clipped 2D box; DontCare for \
        tiny or far ones) and calib/NNNNNN.txt (a KITTI calibration).\n\n\
        The same seed writes the same bytes. Frame i depends only on (seed, i). With --sequence the frames are \
        instead one 10 Hz sequence in which vehicles, cyclists and pedestrians move (the sensor stands still), \
        and training/tracks/NNNNNN.txt gives every object's track id, box and velocity in the lidar frame.",
    after_help = "Examples:\n  velofcn simulate --out out/sim --frames 100 --seed 1\n  \
        velofcn simulate --out out/seq --frames 50 --seed 1 --sequence\n  \
        velofcn simulate --print-config > sim.json   (edit, then --config sim.json)"
)]
pub struct Args {
    /// Output folder; `training/` is created inside it.
    #[arg(long, value_name = "DIR", required_unless_present = "print_config")]
    pub out: Option<PathBuf>,
    /// Number of frames.
    #[arg(long, value_name = "N", default_value_t = 10)]
    pub frames: u64,
    /// Random seed.
    #[arg(long, value_name = "S", default_value_t = 0)]
    pub seed: u64,
    /// Write one 10 Hz sequence with moving objects (and training/tracks/) instead of independent frames.
    #[arg(long)]
    pub sequence: bool,
    /// Which sequence of the seed to write (with --sequence).
    #[arg(long, value_name = "K", default_value_t = 0, requires = "sequence")]
    pub sequence_index: u64,
    /// Simulator settings as JSON (any subset of the fields of --print-config; unknown keys are errors).
    #[arg(long, value_name = "FILE")]
    pub config: Option<PathBuf>,
    /// Print the default settings as JSON and exit.
    #[arg(long)]
    pub print_config: bool,
    /// No progress bar.
    #[arg(long)]
    pub quiet: bool,
}

/// Runs the subcommand.
pub fn run(args: Args) -> Result<()> {
    if args.print_config {
        println!("{}", serde_json::to_string_pretty(&SimConfig::default())?);
        return Ok(());
    }
    let out = args.out.context("--out is required")?;
    let cfg = match &args.config {
        Some(p) => {
            let text =
                std::fs::read_to_string(p).with_context(|| format!("reading {}", p.display()))?;
            serde_json::from_str::<SimConfig>(&text)
                .with_context(|| format!("{}: invalid simulator config", p.display()))?
        }
        None => SimConfig::default(),
    };
    let mut sim = Simulator::new(cfg, args.seed)?;
    let bar = if args.quiet {
        ProgressBar::hidden()
    } else {
        ProgressBar::new(args.frames)
    };
    bar.set_style(
        ProgressStyle::with_template(
            "{spinner} simulate [{bar:40}] {pos}/{len} frames {per_sec} eta {eta}",
        )?
        .progress_chars("=> "),
    );
    let start = Instant::now();
    let tick = |n: u64| bar.set_position(n);
    if args.sequence {
        let mut seq = sim.sequence(args.sequence_index);
        write_sequence_tree(&out, &mut seq, args.frames, tick)?;
    } else {
        write_tree(&out, &mut sim, args.frames, tick)?;
    }
    bar.finish_and_clear();
    let secs = start.elapsed().as_secs_f64();

    // Read the tree back, as any consumer would, and summarise it.
    let training = out.join("training");
    let ds =
        Dataset::open(&training).with_context(|| format!("reading back {}", training.display()))?;
    let (mut points, mut by_class) = (0usize, BTreeMap::<String, usize>::new());
    for id in ds.ids() {
        let f = ds.frame(id)?;
        points += f.points.len();
        for l in &f.labels {
            *by_class.entry(l.kind.as_str().to_string()).or_default() += 1;
        }
    }
    let n = ds.len().max(1);
    println!(
        "wrote {} frames to {} in {secs:.1} s ({:.1} frames/s), {:.0} points per frame",
        ds.len(),
        training.display(),
        ds.len() as f64 / secs.max(1e-9),
        points as f64 / n as f64
    );
    let classes: Vec<String> = by_class.iter().map(|(k, v)| format!("{k} {v}")).collect();
    println!(
        "labels: {}",
        if classes.is_empty() {
            "none".to_string()
        } else {
            classes.join(", ")
        }
    );
    Ok(())
}
