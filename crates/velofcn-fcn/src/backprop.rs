//! Back-propagation for training: a forward that keeps every activation ([`TrainContext::forward`]), and the
//! backward pass from output gradients to parameter gradients ([`TrainContext::backward`]).

use crate::config::{FcnConfig, LAYERS, LayerId, OBJ_CHANNELS};
use crate::error::{Error, Result};
use crate::im2col::ConvGeom;
use crate::layers::{Source, conv_backward, deconv_backward, softmax_channels};
use crate::model::{Fcn, Gradients};
use crate::net::{Forward, has_relu, sources};
use faer::Par;

/// Outputs of a training forward, borrowed from the context.
#[derive(Clone, Copy, Debug)]
pub struct TrainOutput<'a> {
    /// `[batch, 2, h, w]` deconv6a logits (before the softmax).
    pub obj_logits: &'a [f32],
    /// `[batch, 2, h, w]` softmax of `obj_logits`; channel 1 = vehicle.
    pub objectness: &'a [f32],
    /// `[batch, C, h, w]` deconv6b output: 24 box channels, then with the front/rear head its 2 logits (no
    /// softmax here; the loss takes logits).
    pub boxes: &'a [f32],
}

/// Forward + backward buffers for one `(config, batch, h, w)`.
pub struct TrainContext {
    fwd: Forward,
    probs: Vec<f32>,
    input: Vec<f32>,
    /// dL/d(output of layer l), `[batch, cout, ho, wo]`.
    grads: Vec<Vec<f32>>,
    col: Vec<f32>,
    ran: bool,
}

impl TrainContext {
    /// Allocates everything for inputs of shape `[batch, 2, h, w]`.
    pub fn new(config: &FcnConfig, batch: usize, h: usize, w: usize) -> Result<Self> {
        let fwd = Forward::new(config, batch, h, w)?;
        let probs = vec![0.0; fwd.acts[LayerId::Deconv6a.index()].len()];
        let grads = fwd.acts.iter().map(|a| vec![0.0; a.len()]).collect();
        let col_len = LAYERS
            .iter()
            .zip(&fwd.shapes)
            .map(|(id, s)| {
                let g = if id.is_deconv() {
                    ConvGeom::deconv_adjoint(s)
                } else {
                    ConvGeom::conv(s)
                };
                g.col_rows() * g.col_cols()
            })
            .max()
            .unwrap_or(0);
        let input = vec![0.0; fwd.input_len()];
        Ok(Self {
            fwd,
            probs,
            input,
            grads,
            col: vec![0.0; col_len],
            ran: false,
        })
    }

