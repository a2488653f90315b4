//! `velofcn calibrate`: fits the `[detect.confidence]` table (score -> probability of a true car) on simulated
//! tuning frames, and draws its reliability diagram.

use std::path::PathBuf;

use anyhow::{Context, bail};
use indicatif::{ProgressBar, ProgressStyle};
use velofcn_config::PipelineConfig;
use velofcn_detector::{ConfidenceConfig, Detector, MAX_KNOTS, f1_gate};
use velofcn_eval::plot::{Canvas, Rgb};
use velofcn_fcn::{BoxHeadContext, Fcn};
use velofcn_geom::{Box3, Plane, PointMapRef, Projector, bev_iou};
use velofcn_kitti::ObjectType;
use velofcn_sim::{SimConfig, Simulator};

/// The held-out simulated test seed (README, "Held-out simulated frames"): never fitted on.
const TEST_SEED: u64 = 7;
/// The training seed (frames 0-5999 trained the shipped model): never fitted on.
const TRAIN_SEED: u64 = 1;
/// Bins of the reliability diagram and of the ECE (equal widths of predicted confidence).
const BINS: usize = 10;

/// Fit the calibrated confidence of the detections (`[detect.confidence]`) on simulated tuning frames.
///
/// Simulates FRAMES scans of SEED (`velofcn simulate`'s scenes), runs the projection, the network and the
/// pipeline's detection stage on each (the `[projection]` and `[detect]` tables, as `velofcn eval` and `velofcn
/// detect` do), and matches the detections to the scene's cars in the lidar frame: by score, highest first, each
/// detection takes the unmatched ground-truth car (every car of the scene, labelled or not) it overlaps best in
/// bird's-eye view; it is a true car when that IoU is at least `--bev-iou`. A detection on a van, a truck or
/// clutter, or a second one on a car, is false. The table maps the rank score to the rate of true cars
/// (`ConfidenceConfig::fit`: equal-count bins of the score, then isotonic regression).
///
/// Prints the `[detect.confidence]` table to paste into the pipeline config, the reliability of the fitted table
/// on the tuning frames (and on `--check-seed` frames: report only, never fitted on), with the expected
/// calibration error (ECE: the count-weighted mean over 10 bins of |observed rate - mean confidence|), and draws
/// the reliability diagram to `--png`. It also prints the `[detect] min_confidence` gate that maximises F1 on the
/// tuning frames under the new table (recall against every car of the scenes); the fit itself runs with the gate
/// off, on every detection. Seed 1 (the shipped model's training frames) and seed 7 (the held-out test
/// frames) are refused for fitting.
#[derive(clap::Args, Debug)]
#[command(
    after_help = "Example (from the repository root; the shipped table):\n  velofcn calibrate --seed 11 --frames 300 \
--check-seed 7 --check-frames 300 --png docs/confidence-reliability.png"
)]
pub struct Args {
    /// Simulator seed of the tuning frames (not 1, the training seed, nor 7, the held-out test seed).
    #[arg(long, default_value_t = 11)]
    pub seed: u64,
    /// Tuning frames.
    #[arg(long, default_value_t = 300)]
    pub frames: u64,
    /// Also report the fitted table's reliability on this seed's frames (not fitted on; 7 is the test set).
    #[arg(long)]
    pub check_seed: Option<u64>,
    /// Frames of `--check-seed`.
    #[arg(long, default_value_t = 300)]
    pub check_frames: u64,
    /// The BEV IoU with a ground-truth car at which a detection is true (KITTI's Car criterion is 0.7).
    #[arg(long, default_value_t = 0.7)]
    pub bev_iou: f64,
    /// Knots of the table (2 to 16).
    #[arg(long, default_value_t = 12)]
    pub knots: usize,
    /// Model weights [default: the pipeline config's `[model] path`].
    #[arg(long)]
    pub model: Option<PathBuf>,
    /// The pipeline config whose `[projection]` and `[detect]` tables run.
    #[arg(long, default_value = "config/pipeline.toml")]
    pub config: PathBuf,
    /// Write the reliability diagram here.
    #[arg(long, default_value = "docs/confidence-reliability.png")]
    pub png: PathBuf,
    /// Threads for the network's matrix products (1 = sequential).
    #[arg(long, default_value_t = 1)]
    pub threads: usize,
}

