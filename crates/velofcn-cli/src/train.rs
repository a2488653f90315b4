//! `velofcn train`: trains the network on simulated scans (default) or a KITTI `training/` tree.
//!
//! Reads `config/train.toml` (or `--config`), lets flags override it, then steps the trainer with a progress bar
//! (loss parts, frames/s), validates every `val_every` steps, checkpoints every `checkpoint_minutes` and at the
//! end, and stops early at `--max-minutes` or on Ctrl-C / SIGTERM (after the step in progress, with a final
//! checkpoint). `--resume` continues the checkpoint at `--out` exactly; otherwise an existing checkpoint at
//! `--out` is not overwritten without `--force`.

use std::path::PathBuf;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Instant;

use anyhow::{Context, Result, bail};
use indicatif::{ProgressBar, ProgressStyle};
use velofcn_fcn::Fcn;
use velofcn_geom::Projector;
use velofcn_train::checkpoint::{self, CheckpointMeta, FORMAT};
use velofcn_train::{
    FrameSource, KittiData, KittiSource, MixedSource, PseudoData, SimSource, StepReport, TrainFile,
    Trainer, ValReport, dataset_stats,
};

/// Flags of `velofcn train`.
#[derive(clap::Args)]
pub struct Args {
    /// Training config (TOML, see config/train.toml).
    #[arg(long, default_value = "config/train.toml")]
    config: PathBuf,
    /// Checkpoint stem (writes STEM.safetensors, STEM.json, STEM.optim.safetensors; default: the config's
    /// `[run] out`). Refuses to start when one of them exists, unless --force or --resume is given.
    #[arg(long)]
    out: Option<PathBuf>,
    /// Overwrite the checkpoint files at --out (or the config's `[run] out`) when they exist.
    #[arg(long)]
    force: bool,
    /// Optimizer steps (the LR schedule's length).
    #[arg(long)]
    steps: Option<u64>,
    /// Seed of the model init, frame order and augmentation.
    #[arg(long)]
    seed: Option<u64>,
    /// Frames per step.
    #[arg(long)]
    batch: Option<usize>,
    /// Peak learning rate.
    #[arg(long)]
    lr: Option<f64>,
    /// Stop (with a final checkpoint) after this many minutes.
    #[arg(long)]
    max_minutes: Option<f64>,
    /// Minutes between checkpoints.
    #[arg(long)]
    checkpoint_minutes: Option<f64>,
    /// Validate every N steps (0 = never).
    #[arg(long)]
    val_every: Option<u64>,
    /// Simulated training frames.
    #[arg(long)]
    sim_frames: Option<usize>,
    /// Train on a KITTI training/ directory instead of the simulator.
    #[arg(long)]
    kitti: Option<PathBuf>,
    /// Frame ids to train on (with --kitti).
    #[arg(long)]
    train_ids: Option<PathBuf>,
    /// Frame ids to validate on (with --kitti).
    #[arg(long)]
    val_ids: Option<PathBuf>,
    /// Self-training: mix this KITTI tree of real scans, labelled by the model itself (`velofcn detect
    /// --pseudo-labels`), among the simulated frames.
    #[arg(long, value_name = "DIR", conflicts_with = "kitti")]
    pseudo: Option<PathBuf>,
    /// Share of the training frames taken from --pseudo, in (0, 1).
    #[arg(long, default_value_t = 0.25, requires = "pseudo")]
    pseudo_fraction: f64,
    /// Continue the checkpoint at --out (its config wins over the file's, except the run settings).
    #[arg(long)]
    resume: bool,
    /// Start from this trained model's weights (a fresh optimizer) instead of a random init. A model without the
    /// front/rear head is widened to the config's 26 box channels, the head's two channels freshly initialised.
    #[arg(long, value_name = "FILE", conflicts_with = "resume")]
    init: Option<PathBuf>,
    /// Train only the front/rear head (deconv6b's channels 24-25); every other weight stays as --init gave it.
    #[arg(long)]
    heading_only: bool,
    /// Render simulated frames on demand instead of into memory first.
    #[arg(long)]
    no_pregenerate: bool,
    /// Threads for the matrix products (0 = all cores).
    #[arg(long)]
    threads: Option<usize>,
    /// No progress bar (log lines only).
    #[arg(long)]
    quiet: bool,
}

