//! The multi-task loss of the paper's "Multi-Task Training" and "Training strategies", with its gradient with
//! respect to the network outputs.
//!
//! For one frame with point set `P` (cells holding a point, ignored cells removed) and vehicle points `V`:
//!
//! `L = sum_{p in P} w1(p) w2(p) L_obj(p) + w_box sum_{p in V} w2(p) L_box(p)`
//!
//! - `L_obj(p) = -log softmax(o^a_p)_{l_p}` (the softmax loss of the objectness equation). The paper writes the
//!   softmax over `exp(-o)`; we use the usual `exp(+o)` so that channel 1 of the network's softmax is the
//!   vehicle probability, as `velofcn-fcn` and `velofcn-detect` read it. The two differ only by the sign of the
//!   logits, which the network learns either way.
//! - `L_box(p) = |o^b_p - b'_p|^2` (the L2 box loss, targets of eq. 4), on vehicle points only.
//! - `w1(p) = k |V| / (|P| - |V|)` for background points, 1 for vehicle points (k = 4 in the paper).
//! - `w2(p) = n_bar / n(p)` for vehicle points, 1 for background, with `n(p)` the number of points of `p`'s
//!   vehicle in this (augmented) frame and `n_bar` the mean points per vehicle over the training set.
//!
//! The gradient is `dL/do^a_{p,c} = w1 w2 (softmax(o^a_p)_c - [c = l_p])` and
//! `dL/do^b_p = 2 w_box w2 (o^b_p - b'_p)`.
//!
//! Not in the paper: when the box output has the 2 front/rear channels (26 instead of 24), vehicle points add
//! `w_heading w2 L_head(p)`, with `L_head(p) = -log softmax(o^h_p)_{f_p}` and `f_p` = 1 when the vehicle faces
//! opposite to the canonical heading its box target is encoded with ([`crate::sample::Sample::flipped`]).

use serde::{Deserialize, Serialize};
use velofcn_geom::{CellLabel, ENCODING_LEN};

use crate::error::{Result, TrainError};
use crate::sample::Sample;

/// The loss's constants.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct LossConfig {
    /// The `k` of `w1`: background losses weigh as much as `k |V|` negative samples (paper: 4).
    pub k: f64,
    /// The weight of the box loss against the objectness loss.
    pub w_box: f64,
    /// Upper bound on `w2` (0 = none, the paper). Not in the paper: a car of one point otherwise weighs
    /// `n_bar` times a point of an average car, and its box target (where on the car the point lies) cannot be
    /// inferred from one point, so unclipped `w2` fills the box gradient with noise.
    pub w2_max: f64,
    /// The weight of the front/rear loss (used only by a network with that head).
    pub w_heading: f64,
}

impl Default for LossConfig {
    fn default() -> Self {
        Self {
            k: 4.0,
            w_box: 0.1,
            w2_max: 0.0,
            w_heading: 1.0,
        }
    }
}

impl LossConfig {
    /// Rejects negative or non-finite constants.
    pub fn validate(&self) -> Result<()> {
        for (field, v) in [
            ("loss.k", self.k),
            ("loss.w_box", self.w_box),
            ("loss.w2_max", self.w2_max),
            ("loss.w_heading", self.w_heading),
        ] {
            if !(v.is_finite() && v >= 0.0) {
                return Err(TrainError::Config {
                    field,
                    reason: format!("must be >= 0, got {v}"),
                });
            }
        }
        Ok(())
    }
}

/// The loss of one or more frames, by part.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct LossParts {
    /// `sum w1 w2 L_obj`.
    pub obj: f64,
    /// `w_box sum w2 L_box`.
    pub boxes: f64,
    /// `w_heading sum w2 L_head` (0 without the front/rear head).
    pub heading: f64,
    /// Vehicle cells.
    pub vehicle: usize,
    /// Background cells.
    pub background: usize,
}

impl LossParts {
    /// `obj + boxes + heading`.
    pub fn total(&self) -> f64 {
        self.obj + self.boxes + self.heading
    }

    /// Adds another frame's parts.
    pub fn add(&mut self, o: &LossParts) {
        self.obj += o.obj;
        self.boxes += o.boxes;
        self.heading += o.heading;
        self.vehicle += o.vehicle;
        self.background += o.background;
    }

    /// Divides the losses by `n` (e.g. frames in a batch); counts are kept.
    pub fn scaled(&self, s: f64) -> LossParts {
        LossParts {
            obj: self.obj * s,
            boxes: self.boxes * s,
            heading: self.heading * s,
            ..*self
        }
    }
}

/// The per-cell weights `(w1 w2, w2)` for the objectness and box losses; `(0, 0)` for cells without loss.
///
/// `vehicle` and `background` are `|V|` and `|P| - |V|` of the frame.
pub fn cell_weights(
    label: CellLabel,
    owner_cells: u32,
    n_bar: f64,
    k: f64,
    vehicle: usize,
    background: usize,
) -> (f64, f64) {
    match label {
        CellLabel::Empty | CellLabel::Ignore => (0.0, 0.0),
        CellLabel::Background => {
            let w1 = if background == 0 {
                0.0
            } else {
                k * vehicle as f64 / background as f64
            };
            (w1, 1.0)
        }
        CellLabel::Vehicle => {
            let w2 = if owner_cells == 0 {
                0.0
            } else {
                n_bar / owner_cells as f64
            };
            (w2, w2)
        }
    }
}

