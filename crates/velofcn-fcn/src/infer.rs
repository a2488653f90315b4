//! Inference: a context with every buffer preallocated for one input size.

use crate::config::{BOX_CHANNELS, FcnConfig, HEADING_CHANNELS, LayerId, OBJ_CHANNELS};
use crate::error::{Result, check_lens};
use crate::layers::{softmax2_from_diff, softmax2_in_place};
use crate::model::Fcn;
use crate::net::Forward;
use faer::Par;

/// The two output maps of a forward pass, borrowed from the context.
#[derive(Clone, Copy, Debug)]
pub struct FcnOutput<'a> {
    /// `[batch, 2, h, w]` softmax probabilities over deconv6a; channel 1 = vehicle, channel 0 = background.
    pub objectness: &'a [f32],
    /// `[batch, C, h, w]` deconv6b box map: the encoded corners of Eq. (4) in channels 0-23, no activation; with
    /// the front/rear head (C = 26, [`FcnConfig::has_heading`]) channels 24 and 25 are softmax probabilities that
    /// the vehicle faces along the cell's canonical box heading, or the opposite way.
    pub boxes: &'a [f32],
}

/// Preallocated buffers for forward passes of one `(config, batch, h, w)`. After the first
/// [`InferenceContext::forward`] a forward makes no heap allocation.
pub struct InferenceContext {
    fwd: Forward,
    probs: Vec<f32>,
}

impl InferenceContext {
    /// Allocates everything for inputs of shape `[batch, 2, h, w]`. Errors when the config does not fit `h x w`
    /// (see [`FcnConfig::shapes`]) or `batch == 0`.
    pub fn new(config: &FcnConfig, batch: usize, h: usize, w: usize) -> Result<Self> {
        let fwd = Forward::for_inference(config, batch, h, w, true)?;
        let probs = vec![0.0; OBJ_CHANNELS * fwd.acts[LayerId::Deconv6a.index()].len()];
        Ok(Self { fwd, probs })
    }

    /// Runs the trunk (conv2, conv3, deconv4, deconv5a and deconv5b) in int8 with `cal` from now on, or in
    /// f32 with `None` ([`crate::Int8Calibration`]; conv1, deconv6a and deconv6b stay f32). Errors at a batch
    /// other than 1, or when a maximum is not finite and positive.
    pub fn set_int8(&mut self, cal: Option<crate::Int8Calibration>) -> Result<()> {
        self.fwd.set_int8(cal)
    }

    /// The int8 calibration of `fcn` on `inputs` (each `[1, 2, h, w]`; a batch-1 context): the largest
    /// output of conv1, conv2, conv3, deconv4 and deconv5b over the f32 forwards of them all. The context's own
    /// setting is kept.
    ///
    /// Errors: no input, a context of batch other than 1, an input of the wrong length, or a model of another
    /// config.
    pub fn calibrate_int8(
        &mut self,
        fcn: &Fcn,
        inputs: &[&[f32]],
        par: Par,
    ) -> Result<crate::Int8Calibration> {
        if inputs.is_empty() || self.fwd.batch != 1 {
            return Err(crate::Error::Config(
                "int8 calibration needs at least one map and a context of batch 1".into(),
            ));
        }
        let kept = self.fwd.int8();
        self.fwd.set_int8(None)?;
        let mut act_max = [0.0f32; 5];
        let mut res = Ok(());
        for x in inputs {
            res = self.fwd.run(fcn, x, par);
            if res.is_err() {
                break;
            }
            for (m, v) in act_max.iter_mut().zip(self.fwd.trunk_max()) {
                *m = m.max(v);
            }
        }
        self.fwd.set_int8(kept)?;
        res.map(|()| crate::Int8Calibration { act_max })
    }

    /// `(batch, h, w)` this context was built for.
    pub fn dims(&self) -> (usize, usize, usize) {
        (self.fwd.batch, self.fwd.h, self.fwd.w)
    }

    /// Wall time of each layer (in [`crate::LAYERS`] order) during the last forward, seconds; the softmax is
    /// not included. When deconv5a and deconv5b share kernel, stride and padding they run as one plan (one GEMM
    /// per tap with their output channels concatenated): deconv5a's time then covers both and deconv5b's is 0.
    pub fn layer_times(&self) -> [f64; 8] {
        self.fwd.times
    }

