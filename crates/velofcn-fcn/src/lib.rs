//! # velofcn-fcn
//!
//! The fully convolutional network of Li, Zhang, Xia (2016), Fig. 2, as a small engine on faer matrix
//! products: conv1 (stride 2 rows x 4 cols), conv2, conv3 (stride 2), deconv4, `concat(conv2, deconv4)` ->
//! deconv5a / deconv5b, `concat(conv1, deconv5a)` -> deconv6a (2-channel softmax objectness),
//! `concat(conv1, deconv5b)` -> deconv6b (24-channel box map, Eq. (4), optionally followed by a 2-channel
//! softmax front/rear head, [`HEADING_CHANNELS`]). Tensors are NCHW f32; output maps are
//! the input's size.
//!
//! - Convolutions: space-to-depth into phase planes, then per block of output rows an im2col made of contiguous
//!   row copies and one GEMM ([`conv`]). Transposed convolutions: sub-pixel decomposition into stride-1 phase
//!   convolutions, one GEMM per kernel tap on strided views of a zero-bordered copy of the input, no im2col and
//!   no col2im; for very few output channels one GEMM for all taps and a gather ([`subpixel`]).
//! - [`InferenceContext`] preallocates everything; after its first forward a forward allocates nothing.
//!   [`InferenceContext::forward_into`] writes the objectness and the box map straight into caller buffers
//!   (e.g. a shared-memory loan), with deconv6b computed in place.
//! - deconv5a and deconv5b, which read the same input, run as one plan with their output channels concatenated
//!   when their kernel, stride and padding agree (the default).
//! - [`TrainContext`] keeps activations and back-propagates given dL/d(logits) and dL/d(boxes); [`Sgd`] and
//!   [`Adam`] update the model from [`Gradients`]. The backward kernels use a plain im2col / col2im
//!   ([`im2col`], [`layers`]).
//! - Weights are safetensors in ONNX layouts, the config as JSON in the metadata ([`Fcn::load`]).
//!
//! ```
//! use velofcn_fcn::{Fcn, FcnConfig, InferenceContext};
//! let fcn = Fcn::init(FcnConfig::default(), 42).unwrap();
//! let mut ctx = InferenceContext::new(fcn.config(), 1, 64, 512).unwrap();
//! let input = vec![0.0f32; 2 * 64 * 512];
//! let out = ctx.forward(&fcn, &input, faer::Par::Seq).unwrap();
//! assert_eq!(out.objectness.len(), 2 * 64 * 512);
//! // 24 box channels and the 2 front/rear channels of the default network.
//! assert_eq!(out.boxes.len(), 26 * 64 * 512);
//! ```
#![warn(missing_docs)]
#![warn(clippy::undocumented_unsafe_blocks)]

mod backprop;
pub mod config;
pub mod conv;
pub mod error;
mod gemm;
pub mod im2col;
mod infer;
mod infer_sparse;
mod io;
pub mod layers;
mod model;
mod net;
mod qconv;
mod quant;
#[cfg(test)]
mod reference;
mod simd;
mod sparse;
pub mod subpixel;
mod update;

pub use backprop::{TrainContext, TrainOutput};
pub use config::{
    BOX_CHANNELS, ConvSpec, FcnConfig, HEADING_CHANNELS, IN_CHANNELS, LAYERS, LayerId, LayerShape,
    OBJ_CHANNELS,
};
pub use error::{Error, Result};
pub use faer::Par;

/// The matrix products' parallelism for `threads` threads: sequential for 0 or 1, otherwise a rayon pool of that
/// many.
pub fn par_for(threads: usize) -> Par {
    if threads > 1 {
        Par::rayon(threads)
    } else {
        Par::Seq
    }
}
pub use infer::{FcnOutput, InferenceContext};
pub use infer_sparse::{BoxHeadContext, SparseInferenceContext, SparseStats};
pub use io::CONFIG_KEY;
pub use model::{Fcn, Gradients, LayerParams};
pub use qconv::Int8Calibration;
pub use update::{Adam, Sgd};
