//! The training loop's state: model, optimizer, buffers, and the deterministic schedule of frames and
//! augmentations. The command line drives it step by step (progress bar, validation, checkpoints, time limit).

use rand::SeedableRng;
use rand::seq::SliceRandom;
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};
use velofcn_fcn::{Fcn, FcnConfig, Gradients, Par, TrainContext};
use velofcn_geom::{CellLabel, ENCODING_LEN, Projector, ProjectorConfig};

use crate::augment::{AugmentConfig, RigidTransform};
use crate::error::{Result, TrainError};
use crate::heading::{keep_heading_gradients, with_heading};
use crate::loss::{Loss, LossConfig, LossParts};
use crate::optim::{OptimConfig, Optimizer};
use crate::raydrop::{RayDrop, RayDropConfig};
use crate::sample::{Sample, TrainFrame};
use crate::source::FrameSource;
use crate::val_ap::ApAccumulator;
use velofcn_detector::{DetectConfig, Detector};

/// Everything that defines a run (with the data source's own config, kept by the caller).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct TrainConfig {
    /// Seeds the model init, the frame order and the augmentations: the same seed gives the same run.
    pub seed: u64,
    /// Optimizer steps in the run (the schedule's length).
    pub steps: u64,
    /// Frames per step.
    pub batch: usize,
    /// Validate every this many steps (0 = never).
    pub val_every: u64,
    /// Frames whose mean points per car give `n_bar` (0 = all training frames).
    pub n_bar_frames: usize,
    /// The network.
    pub model: FcnConfig,
    /// The projection of eq. (1).
    pub projector: ProjectorConfig,
    /// Loss constants.
    pub loss: LossConfig,
    /// Augmentation ranges.
    pub augment: AugmentConfig,
    /// Optimizer and schedule.
    pub optim: OptimConfig,
    /// Ray drop and range noise on the projected maps (not in the paper; off by default).
    pub raydrop: RayDropConfig,
    /// Update only the front/rear channels of deconv6b (their weights and biases); every other parameter stays as
    /// the run started (e.g. a trained model given to [`Trainer::from_model`]). Needs a model with the head.
    pub heading_only: bool,
}

impl Default for TrainConfig {
    fn default() -> Self {
        Self {
            seed: 1,
            steps: 2000,
            batch: 2,
            val_every: 200,
            n_bar_frames: 200,
            model: FcnConfig::default(),
            projector: ProjectorConfig::default(),
            loss: LossConfig::default(),
            augment: AugmentConfig::default(),
            optim: OptimConfig::default(),
            raydrop: RayDropConfig::default(),
            heading_only: false,
        }
    }
}

impl TrainConfig {
    /// Checks every part.
    pub fn validate(&self) -> Result<()> {
        if self.batch == 0 {
            return Err(TrainError::Config {
                field: "batch",
                reason: "must be >= 1".into(),
            });
        }
        self.model.validate()?;
        Projector::new(self.projector)?;
        self.loss.validate()?;
        self.augment.validate()?;
        self.raydrop.validate()?;
        self.optim.validate()
    }
}

/// What one step did.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct StepReport {
    /// The step just taken (1-based count of updates).
    pub step: u64,
    /// Loss parts, averaged over the batch.
    pub loss: LossParts,
    /// Learning rate used.
    pub lr: f64,
    /// Gradient norm before clipping.
    pub grad_norm: f32,
}

/// Validation figures over a set of frames (no augmentation).
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct ValReport {
    /// Frames evaluated.
    pub frames: usize,
    /// Loss parts averaged per frame.
    pub loss: LossParts,
    /// Vehicle cells predicted vehicle (softmax channel 1 > 0.5).
    pub true_pos: usize,
    /// Background cells predicted vehicle.
    pub false_pos: usize,
    /// Vehicle cells predicted background.
    pub false_neg: usize,
    /// Mean L2 norm of the 24-d box error over vehicle cells, metres.
    pub box_error_m: f64,
    /// Car BEV AP_R40 at IoU 0.7 in percent, after the pipeline's detection stage (`DetectConfig::pipeline`; see
    /// [`crate::val_ap`]); 0 in checkpoints written before it existed.
    #[serde(default)]
    pub bev_ap40: f64,
    /// Vehicle cells whose front/rear head picks the true heading (the larger probability), as a fraction of the
    /// vehicle cells; 0 without that head or in checkpoints written before it existed.
    #[serde(default)]
    pub heading_accuracy: f64,
}

