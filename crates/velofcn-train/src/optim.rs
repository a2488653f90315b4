//! Optimizers with a saveable state (so that a resumed run continues exactly), and the learning-rate schedule.
//!
//! The update rules are those of `velofcn_fcn::{Sgd, Adam}`; they are restated here because a checkpoint must
//! carry the moments, which those types keep private.

use serde::{Deserialize, Serialize};
use velofcn_fcn::{Fcn, FcnConfig, Gradients};

use crate::error::{Result, TrainError};

/// Which optimizer, and its constants.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct OptimConfig {
    /// `"adam"` or `"sgd"` (SGD with classical momentum).
    pub kind: OptimKind,
    /// Peak learning rate.
    pub lr: f64,
    /// SGD momentum.
    pub momentum: f64,
    /// Adam's first-moment decay.
    pub beta1: f64,
    /// Adam's second-moment decay.
    pub beta2: f64,
    /// Adam's denominator guard.
    pub eps: f64,
    /// L2 weight decay added to the gradient.
    pub weight_decay: f64,
    /// Clip the gradient's global L2 norm to this (0 = no clipping).
    pub clip_norm: f64,
    /// Linear warm-up steps from 0 to `lr`.
    pub warmup_steps: u64,
    /// Cosine decay from `lr` after warm-up to `lr * final_lr_frac` at the run's last step.
    pub final_lr_frac: f64,
}

/// The optimizer family.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum OptimKind {
    /// Adam (Kingma & Ba 2015) with bias correction.
    Adam,
    /// SGD with momentum: `v = mu v + g + wd p; p -= lr v`.
    Sgd,
}

impl Default for OptimConfig {
    fn default() -> Self {
        Self {
            kind: OptimKind::Adam,
            lr: 1e-3,
            momentum: 0.9,
            beta1: 0.9,
            beta2: 0.999,
            eps: 1e-8,
            weight_decay: 0.0,
            clip_norm: 0.0,
            warmup_steps: 50,
            final_lr_frac: 0.05,
        }
    }
}

impl OptimConfig {
    /// Rejects out-of-range constants.
    pub fn validate(&self) -> Result<()> {
        let checks: [(&'static str, f64, bool); 7] = [
            ("optim.lr", self.lr, self.lr > 0.0),
            (
                "optim.momentum",
                self.momentum,
                (0.0..1.0).contains(&self.momentum),
            ),
            ("optim.beta1", self.beta1, (0.0..1.0).contains(&self.beta1)),
            ("optim.beta2", self.beta2, (0.0..1.0).contains(&self.beta2)),
            ("optim.eps", self.eps, self.eps > 0.0),
            (
                "optim.weight_decay",
                self.weight_decay,
                self.weight_decay >= 0.0,
            ),
            (
                "optim.final_lr_frac",
                self.final_lr_frac,
                (0.0..=1.0).contains(&self.final_lr_frac),
            ),
        ];
        for (field, v, ok) in checks {
            if !(v.is_finite() && ok) {
                return Err(TrainError::Config {
                    field,
                    reason: format!("out of range: {v}"),
                });
            }
        }
        if !(self.clip_norm.is_finite() && self.clip_norm >= 0.0) {
            return Err(TrainError::Config {
                field: "optim.clip_norm",
                reason: format!("must be >= 0, got {}", self.clip_norm),
            });
        }
        Ok(())
    }

    /// The learning rate at `step` (0-based) of a run of `total` steps: linear warm-up, then cosine decay.
    pub fn lr_at(&self, step: u64, total: u64) -> f64 {
        if step < self.warmup_steps {
            return self.lr * (step + 1) as f64 / self.warmup_steps as f64;
        }
        let span = total.saturating_sub(self.warmup_steps).max(1) as f64;
        let t = ((step - self.warmup_steps) as f64 / span).min(1.0);
        let f = self.final_lr_frac
            + (1.0 - self.final_lr_frac) * 0.5 * (1.0 + (std::f64::consts::PI * t).cos());
        self.lr * f
    }
}

/// An optimizer with its state: the step count and one or two moment buffers shaped like the parameters.
#[derive(Debug, Clone)]
pub struct Optimizer {
    cfg: OptimConfig,
    /// Updates applied so far.
    pub t: u64,
    /// Adam's first moment / SGD's velocity.
    pub m: Gradients,
    /// Adam's second moment (unused by SGD).
    pub v: Gradients,
}

impl Optimizer {
    /// A fresh optimizer for models of `model`'s shape.
    pub fn new(cfg: OptimConfig, model: &FcnConfig) -> Result<Self> {
        cfg.validate()?;
        Ok(Self {
            cfg,
            t: 0,
            m: Gradients::zeros(model),
            v: Gradients::zeros(model),
        })
    }

    /// The constants.
    pub fn config(&self) -> &OptimConfig {
        &self.cfg
    }