/// `*dst = v` when the flag was given.
fn set<T: Clone>(dst: &mut T, v: &Option<T>) {
    if let Some(v) = v {
        *dst = v.clone();
    }
}

fn apply_flags(f: &mut TrainFile, a: &Args) {
    let t = &mut f.train;
    set(&mut t.steps, &a.steps);
    set(&mut t.seed, &a.seed);
    set(&mut t.batch, &a.batch);
    set(&mut t.optim.lr, &a.lr);
    set(&mut t.val_every, &a.val_every);
    t.heading_only |= a.heading_only;
    let r = &mut f.run;
    set(&mut r.out, &a.out);
    set(&mut r.max_minutes, &a.max_minutes);
    set(&mut r.checkpoint_minutes, &a.checkpoint_minutes);
    set(&mut r.threads, &a.threads);
    if a.no_pregenerate {
        r.pregenerate = false;
    }
    set(&mut f.sim_train.count, &a.sim_frames);
    if let Some(dir) = &a.kitti {
        f.kitti = Some(KittiData {
            dir: dir.clone(),
            train_ids: a.train_ids.clone(),
            val_ids: a.val_ids.clone(),
        });
    }
    if let Some(dir) = &a.pseudo {
        f.pseudo = Some(PseudoData {
            dir: dir.clone(),
            fraction: a.pseudo_fraction,
        });
    }
}

type Sources = (Box<dyn FrameSource>, Option<Box<dyn FrameSource>>);

fn sources(f: &TrainFile, quiet: bool) -> Result<Sources> {
    if let Some(k) = &f.kitti {
        let train = KittiSource::open(&k.dir, k.train_ids.as_deref())?;
        let val = match &k.val_ids {
            Some(ids) => {
                Some(Box::new(KittiSource::open(&k.dir, Some(ids))?) as Box<dyn FrameSource>)
            }
            None => None,
        };
        return Ok((Box::new(train), val));
    }
    let sim = SimSource::new(f.sim_train.clone())?;
    let train: Box<dyn FrameSource> = if f.run.pregenerate {
        let pb = bar(
            f.sim_train.count as u64,
            quiet,
            "simulating {pos}/{len} frames [{elapsed}] {wide_bar} eta {eta}",
        );
        let t0 = Instant::now();
        let mem = sim.pregenerate(|i, _| pb.set_position(i as u64))?;
        pb.finish_and_clear();
        let pts: usize = mem.frames.iter().map(|f| f.points.len()).sum();
        eprintln!(
            "simulated {} frames in {:.1} s ({:.1} frames/s), {:.0} MB of points",
            mem.frames.len(),
            t0.elapsed().as_secs_f64(),
            mem.frames.len() as f64 / t0.elapsed().as_secs_f64(),
            (pts * 16) as f64 / 1e6
        );
        Box::new(mem)
    } else {
        Box::new(sim)
    };
    let train = match &f.pseudo {
        Some(p) => {
            let real = KittiSource::open(&p.dir, None)
                .with_context(|| format!("opening the pseudo-labelled tree {}", p.dir.display()))?;
            Box::new(MixedSource::new(train, Box::new(real), p.fraction)?)
        }
        None => train,
    };
    let val = (f.sim_val.count > 0)
        .then(|| SimSource::new(f.sim_val.clone()))
        .transpose()?;
    Ok((train, val.map(|v| Box::new(v) as Box<dyn FrameSource>)))
}

fn bar(len: u64, quiet: bool, template: &str) -> ProgressBar {
    if quiet {
        return ProgressBar::hidden();
    }
    let pb = ProgressBar::new(len);
    if let Ok(style) = ProgressStyle::with_template(template) {
        pb.set_style(style);
    }
    pb
}

/// A log line above the bar, or on stderr when the bar is hidden.
fn say(pb: &ProgressBar, quiet: bool, line: String) {
    if quiet {
        eprintln!("{line}")
    } else {
        pb.println(line)
    }
}

fn val_line(step: u64, v: &ValReport) -> String {
    format!(
        "val step {step}: {} frames, loss {:.1} (obj {:.1}, box {:.1}, heading {:.1}), vehicle cells precision {:.3} recall {:.3}, box error {:.2} m, heading right {:.3}, BEV AP_R40@0.7 {:.1}",
        v.frames,
        v.loss.total(),
        v.loss.obj,
        v.loss.boxes,
        v.loss.heading,
        v.precision(),
        v.recall(),
        v.box_error_m,
        v.heading_accuracy,
        v.bev_ap40
    )
}