impl ValReport {
    /// Cell-level precision of the vehicle class.
    pub fn precision(&self) -> f64 {
        self.true_pos as f64 / (self.true_pos + self.false_pos).max(1) as f64
    }
    /// Cell-level recall of the vehicle class.
    pub fn recall(&self) -> f64 {
        self.true_pos as f64 / (self.true_pos + self.false_neg).max(1) as f64
    }
}

/// The training state.
pub struct Trainer {
    cfg: TrainConfig,
    fcn: Fcn,
    opt: Optimizer,
    n_bar: f64,
    projector: Projector,
    raydrop: RayDrop,
    ctx: TrainContext,
    grads: Gradients,
    samples: Vec<Sample>,
    frame: TrainFrame,
    input: Vec<f32>,
    grad_logits: Vec<f32>,
    grad_boxes: Vec<f32>,
    order: Vec<usize>,
    order_epoch: Option<u64>,
    par: Par,
}

/// Statistics of the training set that the loss and the initialisation need.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct DatasetStats {
    /// Frames scanned.
    pub frames: usize,
    /// Car boxes with at least one point.
    pub cars: usize,
    /// The paper's `n_bar`: mean vehicle points (map cells) per car.
    pub n_bar: f64,
    /// Mean 24-d box target (eq. 4) over vehicle cells, metres: the initial bias of deconv6b, so the box branch
    /// starts at the mean box instead of 0 (Adam moves a bias by about `lr` per step, far too slow to cover
    /// metres).
    pub box_mean: [f64; 24],
}

/// [`DatasetStats`] over frames `0..count` of `source` (`0` = all), unaugmented.
pub fn dataset_stats(
    source: &mut dyn FrameSource,
    projector: &Projector,
    count: usize,
) -> Result<DatasetStats> {
    let mut sample = Sample::new(projector.rows(), projector.cols());
    let mut frame = TrainFrame::default();
    let (mut cells, mut cars) = (0u64, 0usize);
    let mut sum = [0.0f64; 24];
    let n = if count == 0 {
        source.len()
    } else {
        count.min(source.len())
    };
    let m = projector.rows() * projector.cols();
    for i in 0..n {
        source.frame(i, &mut frame)?;
        sample.fill(projector, &frame, &RigidTransform::identity())?;
        for &c in sample.cells_per_car.iter().filter(|&&c| c > 0) {
            cells += c as u64;
            cars += 1;
        }
        for k in (0..m).filter(|&k| sample.labels[k] == CellLabel::Vehicle) {
            for (j, s) in sum.iter_mut().enumerate() {
                *s += sample.boxes[j * m + k] as f64;
            }
        }
    }
    if cars == 0 {
        return Err(TrainError::NoData(format!(
            "no car with a point in the first {n} training frames"
        )));
    }
    Ok(DatasetStats {
        frames: n,
        cars,
        n_bar: cells as f64 / cars as f64,
        box_mean: sum.map(|s| s / cells as f64),
    })
}

impl Trainer {
    /// A fresh run: model from `cfg.seed` with deconv6b's bias at the mean box target, optimizer at step 0.
    pub fn new(cfg: TrainConfig, stats: &DatasetStats, par: Par) -> Result<Self> {
        let mut fcn = Fcn::init(cfg.model.clone(), cfg.seed)?;
        let bias = &mut fcn.layers_mut()[velofcn_fcn::LayerId::Deconv6b.index()].bias;
        for (b, m) in bias.iter_mut().zip(stats.box_mean) {
            *b = m as f32;
        }
        let opt = Optimizer::new(cfg.optim, &cfg.model)?;
        Self::with_state(cfg, fcn, opt, stats.n_bar, par)
    }

    /// A fresh run (optimizer at step 0) from a trained model. A model without the front/rear head (24 box
    /// channels) is widened to `cfg.model`'s 26: its parameters are kept and the head's two channels start as
    /// [`Fcn::init`] gives them for `cfg.seed`. Errors when the model differs from `cfg.model` otherwise.
    pub fn from_model(cfg: TrainConfig, base: &Fcn, n_bar: f64, par: Par) -> Result<Self> {
        let fcn = with_heading(base, &cfg.model, cfg.seed)?;
        let opt = Optimizer::new(cfg.optim, &cfg.model)?;
        Self::with_state(cfg, fcn, opt, n_bar, par)
    }

