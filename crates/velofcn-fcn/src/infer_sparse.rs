//! Inference with the box head evaluated only where it is read: the candidate cells.
//!
//! The detector decodes the box map only at candidate cells: a valid point whose vehicle probability is above
//! the background's and above the objectness threshold (the paper's "Testing Phase"). deconv6b, at full
//! resolution, and deconv5b, which only deconv6b reads, are most of the network's work; this context computes
//! the trunk, deconv5a and deconv6a densely, then deconv6b only at the candidate cells and deconv5b only at the
//! cells those read ([`crate::sparse`]). At every candidate the box map equals the dense computation's (up to
//! the order of the f32 sums); every other cell of the box map holds NaN ("not computed").

use crate::config::{BOX_CHANNELS, FcnConfig, LayerId, OBJ_CHANNELS};
use crate::error::{Result, check_lens};
use crate::layers::{softmax2_from_diff, softmax2_in_place};
use crate::model::Fcn;
use crate::net::Forward;
use crate::qconv::Int8Calibration;
use crate::sparse::SparseDeconv;
use faer::Par;

/// What one sparse forward computed.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct SparseStats {
    /// Candidate cells: the box map's cells that were computed.
    pub candidates: usize,
    /// deconv5b cells computed for them (of `h/2 * w/4` with the default strides).
    pub deconv5b_cells: usize,
}

/// Preallocated buffers for sparse forward passes of one `(config, h, w)`, batch 1. After the first
/// [`SparseInferenceContext::forward_into`] a forward makes no heap allocation.
pub struct SparseInferenceContext {
    fwd: Forward,
    d5b: SparseDeconv,
    d6b: SparseDeconv,
    /// Per deconv5b output cell: read by a candidate of this run.
    need: Vec<bool>,
    /// Candidates of this run.
    cand: Vec<u32>,
    packed_for: u64,
}

impl std::fmt::Debug for SparseInferenceContext {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("SparseInferenceContext")
            .field("dims", &self.dims())
            .finish_non_exhaustive()
    }
}

impl SparseInferenceContext {
    /// Allocates everything for inputs of shape `[1, 2, h, w]`. Errors when the config does not fit `h x w`.
    pub fn new(config: &FcnConfig, h: usize, w: usize) -> Result<Self> {
        let fwd = Forward::for_inference(config, 1, h, w, false)?;
        let s5b = fwd.shapes[LayerId::Deconv5b.index()];
        let s6b = fwd.shapes[LayerId::Deconv6b.index()];
        Ok(Self {
            d5b: SparseDeconv::new(&s5b),
            d6b: SparseDeconv::new(&s6b),
            need: vec![false; s5b.ho * s5b.wo],
            cand: Vec::with_capacity(h * w),
            packed_for: 0,
            fwd,
        })
    }

    /// `(h, w)` this context was built for.
    pub fn dims(&self) -> (usize, usize) {
        (self.fwd.h, self.fwd.w)
    }

    /// Runs the trunk (conv2, conv3, deconv4, deconv5a) in int8 with `cal` from now on, or in f32 with `None`
    /// ([`crate::Int8Calibration`]). Errors when a maximum is not finite and positive.
    pub fn set_int8(&mut self, cal: Option<Int8Calibration>) -> Result<()> {
        self.fwd.set_int8(cal)
    }

    /// The int8 calibration in use (`None`: the trunk runs in f32).
    pub fn int8(&self) -> Option<Int8Calibration> {
        self.fwd.int8()
    }

    /// The int8 calibration of `fcn` on `inputs` (each `[1, 2, h, w]`):
    /// [`crate::InferenceContext::calibrate_int8`] on a dense context of this one's size (allocated for the
    /// call). The context's own setting is kept.
    ///
    /// Errors: no input, an input of the wrong length, or a model of another config.
    pub fn calibrate_int8(
        &mut self,
        fcn: &Fcn,
        inputs: &[&[f32]],
        par: Par,
    ) -> Result<Int8Calibration> {
        let (h, w) = self.dims();
        crate::InferenceContext::new(&self.fwd.config, 1, h, w)?.calibrate_int8(fcn, inputs, par)
    }