/// The detection stage on simulated frames.
struct Runner {
    fcn: Fcn,
    projector: Projector,
    ctx: BoxHeadContext,
    detector: Detector,
    map: Vec<f32>,
    obj: Vec<f32>,
    boxes: Vec<f32>,
    par: velofcn_fcn::Par,
}

/// What the matching of one seed's frames found.
#[derive(Default)]
struct Outcomes {
    /// (score, confidence under the config's table, true car) per detection.
    samples: Vec<(f32, f32, bool)>,
    /// False detections whose best overlap is a van or a truck.
    on_vans: usize,
    /// Ground-truth cars in the frames (every car of the scenes).
    cars: usize,
}

impl Runner {
    fn new(cfg: &PipelineConfig, model: &PathBuf, threads: usize) -> anyhow::Result<Self> {
        let fcn = Fcn::load(model).with_context(|| format!("loading model {}", model.display()))?;
        let projector = Projector::new(cfg.projection)?;
        // The pipeline's network as infer runs it: its box head and precision.
        let ctx =
            crate::detect::pipeline_network(fcn.config(), cfg, projector.rows(), projector.cols())?;
        let (n_obj, n_box) = ctx.output_lens();
        Ok(Self {
            map: vec![0.0; projector.map_len()],
            obj: vec![0.0; n_obj],
            boxes: vec![0.0; n_box],
            // Every detection, also those the config's gate would drop: the fit and the gate need them all.
            detector: Detector::new(velofcn_detector::DetectConfig {
                min_confidence: 0.0,
                ..cfg.detect
            })?,
            fcn,
            projector,
            ctx,
            par: velofcn_fcn::par_for(threads),
        })
    }

    /// Runs `frames` frames of `seed` and matches each detection to the scene's cars.
    fn run(&mut self, seed: u64, frames: u64, iou: f64) -> anyhow::Result<Outcomes> {
        let mut sim = Simulator::new(SimConfig::default(), seed)?;
        let bar = ProgressBar::new(frames);
        bar.set_style(
            ProgressStyle::with_template(
                "{msg} [{bar:40}] {pos}/{len} frames  {per_sec}  eta {eta}",
            )?
            .progress_chars("=> "),
        );
        bar.set_message(format!("seed {seed}"));
        let (rows, cols) = (self.projector.rows(), self.projector.cols());
        let mut out = Outcomes::default();
        let mut frame = velofcn_sim::SimFrame::default();
        for i in 0..frames {
            sim.frame_into(i, &mut frame);
            self.projector.project_into(&frame.points, &mut self.map)?;
            let pm = PointMapRef::new(rows, cols, &self.map)?;
            self.ctx.forward_into(
                &self.fcn,
                pm.fcn_input(),
                pm.plane(Plane::Mask),
                &mut self.obj,
                &mut self.boxes,
                self.par,
            )?;
            let dets = self.detector.detect(pm, &self.obj, &self.boxes)?;
            let cars: Vec<&Box3> = frame
                .objects
                .iter()
                .filter(|o| o.kind == ObjectType::Car)
                .map(|o| &o.bbox)
                .collect();
            let others: Vec<&Box3> = frame
                .objects
                .iter()
                .filter(|o| matches!(o.kind, ObjectType::Van | ObjectType::Truck))
                .map(|o| &o.bbox)
                .collect();
            out.cars += cars.len();
            let mut taken = vec![false; cars.len()];
            // Detections come ordered by score, highest first.
            for d in dets {
                let best = (0..cars.len())
                    .filter(|&k| !taken[k])
                    .map(|k| (k, bev_iou(cars[k], &d.bbox)))
                    .max_by(|a, b| a.1.total_cmp(&b.1));
                let hit = match best {
                    Some((k, v)) if v >= iou => {
                        taken[k] = true;
                        true
                    }
                    _ => false,
                };
                if !hit && others.iter().any(|o| bev_iou(o, &d.bbox) >= iou) {
                    out.on_vans += 1;
                }
                out.samples.push((d.score, d.confidence, hit));
            }
            bar.inc(1);
        }
        bar.finish_and_clear();
        Ok(out)
    }
}