    /// A run continued from a model and optimizer state (see [`crate::checkpoint`]).
    pub fn with_state(
        cfg: TrainConfig,
        fcn: Fcn,
        opt: Optimizer,
        n_bar: f64,
        par: Par,
    ) -> Result<Self> {
        cfg.validate()?;
        if fcn.config() != &cfg.model {
            return Err(TrainError::Config {
                field: "model",
                reason: "the model's config differs from the run's".into(),
            });
        }
        if cfg.heading_only && !cfg.model.has_heading() {
            return Err(TrainError::Config {
                field: "heading_only",
                reason: "the model has no front/rear head (deconv6b needs 26 channels)".into(),
            });
        }
        if !(n_bar.is_finite() && n_bar > 0.0) {
            return Err(TrainError::Config {
                field: "n_bar",
                reason: format!("must be > 0, got {n_bar}"),
            });
        }
        let projector = Projector::new(cfg.projector)?;
        let (h, w, b) = (projector.rows(), projector.cols(), cfg.batch);
        let n = h * w;
        let raydrop = RayDrop::new(cfg.raydrop.clone(), &projector)?;
        Ok(Self {
            raydrop,
            ctx: TrainContext::new(&cfg.model, b, h, w)?,
            grads: Gradients::zeros(&cfg.model),
            samples: (0..b).map(|_| Sample::new(h, w)).collect(),
            frame: TrainFrame::default(),
            input: vec![0.0; b * 2 * n],
            grad_logits: vec![0.0; b * 2 * n],
            grad_boxes: vec![0.0; b * cfg.model.deconv6b.out_channels * n],
            order: Vec::new(),
            order_epoch: None,
            cfg,
            fcn,
            opt,
            n_bar,
            projector,
            par,
        })
    }

    /// The run's config.
    pub fn config(&self) -> &TrainConfig {
        &self.cfg
    }
    /// The current model.
    pub fn model(&self) -> &Fcn {
        &self.fcn
    }
    /// The optimizer and its state.
    pub fn optimizer(&self) -> &Optimizer {
        &self.opt
    }
    /// Updates done so far.
    pub fn step_count(&self) -> u64 {
        self.opt.t
    }
    /// The paper's `n_bar` used by `w2`.
    pub fn n_bar(&self) -> f64 {
        self.n_bar
    }

    /// The training frame index and augmentation of global sample `g` (step * batch + slot), a pure function of
    /// (seed, g, source size): each epoch visits every frame once in a seeded random order.
    fn schedule(&mut self, g: u64, len: usize) -> (usize, RigidTransform) {
        let epoch = g / len as u64;
        if self.order_epoch != Some(epoch) || self.order.len() != len {
            self.order.clear();
            self.order.extend(0..len);
            let mut rng = ChaCha8Rng::seed_from_u64(self.cfg.seed ^ 0x5eed_0fde_a1e5);
            rng.set_stream(epoch);
            self.order.shuffle(&mut rng);
            self.order_epoch = Some(epoch);
        }
        let mut rng = ChaCha8Rng::seed_from_u64(self.cfg.seed ^ 0xa096_3e47);
        rng.set_stream(g);
        (
            self.order[(g % len as u64) as usize],
            self.cfg.augment.sample(&mut rng),
        )
    }