/// Runs `velofcn train`.
pub fn run(a: Args) -> Result<()> {
    let mut file =
        TrainFile::read(&a.config).with_context(|| format!("reading {}", a.config.display()))?;
    apply_flags(&mut file, &a);
    let stem = file.run.out.clone();
    if !a.resume && !a.force {
        refuse_to_overwrite(&stem)?;
    }
    let threads = match file.run.threads {
        0 => std::thread::available_parallelism()
            .map(|n| n.get())
            .unwrap_or(1),
        n => n,
    };
    let par = velofcn_fcn::par_for(threads);
    let resumed = if a.resume {
        let (fcn, opt, meta) =
            checkpoint::load(&stem).with_context(|| format!("resuming {}", stem.display()))?;
        file.train = meta.train.clone();
        if let Some(s) = a.steps {
            file.train.steps = s;
        }
        Some((fcn, opt, meta))
    } else {
        None
    };
    file.validate()?;
    let cmdline: Vec<String> = std::env::args().collect();
    let (mut train_src, mut val_src) = sources(&file, a.quiet)?;
    let proj = Projector::new(file.train.projector)?;
    let (mut trainer, mut meta) = match resumed {
        Some((fcn, opt, mut meta)) => {
            meta.notes.push(format!(
                "resumed at step {}: {}",
                meta.step,
                cmdline.join(" ")
            ));
            (
                Trainer::with_state(file.train.clone(), fcn, opt, meta.n_bar, par)?,
                meta,
            )
        }
        None => {
            let stats = dataset_stats(train_src.as_mut(), &proj, file.train.n_bar_frames)?;
            eprintln!(
                "n_bar = {:.1} points per car over {} cars in {} frames",
                stats.n_bar, stats.cars, stats.frames
            );
            let meta = CheckpointMeta {
                format: FORMAT.into(),
                step: 0,
                n_bar: stats.n_bar,
                elapsed_s: 0.0,
                train: file.train.clone(),
                data: serde_json::json!({
                    "train": train_src.describe(),
                    "val": val_src.as_ref().map(|v| v.describe()),
                    "sim_train": file.sim_train,
                    "sim_val": file.sim_val,
                    "kitti": file.kitti,
                    "pseudo": file.pseudo,
                    "dataset_stats": stats,
                }),
                last_step: None,
                validation: Vec::new(),
                notes: vec![cmdline.join(" ")],
            };
            let trainer = match &a.init {
                Some(path) => {
                    let base = Fcn::load(path)
                        .with_context(|| format!("loading --init {}", path.display()))?;
                    Trainer::from_model(file.train.clone(), &base, stats.n_bar, par)
                        .with_context(|| format!("starting from --init {}", path.display()))?
                }
                None => Trainer::new(file.train.clone(), &stats, par)?,
            };
            (trainer, meta)
        }
    };
    let mut val_ctx = trainer.validation_context()?;
    let total = file.train.steps;
    let batch = file.train.batch as f64;
    eprintln!(
        "training {} from step {} to {total} on {} ({} threads), checkpoints at {}",
        describe_model(trainer.model()),
        trainer.step_count(),
        train_src.describe(),
        threads,
        stem.display()
    );
    let pb = bar(
        total,
        a.quiet,
        "{pos}/{len} [{elapsed_precise}] {wide_bar} eta {eta} {msg}",
    );
    pb.set_position(trainer.step_count());
    let start = Instant::now();
    let first_step = trainer.step_count();
    let base_elapsed = meta.elapsed_s;
    let mut last_ckpt = Instant::now();
    let mut window: Vec<(Instant, StepReport)> = Vec::new();
    let mut stop_reason = "all steps done";
    let interrupted = Arc::new(AtomicBool::new(false));
    {
        let flag = interrupted.clone();
        ctrlc::set_handler(move || flag.store(true, Ordering::SeqCst))
            .context("installing the Ctrl-C handler")?;
    }
    let save =
        |trainer: &Trainer, meta: &mut CheckpointMeta, last: Option<StepReport>| -> Result<()> {
            meta.step = trainer.step_count();
            meta.elapsed_s = base_elapsed + start.elapsed().as_secs_f64();
            meta.last_step = last;
            checkpoint::save(&stem, trainer.model(), trainer.optimizer(), meta)?;
            Ok(())
        };
    let mut last = None;
    while trainer.step_count() < total {
        if interrupted.load(Ordering::SeqCst) {
            stop_reason = "interrupted";
            break;
        }
        if file.run.max_minutes > 0.0
            && start.elapsed().as_secs_f64() >= file.run.max_minutes * 60.0
        {
            stop_reason = "time limit";
            break;
        }
        let r = trainer.step(train_src.as_mut())?;
        last = Some(r);
        window.push((Instant::now(), r));
        if window.len() > 20 {
            window.remove(0);
        }
        let n = window.len() as f64;
        let (obj, bx) = window.iter().fold((0.0, 0.0), |(o, b), (_, r)| {
            (o + r.loss.obj / n, b + r.loss.boxes / n)
        });
        let fps = if window.len() > 1 {
            (window.len() - 1) as f64 * batch
                / (window[window.len() - 1].0 - window[0].0).as_secs_f64()
        } else {
            0.0
        };
        pb.set_position(r.step);
        pb.set_message(format!(
            "loss {:.1} obj {obj:.1} box {bx:.1} lr {:.2e} {fps:.2} frames/s",
            obj + bx,
            r.lr
        ));
        if a.quiet && r.step % 25 == 0 {
            eprintln!(
                "step {} loss {:.1} obj {obj:.1} box {bx:.1} lr {:.2e} {fps:.2} frames/s {:.0} s",
                r.step,
                obj + bx,
                r.lr,
                start.elapsed().as_secs_f64()
            );
        }
        if let Some(v) = val_src
            .as_mut()
            .filter(|_| file.train.val_every > 0 && r.step % file.train.val_every == 0)
        {
            let rep = trainer.validate(v.as_mut(), &mut val_ctx, file.run.val_frames)?;
            say(&pb, a.quiet, val_line(r.step, &rep));
            meta.validation.push((r.step, rep));
        }
        if last_ckpt.elapsed().as_secs_f64() >= file.run.checkpoint_minutes * 60.0 {
            save(&trainer, &mut meta, last)?;
            pb.println(format!(
                "checkpoint at step {} -> {}",
                r.step,
                stem.display()
            ));
            last_ckpt = Instant::now();
        }
    }
    pb.finish_and_clear();
    if let Some(v) = val_src.as_mut() {
        let step = trainer.step_count();
        if meta.validation.last().map(|(s, _)| *s) != Some(step) {
            let rep = trainer.validate(v.as_mut(), &mut val_ctx, file.run.val_frames)?;
            eprintln!("{}", val_line(step, &rep));
            meta.validation.push((step, rep));
        }
    }
    meta.notes.push(format!(
        "stopped at step {}: {stop_reason}",
        trainer.step_count()
    ));
    save(&trainer, &mut meta, last)?;
    let secs = start.elapsed().as_secs_f64();
    eprintln!(
        "{stop_reason}: step {} in {:.1} min this run ({:.2} frames/s), {:.1} min in total; wrote {}",
        trainer.step_count(),
        secs / 60.0,
        (trainer.step_count() - first_step) as f64 * batch / secs.max(1e-9),
        meta.elapsed_s / 60.0,
        stem.display()
    );
    if let Some(r) = last {
        eprintln!(
            "last step: loss {:.1} (obj {:.1}, box {:.1})",
            r.loss.total(),
            r.loss.obj,
            r.loss.boxes
        );
    }
    if trainer.step_count() == 0 {
        bail!("no step was taken");
    }
    Ok(())
}

/// Fails, naming the files, when a checkpoint already exists at `stem` (a new run would overwrite it).
fn refuse_to_overwrite(stem: &std::path::Path) -> Result<()> {
    let (model, json, optim) = checkpoint::paths(stem);
    let existing: Vec<String> = [model, json, optim]
        .iter()
        .filter(|p| p.exists())
        .map(|p| p.display().to_string())
        .collect();
    if !existing.is_empty() {
        bail!(
            "{} already exist{}: pass --force to overwrite, --resume to continue that checkpoint, or --out for \
             another stem",
            existing.join(", "),
            if existing.len() == 1 { "s" } else { "" }
        );
    }
    Ok(())
}

fn describe_model(fcn: &Fcn) -> String {
    format!("FCN with {} parameters", fcn.config().num_params())
}