/// One bin of a reliability diagram.
#[derive(Debug, Clone, Copy, Default)]
struct Bin {
    count: usize,
    confidence: f64,
    hits: usize,
}

/// The reliability of `(confidence, true)` pairs: [`BINS`] bins of predicted confidence and the ECE.
fn reliability(pairs: impl Iterator<Item = (f32, bool)>) -> ([Bin; BINS], f64) {
    let mut bins = [Bin::default(); BINS];
    for (c, hit) in pairs {
        let b = &mut bins[((c.clamp(0.0, 1.0) * BINS as f32) as usize).min(BINS - 1)];
        b.count += 1;
        b.confidence += f64::from(c);
        b.hits += usize::from(hit);
    }
    let total: usize = bins.iter().map(|b| b.count).sum();
    let ece = bins
        .iter()
        .filter(|b| b.count > 0)
        .map(|b| (b.hits as f64 - b.confidence).abs() / total.max(1) as f64)
        .sum();
    (bins, ece)
}

/// `x` with `digits` decimals, or more where it is small: at least 4 significant digits, so that a knot below
/// 0.00005 (a score lowered by the size prior) never prints as 0, which the table refuses.
fn decimals(x: f64, digits: usize) -> String {
    let lead = if x.is_finite() && x != 0.0 {
        -x.abs().log10().floor()
    } else {
        0.0
    };
    let d = digits.max((lead + 3.0).clamp(0.0, 17.0) as usize);
    format!("{x:.d$}")
}

fn table_text(t: &ConfidenceConfig, args: &Args, n: usize, rate: f64) -> String {
    let list = |v: &[f64], digits: usize| {
        v.iter()
            .map(|&x| decimals(x, digits))
            .collect::<Vec<_>>()
            .join(", ")
    };
    format!(
        "[detect.confidence]  # P(true car at BEV IoU >= {}) from the score; fitted by `velofcn calibrate --seed {} \
         --frames {}` ({n} detections, {:.1}% true)\nbev_iou = {}\nscore = [{}]\nconfidence = [{}]\n",
        args.bev_iou,
        args.seed,
        args.frames,
        100.0 * rate,
        args.bev_iou,
        list(t.scores(), 4),
        list(t.confidences(), 4)
    )
}

