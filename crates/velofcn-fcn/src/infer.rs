//! Inference: a context with every buffer preallocated for one input size.

use crate::config::{FcnConfig, LayerId, OBJ_CHANNELS};
use crate::error::Result;
use crate::layers::softmax_channels;
use crate::model::Fcn;
use crate::net::Forward;
use faer::Par;

/// The two output maps of a forward pass, borrowed from the context.
#[derive(Clone, Copy, Debug)]
pub struct FcnOutput<'a> {
    /// `[batch, 2, h, w]` softmax probabilities over deconv6a; channel 1 = vehicle, channel 0 = background.
    pub objectness: &'a [f32],
    /// `[batch, 24, h, w]` deconv6b box map (encoded corners of Eq. (4)), no activation.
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
        let fwd = Forward::new(config, batch, h, w)?;
        let probs = vec![0.0; fwd.acts[LayerId::Deconv6a.index()].len()];
        Ok(Self { fwd, probs })
    }

    /// `(batch, h, w)` this context was built for.
    pub fn dims(&self) -> (usize, usize, usize) {
        (self.fwd.batch, self.fwd.h, self.fwd.w)
    }

    /// Wall time of each layer (in [`crate::LAYERS`] order) during the last forward, seconds; the softmax is
    /// not included.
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
        let logits = &self.fwd.acts[LayerId::Deconv6a.index()];
        let per = logits.len() / self.fwd.batch;
        for (l, p) in logits
            .chunks_exact(per)
            .zip(self.probs.chunks_exact_mut(per))
        {
            softmax_channels(l, OBJ_CHANNELS, p);
        }
        Ok(FcnOutput {
            objectness: &self.probs,
            boxes: &self.fwd.acts[LayerId::Deconv6b.index()],
        })
    }
}