    /// One optimizer step on the next `batch` frames of `source`.
    pub fn step(&mut self, source: &mut dyn FrameSource) -> Result<StepReport> {
        let len = source.len();
        if len == 0 {
            return Err(TrainError::NoData(source.describe()));
        }
        let b = self.cfg.batch;
        let n = self.projector.rows() * self.projector.cols();
        for slot in 0..b {
            let g = self.opt.t * b as u64 + slot as u64;
            let (i, t) = self.schedule(g, len);
            source.frame(i, &mut self.frame)?;
            let mut rng = ChaCha8Rng::seed_from_u64(self.cfg.seed ^ 0x7a9d_0d20_9000);
            rng.set_stream(g);
            let raydrop = &self.raydrop;
            self.samples[slot].fill_with(&self.projector, &self.frame, &t, |map| {
                raydrop.apply(map, &mut rng);
            })?;
            self.input[slot * 2 * n..(slot + 1) * 2 * n]
                .copy_from_slice(self.samples[slot].input());
        }
        let out = self.ctx.forward(&self.fcn, &self.input, self.par)?;
        let cb = self.cfg.model.deconv6b.out_channels;
        let mut loss = LossParts::default();
        let scale = 1.0 / b as f64;
        for (slot, s) in self.samples.iter().enumerate() {
            let p = Loss {
                cfg: self.cfg.loss,
                n_bar: self.n_bar,
            }
            .frame(
                s,
                &out.obj_logits[slot * 2 * n..(slot + 1) * 2 * n],
                &out.boxes[slot * cb * n..(slot + 1) * cb * n],
                &mut self.grad_logits[slot * 2 * n..(slot + 1) * 2 * n],
                &mut self.grad_boxes[slot * cb * n..(slot + 1) * cb * n],
                scale,
            )?;
            loss.add(&p);
        }
        self.ctx.backward(
            &self.fcn,
            &self.grad_logits,
            &self.grad_boxes,
            &mut self.grads,
            self.par,
        )?;
        if self.cfg.heading_only {
            keep_heading_gradients(&mut self.grads);
        }
        let grad_norm = self.opt.clip(&mut self.grads);
        let lr = self.cfg.optim.lr_at(self.opt.t, self.cfg.steps);
        self.opt.step(&mut self.fcn, &self.grads, lr)?;
        Ok(StepReport {
            step: self.opt.t,
            loss: loss.scaled(scale),
            lr,
            grad_norm,
        })
    }

    /// A batch-1 context for [`Trainer::validate`].
    pub fn validation_context(&self) -> Result<TrainContext> {
        Ok(TrainContext::new(
            &self.cfg.model,
            1,
            self.projector.rows(),
            self.projector.cols(),
        )?)
    }