    /// Wall time of each layer (in [`crate::LAYERS`] order) during the last forward, seconds: deconv5b's and
    /// deconv6b's are their sparse evaluations.
    pub fn layer_times(&self) -> [f64; 8] {
        self.fwd.times
    }

    /// Number of values of each output: `(objectness, boxes)` = `(2*h*w, C*h*w)`, C = 24 or 26.
    pub fn output_lens(&self) -> (usize, usize) {
        let n = self.fwd.h * self.fwd.w;
        (OBJ_CHANNELS * n, self.fwd.config.deconv6b.out_channels * n)
    }

    /// Runs the network on `input` (`[1, 2, h, w]`, as [`crate::InferenceContext::forward`]) into
    /// `objectness_out` (`[2, h, w]` softmax, every cell) and `boxes_out` (`[C, h, w]`: deconv6b, with the
    /// front/rear softmax in channels 24-25, at the candidate cells only; NaN elsewhere).
    ///
    /// A cell `k` is a candidate when `valid[k] != 0` (the point map's mask plane) and its vehicle probability
    /// is above both the background's and `threshold`, the detector's rule (`DetectConfig::objectness_threshold`).
    ///
    /// `par` is the parallelism of the trunk and of the sparse head ([`crate::sparse`]'s two workers).
    ///
    /// Errors: the input, `valid` or an output has the wrong length, or `fcn` has another config than the
    /// context (nothing is written then).
    #[allow(clippy::too_many_arguments)]
    pub fn forward_into(
        &mut self,
        fcn: &Fcn,
        input: &[f32],
        valid: &[f32],
        threshold: f32,
        objectness_out: &mut [f32],
        boxes_out: &mut [f32],
        par: Par,
    ) -> Result<SparseStats> {
        let n = self.fwd.h * self.fwd.w;
        let (obj, boxes) = self.output_lens();
        check_lens(&[
            ("valid", n, valid.len()),
            ("objectness_out", obj, objectness_out.len()),
            ("boxes_out", boxes, boxes_out.len()),
        ])?;
        self.fwd.run(fcn, input, par)?;
        softmax2_from_diff(&self.fwd.acts[LayerId::Deconv6a.index()], objectness_out);
        if self.packed_for != fcn.stamp() {
            self.d5b.pack(&fcn.layer(LayerId::Deconv5b).weight);
            self.d6b.pack(&fcn.layer(LayerId::Deconv6b).weight);
            self.packed_for = fcn.stamp();
        }
        let t0 = std::time::Instant::now();
        // Candidates, and the deconv5b cells they read.
        let (bg, fg) = objectness_out.split_at(n);
        self.cand.clear();
        self.d6b.clear();
        for k in 0..n {
            if valid[k] != 0.0 && fg[k] > bg[k] && fg[k] > threshold {
                self.cand.push(k as u32);
                self.d6b.push(k);
            }
        }
        self.need.fill(false);
        for &k in &self.cand {
            let need = &mut self.need;
            self.d6b.inputs_of(k as usize, |i| need[i] = true);
        }
        self.d5b.clear();
        for (i, _) in self.need.iter().enumerate().filter(|(_, need)| **need) {
            self.d5b.push(i);
        }
        // deconv5b at the needed cells, from concat(conv2, deconv4).
        let (acts, int8) = self.fwd.acts_and_int8();
        let (lo, hi) = acts.split_at_mut(LayerId::Deconv5b.index());
        let d5b_out = &mut hi[0];
        let b5 = &fcn.layer(LayerId::Deconv5b).bias;
        let srcs5 = [
            &lo[LayerId::Conv2.index()][..],
            &lo[LayerId::Deconv4.index()][..],
        ];
        let mut int8 = int8;
        if !int8
            .as_deref_mut()
            .is_some_and(|q| q.run_sparse_5b(fcn, self.d5b.cells(), d5b_out, par))
        {
            self.d5b.run(&srcs5, b5, true, d5b_out, par);
        }
        let t1 = std::time::Instant::now();
        // deconv6b at the candidates, from concat(conv1, deconv5b).
        boxes_out.fill(f32::NAN);
        let b6 = &fcn.layer(LayerId::Deconv6b).bias;
        let srcs6 = [
            &acts[LayerId::Conv1.index()][..],
            &acts[LayerId::Deconv5b.index()][..],
        ];
        let read = self.d5b.cells();
        let sparse_6b = int8.is_some_and(|q| {
            let (c1, d5b) = (srcs6[0], srcs6[1]);
            q.run_sparse_6b(fcn, c1, d5b, read, self.d6b.cells(), boxes_out, par)
        });
        if !sparse_6b {
            self.d6b.run(&srcs6, b6, false, boxes_out, par);
        }
        if self.fwd.config.has_heading() {
            let (front, back) = boxes_out[BOX_CHANNELS * n..].split_at_mut(n);
            for &k in &self.cand {
                let k = k as usize;
                let mut pair = [front[k], back[k]];
                softmax2_in_place(&mut pair);
                (front[k], back[k]) = (pair[0], pair[1]);
            }
        }
        self.fwd.times[LayerId::Deconv5b.index()] = (t1 - t0).as_secs_f64();
        self.fwd.times[LayerId::Deconv6b.index()] = t1.elapsed().as_secs_f64();
        Ok(SparseStats {
            candidates: self.cand.len(),
            deconv5b_cells: self.d5b.len(),
        })
    }
}

