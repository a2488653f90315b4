//! Parameter update rules (SGD with momentum, Adam) that step an [`Fcn`] in place from [`Gradients`].

use crate::error::{Error, Result};
use crate::model::{Fcn, Gradients};

fn check(fcn: &Fcn, grads: &Gradients) -> Result<()> {
    if fcn.config() != grads.config() {
        return Err(Error::ConfigMismatch(
            "gradients were made for another config",
        ));
    }
    Ok(())
}

/// Applies `f(param, grad, state_a, state_b)` to every scalar, allocating the state on first use.
fn for_each(
    fcn: &mut Fcn,
    grads: &Gradients,
    a: &mut Option<Gradients>,
    b: &mut Option<Gradients>,
    mut f: impl FnMut(&mut f32, f32, &mut f32, &mut f32),
) {
    let a = a.get_or_insert_with(|| Gradients::zeros(grads.config()));
    let b = b.get_or_insert_with(|| Gradients::zeros(grads.config()));
    for (((p, g), sa), sb) in fcn
        .layers_mut()
        .iter_mut()
        .zip(grads.layers())
        .zip(a.layers_mut())
        .zip(b.layers_mut())
    {
        // Weights and biases as separate plain slice zips (a chained iterator does not vectorize).
        apply(
            &mut p.weight,
            &g.weight,
            &mut sa.weight,
            &mut sb.weight,
            &mut f,
        );
        apply(&mut p.bias, &g.bias, &mut sa.bias, &mut sb.bias, &mut f);
    }
}

fn apply(
    p: &mut [f32],
    g: &[f32],
    a: &mut [f32],
    b: &mut [f32],
    f: &mut impl FnMut(&mut f32, f32, &mut f32, &mut f32),
) {
    for (((p, &g), a), b) in p.iter_mut().zip(g).zip(a.iter_mut()).zip(b.iter_mut()) {
        f(p, g, a, b);
    }
}

/// SGD with classical momentum and L2 weight decay: `v = momentum*v + g + wd*p; p -= lr*v`.
#[derive(Clone, Debug)]
pub struct Sgd {
    /// Learning rate.
    pub lr: f32,
    /// Momentum factor (0 = plain SGD).
    pub momentum: f32,
    /// L2 weight decay added to the gradient.
    pub weight_decay: f32,
    velocity: Option<Gradients>,
    unused: Option<Gradients>,
}

impl Sgd {
    /// SGD with `lr` and `momentum`, no weight decay.
    pub fn new(lr: f32, momentum: f32) -> Self {
        Self {
            lr,
            momentum,
            weight_decay: 0.0,
            velocity: None,
            unused: None,
        }
    }

    /// One update. Allocates the velocity on the first call only.
    pub fn step(&mut self, fcn: &mut Fcn, grads: &Gradients) -> Result<()> {
        check(fcn, grads)?;
        let (lr, mu, wd) = (self.lr, self.momentum, self.weight_decay);
        for_each(
            fcn,
            grads,
            &mut self.velocity,
            &mut self.unused,
            |p, g, v, _| {
                *v = mu * *v + g + wd * *p;
                *p -= lr * *v;
            },
        );
        Ok(())
    }
}

/// Adam (Kingma & Ba 2015) with bias correction.
#[derive(Clone, Debug)]
pub struct Adam {
    /// Learning rate.
    pub lr: f32,
    /// First-moment decay.
    pub beta1: f32,
    /// Second-moment decay.
    pub beta2: f32,
    /// Denominator guard.
    pub eps: f32,
    t: i32,
    m: Option<Gradients>,
    v: Option<Gradients>,
}

impl Adam {
    /// Adam with `lr` and the usual `beta1 = 0.9, beta2 = 0.999, eps = 1e-8`.
    pub fn new(lr: f32) -> Self {
        Self {
            lr,
            beta1: 0.9,
            beta2: 0.999,
            eps: 1e-8,
            t: 0,
            m: None,
            v: None,
        }
    }

    /// Steps taken so far.
    pub fn steps(&self) -> i32 {
        self.t
    }

    /// One update. Allocates the moments on the first call only.
    pub fn step(&mut self, fcn: &mut Fcn, grads: &Gradients) -> Result<()> {
        check(fcn, grads)?;
        self.t = self.t.saturating_add(1);
        let (b1, b2, eps) = (self.beta1, self.beta2, self.eps);
        let c1 = 1.0 - b1.powi(self.t);
        let c2 = 1.0 - b2.powi(self.t);
        let lr = self.lr;
        for_each(fcn, grads, &mut self.m, &mut self.v, |p, g, m, v| {
            *m = b1 * *m + (1.0 - b1) * g;
            *v = b2 * *v + (1.0 - b2) * g * g;
            *p -= lr * (*m / c1) / ((*v / c2).sqrt() + eps);
        });
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::FcnConfig;

    /// On f(p) = 0.5 * |p - t|^2 (gradient p - t) both optimizers converge to t.
    #[test]
    fn optimizers_minimize_a_quadratic() {
        let mut c = FcnConfig::default();
        for l in [
            &mut c.conv1,
            &mut c.conv2,
            &mut c.conv3,
            &mut c.deconv4,
            &mut c.deconv5a,
            &mut c.deconv5b,
        ] {
            l.out_channels = 2;
        }
        let fcn0 = Fcn::init(c.clone(), 5).unwrap();
        let target = Fcn::init(c, 6).unwrap();
        let dist = |f: &Fcn| {
            f.layers()
                .iter()
                .zip(target.layers())
                .flat_map(|(a, b)| a.weight.iter().zip(&b.weight))
                .map(|(a, b)| (a - b).abs())
                .fold(0.0f32, f32::max)
        };
        let grad = |f: &Fcn| {
            let mut g = Gradients::zeros(f.config());
            for ((gl, pl), tl) in g
                .layers_mut()
                .iter_mut()
                .zip(f.layers())
                .zip(target.layers())
            {
                for ((g, p), t) in gl.weight.iter_mut().zip(&pl.weight).zip(&tl.weight) {
                    *g = p - t;
                }
            }
            g
        };
        let mut f = fcn0.clone();
        let mut sgd = Sgd::new(0.1, 0.9);
        for _ in 0..200 {
            let g = grad(&f);
            sgd.step(&mut f, &g).unwrap();
        }
        assert!(dist(&f) < 1e-4, "sgd {}", dist(&f));
        let mut f = fcn0;
        let mut adam = Adam::new(0.01);
        for _ in 0..1500 {
            let g = grad(&f);
            adam.step(&mut f, &g).unwrap();
        }
        assert!(dist(&f) < 1e-2, "adam {}", dist(&f));
        assert_eq!(adam.steps(), 1500);
    }
}