/// The loss with its dataset constant: `n_bar` of `w2`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Loss {
    /// The constants.
    pub cfg: LossConfig,
    /// Mean points per car over the training set.
    pub n_bar: f64,
}

impl Loss {
    /// Loss of one frame and its gradient w.r.t. the network outputs.
    ///
    /// - `logits`: `[2, rows, cols]` deconv6a output before the softmax, channel 1 = vehicle.
    /// - `boxes`: `[24, rows, cols]` deconv6b output, or `[26, rows, cols]` with the front/rear logits.
    /// - `grad_logits`, `grad_boxes`: overwritten with `dL/dlogits`, `dL/dboxes` times `scale` (e.g. `1 / batch`).
    ///
    /// The returned parts are unscaled. Allocates nothing.
    pub fn frame(
        &self,
        sample: &Sample,
        logits: &[f32],
        boxes: &[f32],
        grad_logits: &mut [f32],
        grad_boxes: &mut [f32],
        scale: f64,
    ) -> Result<LossParts> {
        let (cfg, n_bar) = (&self.cfg, self.n_bar);
        frame_impl(
            cfg,
            n_bar,
            sample,
            [logits, boxes],
            [grad_logits, grad_boxes],
            scale,
        )
    }
}

fn frame_impl(
    cfg: &LossConfig,
    n_bar: f64,
    sample: &Sample,
    [logits, boxes]: [&[f32]; 2],
    [grad_logits, grad_boxes]: [&mut [f32]; 2],
    scale: f64,
) -> Result<LossParts> {
    let n = sample.rows() * sample.cols();
    let heading = boxes.len() == (ENCODING_LEN + 2) * n;
    let box_len = if heading {
        boxes.len()
    } else {
        ENCODING_LEN * n
    };
    for (what, got, expected) in [
        ("logits", logits.len(), 2 * n),
        ("grad_logits", grad_logits.len(), 2 * n),
        ("boxes", boxes.len(), box_len),
        ("grad_boxes", grad_boxes.len(), box_len),
    ] {
        if got != expected {
            return Err(TrainError::Shape {
                what,
                expected,
                got,
            });
        }
    }
    grad_logits.fill(0.0);
    grad_boxes.fill(0.0);
    let (vehicle, background) = (sample.stats.vehicle, sample.stats.background);
    let mut parts = LossParts {
        vehicle,
        background,
        ..Default::default()
    };
    let (l0, l1) = logits.split_at(n);
    let (g0, g1) = grad_logits.split_at_mut(n);
    for k in 0..n {
        let label = sample.labels[k];
        let owner_cells = sample
            .cells_per_car
            .get(sample.owner[k] as usize)
            .copied()
            .unwrap_or(0);
        let (mut w_obj, mut w2) =
            cell_weights(label, owner_cells, n_bar, cfg.k, vehicle, background);
        if cfg.w2_max > 0.0 && label == CellLabel::Vehicle && w2 > cfg.w2_max {
            (w_obj, w2) = (cfg.w2_max, cfg.w2_max);
        }
        if w_obj == 0.0 && w2 == 0.0 {
            continue;
        }
        // Stable two-class log-softmax.
        let (a, b) = (l0[k] as f64, l1[k] as f64);
        let m = a.max(b);
        let lse = m + ((a - m).exp() + (b - m).exp()).ln();
        let (p0, p1) = ((a - lse).exp(), (b - lse).exp());
        let is_car = label == CellLabel::Vehicle;
        let own = if is_car { b } else { a };
        parts.obj += w_obj * (lse - own);
        let s = w_obj * scale;
        g0[k] = (s * (p0 - if is_car { 0.0 } else { 1.0 })) as f32;
        g1[k] = (s * (p1 - if is_car { 1.0 } else { 0.0 })) as f32;
        if is_car && cfg.w_box > 0.0 {
            let wb = cfg.w_box * w2;
            let mut sq = 0.0;
            for j in 0..ENCODING_LEN {
                let r = boxes[j * n + k] as f64 - sample.boxes[j * n + k] as f64;
                sq += r * r;
                grad_boxes[j * n + k] = (2.0 * wb * r * scale) as f32;
            }
            parts.boxes += wb * sq;
        }
        if is_car && heading && cfg.w_heading > 0.0 {
            let flipped = sample
                .flipped
                .get(sample.owner[k] as usize)
                .copied()
                .unwrap_or(false);
            let (i0, i1) = (ENCODING_LEN * n + k, (ENCODING_LEN + 1) * n + k);
            let (a, b) = (boxes[i0] as f64, boxes[i1] as f64);
            let m = a.max(b);
            let lse = m + ((a - m).exp() + (b - m).exp()).ln();
            let wh = cfg.w_heading * w2;
            parts.heading += wh * (lse - if flipped { b } else { a });
            let s = wh * scale;
            let (f0, f1) = if flipped { (0.0, 1.0) } else { (1.0, 0.0) };
            grad_boxes[i0] = (s * ((a - lse).exp() - f0)) as f32;
            grad_boxes[i1] = (s * ((b - lse).exp() - f1)) as f32;
        }
    }
    Ok(parts)
}

#[cfg(test)]
mod tests;