    /// Clips `grads` to the configured global norm; returns the norm before clipping.
    pub fn clip(&self, grads: &mut Gradients) -> f32 {
        let norm = grads.global_norm();
        let c = self.cfg.clip_norm as f32;
        if c > 0.0 && norm > c {
            grads.scale(c / norm);
        }
        norm
    }

    /// One update with learning rate `lr`.
    pub fn step(&mut self, fcn: &mut Fcn, grads: &Gradients, lr: f64) -> Result<()> {
        if fcn.config() != grads.config() || grads.config() != self.m.config() {
            return Err(TrainError::Config {
                field: "model",
                reason: "optimizer state was made for another model".into(),
            });
        }
        self.t += 1;
        let c = self.cfg;
        let (lr, wd) = (lr as f32, c.weight_decay as f32);
        let (b1, b2, eps, mu) = (
            c.beta1 as f32,
            c.beta2 as f32,
            c.eps as f32,
            c.momentum as f32,
        );
        let c1 = 1.0 - (c.beta1).powf(self.t as f64) as f32;
        let c2 = 1.0 - (c.beta2).powf(self.t as f64) as f32;
        let layers = fcn
            .layers_mut()
            .iter_mut()
            .zip(grads.layers())
            .zip(self.m.layers_mut())
            .zip(self.v.layers_mut());
        for (((p, g), m), v) in layers {
            let ps = p.weight.iter_mut().chain(p.bias.iter_mut());
            let gs = g.weight.iter().chain(&g.bias);
            let ms = m.weight.iter_mut().chain(m.bias.iter_mut());
            let vs = v.weight.iter_mut().chain(v.bias.iter_mut());
            for (((p, &g), m), v) in ps.zip(gs).zip(ms).zip(vs) {
                let g = g + wd * *p;
                match c.kind {
                    OptimKind::Sgd => {
                        *m = mu * *m + g;
                        *p -= lr * *m;
                    }
                    OptimKind::Adam => {
                        *m = b1 * *m + (1.0 - b1) * g;
                        *v = b2 * *v + (1.0 - b2) * g * g;
                        *p -= lr * (*m / c1) / ((*v / c2).sqrt() + eps);
                    }
                }
            }
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn schedule_warms_up_then_decays() {
        let c = OptimConfig {
            lr: 1.0,
            warmup_steps: 10,
            final_lr_frac: 0.1,
            ..Default::default()
        };
        assert!((c.lr_at(0, 110) - 0.1).abs() < 1e-12);
        assert!((c.lr_at(9, 110) - 1.0).abs() < 1e-12);
        assert!((c.lr_at(10, 110) - 1.0).abs() < 1e-12);
        assert!((c.lr_at(60, 110) - 0.55).abs() < 1e-12);
        assert!((c.lr_at(110, 110) - 0.1).abs() < 1e-12);
        assert!((c.lr_at(500, 110) - 0.1).abs() < 1e-12);
        for s in 10..110 {
            assert!(c.lr_at(s + 1, 110) <= c.lr_at(s, 110));
        }
    }

    /// Both rules match `velofcn_fcn`'s optimizers step for step.
    #[test]
    fn updates_match_the_engine_optimizers() {
        let cfg = FcnConfig::default();
        let f0 = Fcn::init(cfg.clone(), 1).unwrap();
        let mut g = Gradients::zeros(&cfg);
        for (i, l) in g.layers_mut().iter_mut().enumerate() {
            for (j, w) in l.weight.iter_mut().chain(l.bias.iter_mut()).enumerate() {
                *w = ((i * 31 + j * 7) % 13) as f32 * 0.01 - 0.06;
            }
        }
        for kind in [OptimKind::Adam, OptimKind::Sgd] {
            let oc = OptimConfig {
                kind,
                lr: 0.01,
                ..Default::default()
            };
            let mut ours = Optimizer::new(oc, &cfg).unwrap();
            let (mut a, mut b) = (f0.clone(), f0.clone());
            let mut adam = velofcn_fcn::Adam::new(0.01);
            let mut sgd = velofcn_fcn::Sgd::new(0.01, 0.9);
            for _ in 0..3 {
                ours.step(&mut a, &g, 0.01).unwrap();
                match kind {
                    OptimKind::Adam => adam.step(&mut b, &g).unwrap(),
                    OptimKind::Sgd => sgd.step(&mut b, &g).unwrap(),
                }
            }
            let diff = a
                .layers()
                .iter()
                .zip(b.layers())
                .flat_map(|(x, y)| x.weight.iter().zip(&y.weight))
                .map(|(x, y)| (x - y).abs())
                .fold(0.0f32, f32::max);
            assert!(diff < 1e-6, "{kind:?}: {diff}");
            assert_ne!(a, f0);
        }
    }
}
