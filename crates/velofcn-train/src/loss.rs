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
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    /// 2 x 4 map: cells 0-2 car A (n = 3), cell 3 car B (n = 1), cells 4-5 background, 6 ignored, 7 empty.
    fn hand_made() -> Sample {
        let mut s = Sample::new(2, 4);
        use CellLabel::*;
        s.labels.copy_from_slice(&[
            Vehicle, Vehicle, Vehicle, Vehicle, Background, Background, Ignore, Empty,
        ]);
        s.owner
            .copy_from_slice(&[0, 0, 0, 1, u32::MAX, u32::MAX, u32::MAX, u32::MAX]);
        s.cells_per_car = vec![3, 1];
        s.stats = velofcn_geom::TargetStats {
            vehicle: 4,
            background: 2,
            ignored: 1,
        };
        s
    }

    #[test]
    fn weights_match_w1_and_w2_by_hand() {
        let s = hand_made();
        let (k, n_bar) = (4.0, 2.0);
        // w1 = k |V| / (|P| - |V|) = 4 * 4 / 2 = 8 for background; w2 = n_bar / n(p): 2/3 for A, 2 for B.
        assert_eq!(
            cell_weights(CellLabel::Background, 0, n_bar, k, 4, 2),
            (8.0, 1.0)
        );
        let (wa, wa2) = cell_weights(CellLabel::Vehicle, 3, n_bar, k, 4, 2);
        assert!((wa - 2.0 / 3.0).abs() < 1e-15 && (wa2 - 2.0 / 3.0).abs() < 1e-15);
        assert_eq!(
            cell_weights(CellLabel::Vehicle, 1, n_bar, k, 4, 2),
            (2.0, 2.0)
        );
        assert_eq!(
            cell_weights(CellLabel::Ignore, 0, n_bar, k, 4, 2),
            (0.0, 0.0)
        );
        assert_eq!(
            cell_weights(CellLabel::Empty, 0, n_bar, k, 4, 2),
            (0.0, 0.0)
        );

        // Zero logits: every L_obj is ln 2. Box outputs 1, targets 0: every L_box is 24.
        let cfg = LossConfig {
            k,
            w_box: 0.5,
            w2_max: 0.0,
            w_heading: 1.0,
        };
        let logits = vec![0.0; 16];
        let boxes = vec![1.0; 24 * 8];
        let (mut gl, mut gb) = (vec![9.0; 16], vec![9.0; 24 * 8]);
        let p = Loss { cfg, n_bar }
            .frame(&s, &logits, &boxes, &mut gl, &mut gb, 1.0)
            .unwrap();
        let ln2 = std::f64::consts::LN_2;
        assert!(
            (p.obj - ln2 * (3.0 * 2.0 / 3.0 + 2.0 + 2.0 * 8.0)).abs() < 1e-9,
            "{p:?}"
        );
        assert!(
            (p.boxes - 0.5 * (3.0 * 2.0 / 3.0 * 24.0 + 2.0 * 24.0)).abs() < 1e-9,
            "{p:?}"
        );
        // Ignored and empty cells get no gradient, background no box gradient.
        for c in [6, 7] {
            assert_eq!((gl[c], gl[8 + c]), (0.0, 0.0));
        }
        for j in 0..24 {
            for c in 4..8 {
                assert_eq!(gb[j * 8 + c], 0.0);
            }
            assert!((gb[j * 8 + 3] - 2.0 * 0.5 * 2.0).abs() < 1e-6);
        }
        // A car cell pushes its vehicle logit up, a background cell pushes it down.
        assert!(gl[8] < 0.0 && gl[8 + 4] > 0.0);
    }

    #[test]
    fn w2_max_clips_only_small_cars() {
        // n_bar = 2: car A (3 cells) has w2 = 2/3, car B (1 cell) has w2 = 2; a bound of 1 clips only B.
        let s = hand_made();
        let (logits, boxes) = (vec![0.0; 16], vec![1.0; 24 * 8]);
        let loss = |w2_max| {
            let cfg = LossConfig {
                k: 4.0,
                w_box: 0.5,
                w2_max,
                w_heading: 1.0,
            };
            let (mut gl, mut gb) = (vec![0.0; 16], vec![0.0; 24 * 8]);
            let p = Loss { cfg, n_bar: 2.0 }
                .frame(&s, &logits, &boxes, &mut gl, &mut gb, 1.0)
                .unwrap();
            (p, gb[3], gb[0])
        };
        let (free, gb_b, gb_a) = loss(0.0);
        let (clipped, gb_b_clip, gb_a_clip) = loss(1.0);
        let ln2 = std::f64::consts::LN_2;
        assert!((free.obj - clipped.obj - ln2 * (2.0 - 1.0)).abs() < 1e-9);
        assert!((free.boxes - clipped.boxes - 0.5 * 24.0 * (2.0 - 1.0)).abs() < 1e-9);
        assert!((gb_b - 2.0 * gb_b_clip).abs() < 1e-6 && gb_a == gb_a_clip);
    }

    #[test]
    fn no_vehicle_means_no_background_weight() {
        let mut s = hand_made();
        s.labels.iter_mut().for_each(|l| {
            if *l == CellLabel::Vehicle {
                *l = CellLabel::Background
            }
        });
        s.owner.fill(u32::MAX);
        s.stats = velofcn_geom::TargetStats {
            vehicle: 0,
            background: 6,
            ignored: 1,
        };
        let (mut gl, mut gb) = (vec![0.0; 16], vec![0.0; 24 * 8]);
        let p = Loss {
            cfg: LossConfig::default(),
            n_bar: 2.0,
        }
        .frame(&s, &[0.3; 16], &[0.0; 192], &mut gl, &mut gb, 1.0)
        .unwrap();
        assert_eq!(p.total(), 0.0);
    }

    #[test]
    fn gradient_matches_finite_differences() {
        gradient_fd(24);
    }

    #[test]
    fn gradient_with_the_front_rear_head_matches_finite_differences() {
        gradient_fd(26);
    }

    #[test]
    fn the_front_rear_loss_follows_the_flip_of_each_car() {
        // Zero head logits: ln 2 per car cell, weighted by w2 (2/3 for A's 3 cells, 2 for B's one).
        let mut s = hand_made();
        s.flipped = vec![true, false];
        let cfg = LossConfig {
            w_heading: 0.5,
            ..LossConfig::default()
        };
        let (mut gl, mut gb) = (vec![0.0; 16], vec![0.0; 26 * 8]);
        let p = Loss { cfg, n_bar: 2.0 }
            .frame(&s, &[0.0; 16], &[0.0; 26 * 8], &mut gl, &mut gb, 1.0)
            .unwrap();
        let ln2 = std::f64::consts::LN_2;
        assert!((p.heading - 0.5 * ln2 * (3.0 * 2.0 / 3.0 + 2.0)).abs() < 1e-9);
        // Car A (flipped) pushes channel 25 up, car B channel 24; other cells get no head gradient.
        assert!(gb[25 * 8] < 0.0 && gb[24 * 8] > 0.0);
        assert!(gb[24 * 8 + 3] < 0.0 && gb[25 * 8 + 3] > 0.0);
        for c in 4..8 {
            assert_eq!((gb[24 * 8 + c], gb[25 * 8 + c]), (0.0, 0.0));
        }
        // The 24-channel output has no head loss.
        let mut gb24 = vec![0.0; 24 * 8];
        let p24 = Loss { cfg, n_bar: 2.0 }
            .frame(&s, &[0.0; 16], &[0.0; 24 * 8], &mut gl, &mut gb24, 1.0)
            .unwrap();
        assert_eq!(p24.heading, 0.0);
        assert_eq!(p24.obj, p.obj);
    }

    fn gradient_fd(channels: usize) {
        let mut s = hand_made();
        s.flipped = vec![true, false];
        let cfg = LossConfig {
            k: 4.0,
            w_box: 0.3,
            w2_max: 0.0,
            w_heading: 1.0,
        };
        let mut rng = ChaCha8Rng::seed_from_u64(1);
        let logits: Vec<f32> = (0..16).map(|_| rng.random_range(-3.0..3.0)).collect();
        s.boxes
            .iter_mut()
            .for_each(|b| *b = rng.random_range(-2.0..2.0));
        let boxes: Vec<f32> = (0..channels * 8)
            .map(|_| rng.random_range(-2.0..2.0))
            .collect();
        let scale = 0.5;
        let (mut gl, mut gb) = (vec![0.0; 16], vec![0.0; channels * 8]);
        Loss { cfg, n_bar: 2.5 }
            .frame(&s, &logits, &boxes, &mut gl, &mut gb, scale)
            .unwrap();
        let loss = |l: &[f32], b: &[f32]| {
            let (mut a, mut c) = (vec![0.0; 16], vec![0.0; channels * 8]);
            scale
                * Loss { cfg, n_bar: 2.5 }
                    .frame(&s, l, b, &mut a, &mut c, 1.0)
                    .unwrap()
                    .total()
        };
        let h = 1e-2f32;
        // Central differences over every logit (which = 0) and every box value (which = 1).
        for (which, grad) in [(0, &gl), (1, &gb)] {
            for (i, &g) in grad.iter().enumerate() {
                let (mut up, mut dn) = (
                    [logits.clone(), boxes.clone()],
                    [logits.clone(), boxes.clone()],
                );
                up[which][i] += h;
                dn[which][i] -= h;
                let step = up[which][i] as f64 - dn[which][i] as f64;
                let fd = (loss(&up[0], &up[1]) - loss(&dn[0], &dn[1])) / step;
                assert!(
                    (fd - g as f64).abs() < 1e-3 * (1.0 + fd.abs()),
                    "{} {i}: fd {fd} vs {g}",
                    ["logit", "box"][which]
                );
            }
        }
    }
}