    /// Forward pass like [`crate::InferenceContext::forward`], keeping activations for [`TrainContext::backward`].
    pub fn forward(&mut self, fcn: &Fcn, input: &[f32], par: Par) -> Result<TrainOutput<'_>> {
        self.fwd.run(fcn, input, par)?;
        self.input.copy_from_slice(input);
        self.ran = true;
        let logits = &self.fwd.acts[LayerId::Deconv6a.index()];
        let per = logits.len() / self.fwd.batch;
        for (l, p) in logits
            .chunks_exact(per)
            .zip(self.probs.chunks_exact_mut(per))
        {
            softmax_channels(l, OBJ_CHANNELS, p);
        }
        Ok(TrainOutput {
            obj_logits: logits,
            objectness: &self.probs,
            boxes: &self.fwd.acts[LayerId::Deconv6b.index()],
        })
    }

    /// Back-propagates dL/d(objectness logits) and dL/d(boxes) (both shaped like the outputs) through the
    /// activations of the last [`TrainContext::forward`], which must have run with the same `fcn`.
    /// Overwrites `grads` with dL/d(parameters), summed over the batch.
    pub fn backward(
        &mut self,
        fcn: &Fcn,
        grad_obj_logits: &[f32],
        grad_boxes: &[f32],
        grads: &mut Gradients,
        par: Par,
    ) -> Result<()> {
        if !self.ran {
            return Err(Error::ConfigMismatch("backward called before forward"));
        }
        if fcn.config() != &self.fwd.config || grads.config() != &self.fwd.config {
            return Err(Error::ConfigMismatch(
                "model or gradients config differs from the context's config",
            ));
        }
        for (what, g, id) in [
            ("grad_obj_logits", grad_obj_logits, LayerId::Deconv6a),
            ("grad_boxes", grad_boxes, LayerId::Deconv6b),
        ] {
            let want = self.grads[id.index()].len();
            if g.len() != want {
                return Err(Error::Shape {
                    what,
                    expected: want,
                    got: g.len(),
                });
            }
            self.grads[id.index()].copy_from_slice(g);
        }
        for g in &mut self.grads[..LayerId::Deconv6a.index()] {
            g.fill(0.0);
        }
        grads.fill_zero();
        let batch = self.fwd.batch;
        for (li, &id) in LAYERS.iter().enumerate().rev() {
            let s = self.fwd.shapes[li];
            let out_len = s.cout() * s.ho * s.wo;
            let (lower, rest) = self.grads.split_at_mut(li);
            let gout = &mut rest[0];
            if has_relu(id) {
                for (g, &a) in gout.iter_mut().zip(&self.fwd.acts[li]) {
                    if a <= 0.0 {
                        *g = 0.0;
                    }
                }
            }
            let w = &fcn.layer(id).weight;
            let gl = &mut grads.layers_mut()[li];
            for n in 0..batch {
                let dy = &gout[n * out_len..(n + 1) * out_len];
                if id.is_deconv() {
                    let ga = ConvGeom::deconv_adjoint(&s);
                    let acts = &self.fwd.acts;
                    let range = |src: LayerId| {
                        let ss = self.fwd.shapes[src.index()];
                        let len = ss.cout() * ss.ho * ss.wo;
                        (n * len..(n + 1) * len, ss.cout())
                    };
                    let mut one;
                    let mut two;
                    let list: &mut [Source<'_>] = match *sources(id) {
                        [a] => {
                            let (ra, _) = range(a);
                            let dx = Some(&mut lower[a.index()][ra.clone()]);
                            one = [Source {
                                x: &acts[a.index()][ra],
                                c0: 0,
                                dx,
                            }];
                            &mut one
                        }
                        [a, b] => {
                            // Sources are listed in increasing layer order, so `b` is above `a`.
                            let ((ra, ca), (rb, _)) = (range(a), range(b));
                            let (lo, hi) = lower.split_at_mut(b.index());
                            let dxa = Some(&mut lo[a.index()][ra.clone()]);
                            let dxb = Some(&mut hi[0][rb.clone()]);
                            two = [
                                Source {
                                    x: &acts[a.index()][ra],
                                    c0: 0,
                                    dx: dxa,
                                },
                                Source {
                                    x: &acts[b.index()][rb],
                                    c0: ca,
                                    dx: dxb,
                                },
                            ];
                            &mut two
                        }
                        _ => &mut [],
                    };
                    deconv_backward(
                        &ga,
                        w,
                        dy,
                        list,
                        &mut self.col,
                        &mut gl.weight,
                        &mut gl.bias,
                        par,
                    );
                } else {
                    let g = ConvGeom::conv(&s);
                    let in_len = s.cin * s.hi * s.wi;
                    let (x, scale, dx): (&[f32], &[f32], Option<&mut [f32]>) = if li == 0 {
                        (
                            &self.input[n * in_len..(n + 1) * in_len],
                            &self.fwd.config.input_scale,
                            None,
                        )
                    } else {
                        let dx = &mut lower[li - 1][n * in_len..(n + 1) * in_len];
                        (
                            &self.fwd.acts[li - 1][n * in_len..(n + 1) * in_len],
                            &[],
                            Some(dx),
                        )
                    };
                    conv_backward(
                        &g,
                        x,
                        scale,
                        w,
                        dy,
                        &mut self.col,
                        &mut gl.weight,
                        &mut gl.bias,
                        dx,
                        par,
                    );
                }
            }
        }
        Ok(())
    }
}