    /// Loss, cell-level precision/recall of the vehicle class and the BEV AP of [`crate::val_ap`] on every frame of
    /// `source`, unaugmented.
    /// `ctx` must be a batch-1 context for the run's model and map size.
    pub fn validate(
        &self,
        source: &mut dyn FrameSource,
        ctx: &mut TrainContext,
        limit: usize,
    ) -> Result<ValReport> {
        let mut rep = ValReport::default();
        let (h, w) = (self.projector.rows(), self.projector.cols());
        let n = h * w;
        let mut sample = Sample::new(h, w);
        let mut frame = TrainFrame::default();
        let cb = self.cfg.model.deconv6b.out_channels;
        let (mut gl, mut gb) = (vec![0.0; 2 * n], vec![0.0; cb * n]);
        // With the front/rear head, the detector reads it as probabilities, as inference gives them.
        let mut probs = vec![0.0; if cb > ENCODING_LEN { cb * n } else { 0 }];
        let (mut err_sum, mut err_count, mut heading_right) = (0.0, 0usize, 0usize);
        let mut detector = Detector::new(DetectConfig::pipeline())?;
        let mut ap = ApAccumulator::default();
        let count = if limit == 0 {
            source.len()
        } else {
            limit.min(source.len())
        };
        for i in 0..count {
            source.frame(i, &mut frame)?;
            sample.fill(&self.projector, &frame, &RigidTransform::identity())?;
            let out = ctx.forward(&self.fcn, sample.input(), self.par)?;
            let p = Loss {
                cfg: self.cfg.loss,
                n_bar: self.n_bar,
            }
            .frame(&sample, out.obj_logits, out.boxes, &mut gl, &mut gb, 1.0)?;
            rep.loss.add(&p);
            let prob = &out.objectness[n..2 * n];
            for (k, (&label, &p)) in sample.labels.iter().zip(prob).enumerate() {
                match (label, p > 0.5) {
                    (CellLabel::Vehicle, true) => rep.true_pos += 1,
                    (CellLabel::Vehicle, false) => rep.false_neg += 1,
                    (CellLabel::Background, true) => rep.false_pos += 1,
                    _ => {}
                }
                if label == CellLabel::Vehicle {
                    let sq: f64 = (0..24)
                        .map(|j| {
                            (out.boxes[j * n + k] as f64 - sample.boxes[j * n + k] as f64).powi(2)
                        })
                        .sum();
                    err_sum += sq.sqrt();
                    err_count += 1;
                    if cb > ENCODING_LEN {
                        let says_flipped = out.boxes[25 * n + k] > out.boxes[24 * n + k];
                        let flipped = sample.flipped.get(sample.owner[k] as usize);
                        heading_right += usize::from(flipped == Some(&says_flipped));
                    }
                }
            }
            let boxes: &[f32] = if cb > ENCODING_LEN {
                probs.copy_from_slice(out.boxes);
                velofcn_fcn::layers::softmax2_in_place(&mut probs[ENCODING_LEN * n..]);
                &probs
            } else {
                out.boxes
            };
            let points = velofcn_geom::PointMapRef::new(h, w, &sample.map)?;
            let dets = detector.detect(points, out.objectness, boxes)?;
            ap.add_frame(dets, &frame.truth.cars, &frame.truth.ignored, 0.7);
            rep.frames += 1;
        }
        rep.bev_ap40 = ap.ap40();
        rep.loss = rep.loss.scaled(1.0 / count.max(1) as f64);
        rep.box_error_m = err_sum / err_count.max(1) as f64;
        rep.heading_accuracy = heading_right as f64 / err_count.max(1) as f64;
        Ok(rep)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::source::MemorySource;
    use crate::testutil::{tiny_config, toy_frame};

    fn toy_source(cfg: &TrainConfig, range: std::ops::Range<usize>) -> MemorySource {
        MemorySource {
            frames: range.map(|i| toy_frame(&cfg.projector, i)).collect(),
            label: "toy".into(),
        }
    }

    fn loss_of(
        fcn: &Fcn,
        cfg: &TrainConfig,
        n_bar: f64,
        s: &Sample,
        ctx: &mut TrainContext,
        grads: Option<&mut Gradients>,
    ) -> f64 {
        let n = s.rows() * s.cols();
        let cb = cfg.model.deconv6b.out_channels;
        let (mut gl, mut gb) = (vec![0.0; 2 * n], vec![0.0; cb * n]);
        let out = ctx.forward(fcn, s.input(), Par::Seq).unwrap();
        let p = Loss {
            cfg: cfg.loss,
            n_bar,
        }
        .frame(s, out.obj_logits, out.boxes, &mut gl, &mut gb, 1.0)
        .unwrap();
        if let Some(g) = grads {
            ctx.backward(fcn, &gl, &gb, g, Par::Seq).unwrap();
        }
        p.total()
    }

    /// dL/d(parameters) of the full model (network + loss) against central differences, on the largest
    /// gradient entries of every layer.
    #[test]
    fn full_model_gradient_matches_finite_differences() {
        let cfg = tiny_config();
        let proj = Projector::new(cfg.projector).unwrap();
        let mut s = Sample::new(proj.rows(), proj.cols());
        s.fill(
            &proj,
            &toy_frame(&cfg.projector, 0),
            &RigidTransform::identity(),
        )
        .unwrap();
        assert!(s.stats.vehicle > 0 && s.stats.background > 0);
        let fcn = Fcn::init(cfg.model.clone(), 3).unwrap();
        let mut ctx = TrainContext::new(&cfg.model, 1, proj.rows(), proj.cols()).unwrap();
        let mut g = Gradients::zeros(&cfg.model);
        let n_bar = 20.0;
        loss_of(&fcn, &cfg, n_bar, &s, &mut ctx, Some(&mut g));
        let mut checked = 0;
        for li in 0..8 {
            let gw = &g.layers()[li].weight;
            let mut idx: Vec<usize> = (0..gw.len()).collect();
            idx.sort_by(|&a, &b| gw[b].abs().total_cmp(&gw[a].abs()));
            for &j in idx.iter().take(3) {
                let h = 2e-3f32;
                let (mut up, mut dn) = (fcn.clone(), fcn.clone());
                up.layers_mut()[li].weight[j] += h;
                dn.layers_mut()[li].weight[j] -= h;
                let step = (up.layers()[li].weight[j] - dn.layers()[li].weight[j]) as f64;
                let fd = (loss_of(&up, &cfg, n_bar, &s, &mut ctx, None)
                    - loss_of(&dn, &cfg, n_bar, &s, &mut ctx, None))
                    / step;
                let an = gw[j] as f64;
                assert!(
                    an.abs() > 1e-2,
                    "layer {li}: gradient too small to check: {an}"
                );
                assert!(
                    (fd - an).abs() <= 0.03 * an.abs().max(fd.abs()) + 1e-3,
                    "layer {li} weight {j}: fd {fd} vs {an}"
                );
                checked += 1;
            }
            let gb = &g.layers()[li].bias;
            let j = (0..gb.len())
                .max_by(|&a, &b| gb[a].abs().total_cmp(&gb[b].abs()))
                .unwrap();
            let h = 2e-3f32;
            let (mut up, mut dn) = (fcn.clone(), fcn.clone());
            up.layers_mut()[li].bias[j] += h;
            dn.layers_mut()[li].bias[j] -= h;
            let step = (up.layers()[li].bias[j] - dn.layers()[li].bias[j]) as f64;
            let fd = (loss_of(&up, &cfg, n_bar, &s, &mut ctx, None)
                - loss_of(&dn, &cfg, n_bar, &s, &mut ctx, None))
                / step;
            let an = gb[j] as f64;
            assert!(
                (fd - an).abs() <= 0.03 * an.abs().max(fd.abs()) + 1e-3,
                "layer {li} bias {j}: fd {fd} vs {an}"
            );
        }
        assert_eq!(checked, 24);
    }

    /// The tiny config of the 50-step runs.
    fn fifty_step_config() -> TrainConfig {
        let mut cfg = TrainConfig {
            steps: 50,
            ..tiny_config()
        };
        cfg.optim.lr = 5e-3;
        cfg.optim.warmup_steps = 5;
        cfg
    }

    /// 50 steps on `train`: the summed loss of the first and last 5 steps, and validation before and after.
    fn fifty_steps(
        cfg: TrainConfig,
        train: &mut dyn FrameSource,
        val: &mut dyn FrameSource,
    ) -> (f64, f64, ValReport, ValReport) {
        let proj = Projector::new(cfg.projector).unwrap();
        let stats = dataset_stats(train, &proj, 0).unwrap();
        let mut t = Trainer::new(cfg, &stats, Par::Seq).unwrap();
        let mut ctx = t.validation_context().unwrap();
        let before = t.validate(val, &mut ctx, 0).unwrap();
        let reps: Vec<StepReport> = (0..50).map(|_| t.step(train).unwrap()).collect();
        let after = t.validate(val, &mut ctx, 0).unwrap();
        let head: f64 = reps[..5].iter().map(|r| r.loss.total()).sum();
        let tail: f64 = reps[45..].iter().map(|r| r.loss.total()).sum();
        (head, tail, before, after)
    }

    #[test]
    fn fifty_steps_lower_the_loss() {
        let cfg = fifty_step_config();
        let mut train = toy_source(&cfg, 0..16);
        let mut val = toy_source(&cfg, 100..104);
        let (head, tail, before, after) = fifty_steps(cfg, &mut train, &mut val);
        eprintln!("train {head:.1} -> {tail:.1}; val {before:?} -> {after:?}");
        assert!(tail < 0.9 * head, "train loss {head} -> {tail}");
        assert!(
            after.loss.total() < 0.9 * before.loss.total(),
            "{before:?} -> {after:?}"
        );
        assert!(
            after.loss.obj < 0.7 * before.loss.obj,
            "{before:?} -> {after:?}"
        );
        assert!(
            after.loss.boxes < before.loss.boxes,
            "{before:?} -> {after:?}"
        );
    }

    /// The 50-step run on simulated frames (tiny network and map, so it stays fast).
    #[test]
    fn fifty_steps_on_simulated_frames_lower_the_loss() {
        use crate::sim::{SimDataConfig, SimSource};
        let cfg = fifty_step_config();
        let sim = SimSource::new(SimDataConfig {
            count: 12,
            ..SimDataConfig::default()
        })
        .unwrap();
        let mut train = sim.pregenerate(|_, _| {}).unwrap();
        let val = SimDataConfig {
            first: 1 << 32,
            count: 4,
            ..SimDataConfig::default()
        };
        let mut val = SimSource::new(val).unwrap().pregenerate(|_, _| {}).unwrap();
        let (head, tail, before, after) = fifty_steps(cfg, &mut train, &mut val);
        eprintln!("sim: train {head:.1} -> {tail:.1}; val {before:?} -> {after:?}");
        assert!(tail < 0.9 * head, "train loss {head} -> {tail}");
        assert!(
            after.loss.total() < 0.9 * before.loss.total(),
            "{before:?} -> {after:?}"
        );
    }

    #[test]
    fn heading_only_steps_move_only_the_front_rear_channels_of_a_widened_model() {
        let mut paper = tiny_config().model;
        paper.deconv6b.out_channels = velofcn_fcn::BOX_CHANNELS;
        let mut cfg = TrainConfig {
            steps: 3,
            heading_only: true,
            ..tiny_config()
        };
        cfg.model.deconv6b.out_channels = velofcn_fcn::BOX_CHANNELS + velofcn_fcn::HEADING_CHANNELS;
        let mut src = toy_source(&cfg, 0..4);
        let proj = Projector::new(cfg.projector).unwrap();
        let stats = dataset_stats(&mut src, &proj, 0).unwrap();
        let base = Fcn::init(paper.clone(), 4).unwrap();
        let mut t = Trainer::from_model(cfg.clone(), &base, stats.n_bar, Par::Seq).unwrap();
        let start = t.model().clone();
        for _ in 0..3 {
            t.step(&mut src).unwrap();
        }
        let d6b = velofcn_fcn::LayerId::Deconv6b.index();
        for (i, (a, b)) in t.model().layers().iter().zip(start.layers()).enumerate() {
            if i != d6b {
                assert_eq!(
                    (&a.weight, &a.bias),
                    (&b.weight, &b.bias),
                    "layer {i} moved"
                );
            }
        }
        let (a, b) = (&t.model().layers()[d6b], &start.layers()[d6b]);
        let taps = cfg.model.deconv6b.kernel[0] * cfg.model.deconv6b.kernel[1];
        let per = 26 * taps;
        for (ca, cb) in a.weight.chunks_exact(per).zip(b.weight.chunks_exact(per)) {
            assert_eq!(ca[..24 * taps], cb[..24 * taps]);
        }
        assert_eq!(a.bias[..24], b.bias[..24]);
        assert_ne!(a.bias[24..], b.bias[24..], "the head did not train");
        // The 24-channel network cannot train a head it does not have.
        let no_head = TrainConfig {
            model: paper,
            ..cfg
        };
        assert!(Trainer::from_model(no_head, &base, stats.n_bar, Par::Seq).is_err());
    }

    #[test]
    fn same_seed_same_run_and_resume_is_exact() {
        let cfg = TrainConfig {
            steps: 6,
            ..tiny_config()
        };
        let mut src = toy_source(&cfg, 0..5);
        let proj = Projector::new(cfg.projector).unwrap();
        let stats = dataset_stats(&mut src, &proj, 0).unwrap();
        let n_bar = stats.n_bar;
        let run = |steps: u64, src: &mut MemorySource| {
            let mut t = Trainer::new(cfg.clone(), &stats, Par::Seq).unwrap();
            let reps: Vec<StepReport> = (0..steps).map(|_| t.step(src).unwrap()).collect();
            (t, reps)
        };
        let (a, ra) = run(6, &mut src);
        let (b, rb) = run(6, &mut src);
        assert_eq!(a.model(), b.model());
        assert_eq!(ra, rb);
        let other = Trainer::new(
            TrainConfig {
                seed: 2,
                ..cfg.clone()
            },
            &stats,
            Par::Seq,
        )
        .unwrap();
        assert_ne!(other.model(), a.model());
        // 3 steps, checkpoint, reload, 3 more: the same as 6 in one go.
        let (half, _) = run(3, &mut src);
        let dir = std::env::temp_dir().join(format!("velofcn-train-resume-{}", std::process::id()));
        let stem = dir.join("ckpt");
        let meta = crate::checkpoint::CheckpointMeta {
            format: crate::checkpoint::FORMAT.into(),
            step: half.step_count(),
            n_bar,
            elapsed_s: 0.0,
            train: cfg.clone(),
            data: serde_json::Value::Null,
            last_step: None,
            validation: vec![],
            notes: vec![],
        };
        crate::checkpoint::save(&stem, half.model(), half.optimizer(), &meta).unwrap();
        let (fcn, opt, meta2) = crate::checkpoint::load(&stem).unwrap();
        assert_eq!(meta2, meta);
        let mut resumed =
            Trainer::with_state(cfg.clone(), fcn, opt, meta2.n_bar, Par::Seq).unwrap();
        let rest: Vec<StepReport> = (0..3).map(|_| resumed.step(&mut src).unwrap()).collect();
        assert_eq!(resumed.model(), a.model());
        assert_eq!(rest, ra[3..]);
        std::fs::remove_dir_all(&dir).ok();
    }
}