/// Either context behind one call, for callers whose config picks the box head (infer's `[infer] box_head`,
/// `velofcn eval`, `fcn-bench`).
pub enum BoxHeadContext {
    /// Every cell of the box map ([`InferenceContext::forward_into`]).
    Dense(Box<crate::InferenceContext>),
    /// The candidates only, with the detector's objectness threshold ([`SparseInferenceContext::forward_into`]).
    Sparse {
        /// The context.
        ctx: Box<SparseInferenceContext>,
        /// `DetectConfig::objectness_threshold`.
        threshold: f32,
    },
}

impl BoxHeadContext {
    /// A context for `[1, 2, h, w]` inputs: sparse with `threshold` when given, dense otherwise.
    pub fn new(
        config: &FcnConfig,
        h: usize,
        w: usize,
        sparse_threshold: Option<f32>,
    ) -> Result<Self> {
        Ok(match sparse_threshold {
            None => Self::Dense(Box::new(crate::InferenceContext::new(config, 1, h, w)?)),
            Some(threshold) => Self::Sparse {
                ctx: Box::new(SparseInferenceContext::new(config, h, w)?),
                threshold,
            },
        })
    }

    /// Number of values of `(objectness, boxes)`.
    pub fn output_lens(&self) -> (usize, usize) {
        match self {
            Self::Dense(c) => c.output_lens(),
            Self::Sparse { ctx, .. } => ctx.output_lens(),
        }
    }

    /// The int8 trunk with `cal` (`None`: f32): [`SparseInferenceContext::set_int8`],
    /// [`crate::InferenceContext::set_int8`].
    pub fn set_int8(&mut self, cal: Option<Int8Calibration>) -> Result<()> {
        match self {
            Self::Sparse { ctx, .. } => ctx.set_int8(cal),
            Self::Dense(ctx) => ctx.set_int8(cal),
        }
    }

    /// Per-layer wall times of the last forward, seconds.
    pub fn layer_times(&self) -> [f64; 8] {
        match self {
            Self::Dense(c) => c.layer_times(),
            Self::Sparse { ctx, .. } => ctx.layer_times(),
        }
    }

    /// One forward into caller buffers; `valid` (the point map's mask plane) is read by the sparse head only.
    /// Returns what the sparse head computed (`None` for the dense context).
    #[allow(clippy::too_many_arguments)]
    pub fn forward_into(
        &mut self,
        fcn: &Fcn,
        input: &[f32],
        valid: &[f32],
        objectness_out: &mut [f32],
        boxes_out: &mut [f32],
        par: Par,
    ) -> Result<Option<SparseStats>> {
        match self {
            Self::Dense(c) => {
                c.forward_into(fcn, input, objectness_out, boxes_out, par)?;
                Ok(None)
            }
            Self::Sparse { ctx, threshold } => ctx
                .forward_into(
                    fcn,
                    input,
                    valid,
                    *threshold,
                    objectness_out,
                    boxes_out,
                    par,
                )
                .map(Some),
        }
    }
}

#[cfg(test)]
mod tests;