    /// Runs the network on `input`, NCHW f32 `[batch, 2, h, w]` with channel 0 = `d` and channel 1 = `z`
    /// (metres; the config's `input_scale` is applied inside). GEMMs run with parallelism `par`.
    ///
    /// Errors: the input length is not `batch*2*h*w`, or `fcn` has another config than the context.
    /// NaN or inf in the input is not checked: it propagates through the layers (ReLU keeps NaN) and the
    /// outputs whose receptive field contains it are NaN; there is no panic and no UB.
    pub fn forward(&mut self, fcn: &Fcn, input: &[f32], par: Par) -> Result<FcnOutput<'_>> {
        self.fwd.run(fcn, input, par)?;
        softmax_batch(
            &self.fwd.acts[LayerId::Deconv6a.index()],
            self.fwd.batch,
            &mut self.probs,
        );
        let batch = self.fwd.batch;
        if self.fwd.config.has_heading() {
            softmax_heading(&mut self.fwd.acts[LayerId::Deconv6b.index()], batch);
        }
        Ok(FcnOutput {
            objectness: &self.probs,
            boxes: &self.fwd.acts[LayerId::Deconv6b.index()],
        })
    }

    /// Number of values of each output: `(objectness, boxes)` = `(batch*2*h*w, batch*C*h*w)`, with C = 24, or
    /// 26 with the front/rear head.
    pub fn output_lens(&self) -> (usize, usize) {
        let (n, h, w) = self.dims();
        let c = self.fwd.config.deconv6b.out_channels;
        (n * OBJ_CHANNELS * h * w, n * c * h * w)
    }

    /// [`InferenceContext::forward`] into caller-provided NCHW buffers (e.g. a shared-memory loan): the softmax
    /// objectness `[batch, 2, h, w]` goes to `objectness_out` and deconv6b's box map `[batch, C, h, w]` (as
    /// [`FcnOutput::boxes`]) is computed straight into `boxes_out`, with no intermediate copy. Makes no heap allocation after the
    /// context's first forward.
    ///
    /// Errors: as [`InferenceContext::forward`], and [`crate::Error::Shape`] when an output's length is not
    /// [`InferenceContext::output_lens`] (nothing is written then).
    pub fn forward_into(
        &mut self,
        fcn: &Fcn,
        input: &[f32],
        objectness_out: &mut [f32],
        boxes_out: &mut [f32],
        par: Par,
    ) -> Result<()> {
        let (obj, boxes) = self.output_lens();
        check_lens(&[
            ("objectness_out", obj, objectness_out.len()),
            ("boxes_out", boxes, boxes_out.len()),
        ])?;
        self.fwd.run_into(fcn, input, Some(&mut *boxes_out), par)?;
        softmax_batch(
            &self.fwd.acts[LayerId::Deconv6a.index()],
            self.fwd.batch,
            objectness_out,
        );
        if self.fwd.config.has_heading() {
            softmax_heading(boxes_out, self.fwd.batch);
        }
        Ok(())
    }
}

/// Softmax, in place, over the 2 front/rear channels (24 and 25) of each image of a `[batch, 26, h, w]` box map.
fn softmax_heading(boxes: &mut [f32], batch: usize) {
    let per = boxes.len() / batch;
    let hw = per / (BOX_CHANNELS + HEADING_CHANNELS);
    for image in boxes.chunks_exact_mut(per) {
        softmax2_in_place(&mut image[BOX_CHANNELS * hw..]);
    }
}

/// The objectness softmax `[batch, 2, h, w]` of each image of deconv6a's logit differences `[batch, 1, h, w]`.
fn softmax_batch(diff: &[f32], batch: usize, probs: &mut [f32]) {
    let per = diff.len() / batch;
    for (d, p) in diff
        .chunks_exact(per)
        .zip(probs.chunks_exact_mut(OBJ_CHANNELS * per))
    {
        softmax2_from_diff(d, p);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::layers::softmax_channels;
    use crate::reference::noise;

    /// The objectness of inference (deconv6a as one logit difference) against the softmax of both logits, as
    /// the training forward computes them; and a change of deconv6a's weights reaches a built context.
    #[test]
    fn objectness_from_the_logit_difference_equals_the_softmax_of_both_logits() {
        let (h, w) = (32, 128);
        let mut fcn = Fcn::init(FcnConfig::default(), 3).unwrap();
        let input: Vec<f32> = noise(2 * h * w, 5).iter().map(|v| 40.0 * v).collect();
        let mut ctx = InferenceContext::new(fcn.config(), 1, h, w).unwrap();
        for round in 0..2 {
            let mut train = Forward::new(fcn.config(), 1, h, w).unwrap();
            train.run(&fcn, &input, Par::Seq).unwrap();
            let logits = &train.acts[LayerId::Deconv6a.index()];
            assert_eq!(logits.len(), 2 * h * w);
            let mut want = vec![0.0; 2 * h * w];
            softmax_channels(logits, OBJ_CHANNELS, &mut want);
            let got = ctx.forward(&fcn, &input, Par::Seq).unwrap().objectness;
            let err = got
                .iter()
                .zip(&want)
                .map(|(a, b)| (a - b).abs())
                .fold(0.0, f32::max);
            // The difference sums the same products in another order: f32 rounding of the logits (|d| up to a
            // few tens here), which moves a probability by at most a quarter of it.
            assert!(err < 1e-5, "round {round}: max |error| {err}");
            // Both classes occur, so the comparison covers either sign of the difference.
            assert!(
                want[h * w..].iter().any(|&p| p > 0.5) && want[h * w..].iter().any(|&p| p < 0.5)
            );
            let d6a = &mut fcn.layers_mut()[LayerId::Deconv6a.index()];
            d6a.weight.iter_mut().step_by(3).for_each(|v| *v *= -2.0);
            d6a.bias[1] += 0.25;
        }
    }
}