/// Runs the command.
pub fn run(args: Args) -> anyhow::Result<()> {
    if args.seed == TEST_SEED || args.seed == TRAIN_SEED {
        bail!(
            "--seed {}: seed {TEST_SEED} is the held-out test set and seed {TRAIN_SEED} the training set; fit on \
             another seed (the tuning set is seed 11) and use --check-seed {TEST_SEED} to report on the test set",
            args.seed
        );
    }
    if !(2..=MAX_KNOTS).contains(&args.knots) {
        bail!("--knots {}: must be 2 to {MAX_KNOTS}", args.knots);
    }
    if !(args.bev_iou > 0.0 && args.bev_iou <= 1.0) {
        bail!("--bev-iou {}: must be in (0, 1]", args.bev_iou);
    }
    if args.frames == 0 {
        bail!("--frames must be at least 1");
    }
    let (cfg, found) = PipelineConfig::find_and_load(&args.config)?;
    let model = args.model.clone().unwrap_or_else(|| cfg.model.path.clone());
    eprintln!(
        "config {} ([detect] of it), model {}",
        found.path.display(),
        model.display()
    );
    // The fit reads the scores; the config's own table only gives the "before" figure.
    let mut runner = Runner::new(&cfg, &model, args.threads)?;
    let tuning = runner.run(args.seed, args.frames, args.bev_iou)?;
    let mut fit: Vec<(f32, bool)> = tuning.samples.iter().map(|s| (s.0, s.2)).collect();
    let n = fit.len();
    let rate = fit.iter().filter(|s| s.1).count() as f64 / n.max(1) as f64;
    let table = ConfidenceConfig::fit(&mut fit, args.knots, args.bev_iou)
        .with_context(|| format!("fitting on {n} detections of seed {}", args.seed))?;
    // (confidence under the new table, true car) per detection.
    let calibrated = |o: &Outcomes| -> Vec<(f32, bool)> {
        (o.samples.iter())
            .map(|s| (table.confidence(s.0, 0.0), s.2))
            .collect()
    };
    let mut tuned = calibrated(&tuning);
    let (tune_bins, tune_ece) = reliability(tuned.iter().copied());
    let (_, before_ece) = reliability(tuning.samples.iter().map(|s| (s.1, s.2)));
    println!("{}", table_text(&table, &args, n, rate));
    println!(
        "seed {} (tuning, fitted on): {n} detections, {} true, {} false on vans or trucks; ECE {tune_ece:.4} \
         (the config's current confidence: {before_ece:.4})",
        args.seed,
        fit.iter().filter(|s| s.1).count(),
        tuning.on_vans
    );
    print_bins(&tune_bins);
    if let Some(g) = f1_gate(&mut tuned, tuning.cars) {
        println!(
            "min_confidence = {:.4}  # [detect]: the F1-best gate on seed {}: keeps {} of {n} detections, \
             precision {:.3}, recall {:.3} of the scenes' {} cars, F1 {:.3}",
            g.min_confidence, args.seed, g.kept, g.precision, g.recall, tuning.cars, g.f1
        );
    }
    let mut series = vec![(format!("seed {} (tuning)", args.seed), tune_bins, tune_ece)];
    if let Some(seed) = args.check_seed {
        let check = runner.run(seed, args.check_frames, args.bev_iou)?;
        let (bins, ece) = reliability(calibrated(&check).into_iter());
        let hits = check.samples.iter().filter(|s| s.2).count();
        println!(
            "seed {seed} (check, not fitted on): {} detections, {hits} true; ECE {ece:.4}",
            check.samples.len()
        );
        print_bins(&bins);
        series.push((format!("seed {seed} (check)"), bins, ece));
    }
    if let Some(dir) = args.png.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    }
    let title = format!(
        "Reliability of the confidence: P(true car at BEV IoU >= {})",
        args.bev_iou
    );
    draw(&title, &series)
        .save_png(&args.png)
        .with_context(|| format!("writing {}", args.png.display()))?;
    eprintln!("wrote {}", args.png.display());
    Ok(())
}

fn print_bins(bins: &[Bin; BINS]) {
    println!("  confidence bin   detections   mean confidence   observed rate");
    for (i, b) in bins.iter().enumerate().filter(|(_, b)| b.count > 0) {
        let k = b.count as f64;
        println!(
            "  [{:.1}, {:.1}){:>14}{:>18.3}{:>16.3}",
            i as f64 / BINS as f64,
            (i + 1) as f64 / BINS as f64,
            b.count,
            b.confidence / k,
            b.hits as f64 / k
        );
    }
}

const COLOURS: [Rgb; 2] = [[20, 80, 220], [220, 30, 30]];

/// The reliability diagram: mean predicted confidence (x) against the observed rate of true cars (y) per bin,
/// each bin a square sized by its count with the count written beside it, the diagonal of perfect calibration, and
/// the ECE of each series in the legend.
fn draw(title: &str, series: &[(String, [Bin; BINS], f64)]) -> Canvas {
    const W: usize = 720;
    const H: usize = 640;
    let (left, top, side) = (80.0, 60.0, 500.0);
    let (grid, axis, text): (Rgb, Rgb, Rgb) = ([225, 225, 225], [60, 60, 60], [0, 0, 0]);
    let mut c = Canvas::new(W, H, [255, 255, 255]);
    let px = |v: f64| left + v * side;
    let py = |v: f64| top + (1.0 - v) * side;
    for i in 0..=10 {
        let v = f64::from(i) / 10.0;
        c.line(px(v), py(0.0), px(v), py(1.0), 1, grid);
        c.line(px(0.0), py(v), px(1.0), py(v), 1, grid);
        let tick = format!("{v:.1}");
        c.text(px(v) as i64 - 12, py(0.0) as i64 + 8, &tick, 1, text);
        c.text(px(0.0) as i64 - 34, py(v) as i64 - 4, &tick, 1, text);
    }
    c.line(px(0.0), py(0.0), px(1.0), py(1.0), 1, [150, 150, 150]);
    c.line(px(0.0), py(0.0), px(1.0), py(0.0), 2, axis);
    c.line(px(0.0), py(0.0), px(0.0), py(1.0), 2, axis);
    c.text(20, 20, title, 1, text);
    c.text(
        px(0.5) as i64 - 150,
        py(0.0) as i64 + 28,
        "predicted confidence (bin mean)",
        1,
        text,
    );
    c.text(
        8,
        py(1.0) as i64 - 20,
        "observed rate of true cars",
        1,
        text,
    );
    let most = series
        .iter()
        .flat_map(|s| s.1.iter().map(|b| b.count))
        .max()
        .unwrap_or(1)
        .max(1) as f64;
    for (k, (name, bins, ece)) in series.iter().enumerate() {
        let colour = COLOURS[k % COLOURS.len()];
        let mut last: Option<(f64, f64)> = None;
        for b in bins.iter().filter(|b| b.count > 0) {
            let n = b.count as f64;
            let (x, y) = (px(b.confidence / n), py(b.hits as f64 / n));
            if let Some((x0, y0)) = last {
                c.line(x0, y0, x, y, 2, colour);
            }
            last = Some((x, y));
            let r = (3.0 + 9.0 * (n / most).sqrt()) as i64;
            c.fill_rect(
                x as i64 - r,
                y as i64 - r,
                x as i64 + r + 1,
                y as i64 + r + 1,
                colour,
            );
            let dy = if k == 0 { -r - 12 } else { r + 4 };
            c.text(x as i64 + 4, y as i64 + dy, &b.count.to_string(), 1, colour);
        }
        let ly = top as i64 + 10 + 18 * k as i64;
        c.fill_rect(px(0.03) as i64, ly, px(0.03) as i64 + 10, ly + 8, colour);
        c.text(
            px(0.03) as i64 + 16,
            ly,
            &format!("{name}: ECE {ece:.3}"),
            1,
            text,
        );
    }
    let note = "square area ~ detections in the bin (count beside it); grey: perfect calibration";
    c.text(20, H as i64 - 24, note, 1, [90, 90, 90]);
    c
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn small_knots_keep_their_significant_digits() {
        assert_eq!(decimals(12.34567, 4), "12.3457");
        assert_eq!(decimals(0.0166, 4), "0.01660");
        assert_eq!(decimals(0.0000166123, 4), "0.00001661");
        assert_eq!(decimals(0.0, 4), "0.0000");
        for x in [3.2e-9, 7.7e-6, 0.5, 140.0] {
            let back: f64 = decimals(x, 4).parse().unwrap();
            assert!(back > 0.0 && (back - x).abs() <= 1e-3 * x, "{x}");
        }
    }

    #[test]
    fn reliability_bins_and_ece() {
        // Bin [0.2, 0.3): 10 at 0.25, 5 true (0.25 off); bin [0.9, 1.0]: 10 at 0.95 and 1.0, all true.
        let mut pairs: Vec<(f32, bool)> = (0..10).map(|i| (0.25, i < 5)).collect();
        pairs.extend((0..10).map(|i| (if i < 5 { 0.95 } else { 1.0 }, true)));
        let (bins, ece) = reliability(pairs.into_iter());
        assert_eq!((bins[2].count, bins[2].hits), (10, 5));
        assert_eq!((bins[9].count, bins[9].hits), (10, 10));
        // ECE = (10 * 0.25 + 10 * 0.025) / 20.
        assert!((ece - (2.5 + 0.25) / 20.0).abs() < 1e-6, "{ece}");
    }

    #[test]
    fn the_training_and_test_seeds_are_refused() {
        use clap::Parser;
        #[derive(Parser)]
        struct Cli {
            #[command(flatten)]
            args: Args,
        }
        for seed in ["7", "1"] {
            let a = Cli::try_parse_from(["calibrate", "--seed", seed])
                .unwrap()
                .args;
            let e = run(a).unwrap_err().to_string();
            assert!(e.contains("held-out test set"), "{e}");
        }
    }
}
