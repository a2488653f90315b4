//! The forward pass of the whole network over preallocated buffers, shared by inference and training.

use crate::config::{FcnConfig, LAYERS, LayerId, LayerShape};
use crate::conv::ConvPlan;
use crate::error::{Error, Result};
use crate::model::Fcn;
use crate::qconv::Int8Calibration;
use crate::quant::Int8Trunk;
use crate::subpixel::DeconvPlan;
use faer::Par;

/// The layers whose outputs are concatenated (in this order) into a transposed conv's input.
pub(crate) fn sources(id: LayerId) -> &'static [LayerId] {
    match id {
        LayerId::Conv1 | LayerId::Conv2 | LayerId::Conv3 => &[],
        LayerId::Deconv4 => &[LayerId::Conv3],
        LayerId::Deconv5a | LayerId::Deconv5b => &[LayerId::Conv2, LayerId::Deconv4],
        LayerId::Deconv6a => &[LayerId::Conv1, LayerId::Deconv5a],
        LayerId::Deconv6b => &[LayerId::Conv1, LayerId::Deconv5b],
    }
}

/// Whether a ReLU follows the layer.
pub(crate) fn has_relu(id: LayerId) -> bool {
    !matches!(id, LayerId::Deconv6a | LayerId::Deconv6b)
}

/// Buffers and plans for one `(config, batch, h, w)`; `acts[l]` holds layer `l`'s output for the whole batch
/// (`[batch, cout, ho, wo]`, after ReLU where there is one; deconv6a holds logits, or with `obj_diff` their
/// difference `[batch, 1, ho, wo]`).
pub(crate) struct Forward {
    pub config: FcnConfig,
    pub batch: usize,
    pub h: usize,
    pub w: usize,
    pub shapes: [LayerShape; 8],
    pub acts: Vec<Vec<f32>>,
    /// Wall time of each layer in the last run, seconds.
    pub times: [f64; 8],
    plans: Vec<Option<DeconvPlan>>,
    convs: Vec<Option<ConvPlan>>,
    /// Per layer: the zero-bordered input of a transposed conv, the phase planes of a conv.
    xp: Vec<Vec<f32>>,
    col: Vec<f32>,
    tmp: Vec<f32>,
    /// Tap-major deconv weights per layer, valid for the model with stamp `packed_for`.
    wt: Vec<Vec<f32>>,
    packed_for: u64,
    /// deconv5a and deconv5b (same input, same geometry) run as one plan with their output channels
    /// concatenated, stored at deconv5a; `pair_bias` is their concatenated bias.
    pair: bool,
    pair_bias: Vec<f32>,
    /// Inference only: deconv6a computes the one value its 2-way softmax depends on, the vehicle logit minus
    /// the background's, from the weights `w[:, 1] - w[:, 0]` and bias `b1 - b0` (`diff_w`, `diff_b`); half
    /// the work of both logits. The softmax is then [`crate::layers::softmax2_from_diff`].
    obj_diff: bool,
    diff_w: Vec<f32>,
    diff_b: [f32; 1],
    /// Inference only: the trunk's int8 layers ([`Int8Trunk`]), when set.
    int8: Option<Int8Trunk>,
}

/// Whether deconv5a and deconv5b can run as one transposed conv: same kernel, stride and padding.
fn pairable(config: &FcnConfig) -> bool {
    let (a, b) = (config.deconv5a, config.deconv5b);
    (a.kernel, a.stride, a.padding) == (b.kernel, b.stride, b.padding)
}

/// Output channels layer `id` computes: its config's, except deconv6a with `obj_diff` (one logit difference).
fn run_channels(id: LayerId, s: &LayerShape, obj_diff: bool) -> usize {
    if obj_diff && id == LayerId::Deconv6a {
        1
    } else {
        s.cout()
    }
}

/// `s` with `out_channels` output channels (deconv5a+5b as one plan, deconv6a's logit difference).
fn with_channels(s: &LayerShape, out_channels: usize) -> LayerShape {
    let spec = crate::ConvSpec {
        out_channels,
        ..s.spec
    };
    LayerShape { spec, ..*s }
}

/// deconv6a's weights `w` (`[cin, 2, kh, kw]`) and bias `b` as one channel, vehicle minus background: the
/// weights into `dw` (`[cin, 1, kh, kw]`), the bias returned.
fn logit_difference(w: &[f32], b: &[f32], cin: usize, dw: &mut [f32]) -> f32 {
    let kk = dw.len() / cin;
    for (d, w) in dw.chunks_exact_mut(kk).zip(w.chunks_exact(2 * kk)) {
        let (w0, w1) = w.split_at(kk);
        d.iter_mut()
            .zip(w0.iter().zip(w1))
            .for_each(|(d, (a, b))| *d = b - a);
    }
    b[1] - b[0]
}

/// The largest `len(plan)` over the layers that have a plan (0 when none has): the size of a scratch buffer
/// the layers share.
fn max_len<P>(plans: &[Option<P>], len: impl Fn(&P) -> usize) -> usize {
    plans.iter().flatten().map(len).max().unwrap_or(0)
}

impl Forward {
    /// Every layer as trained: deconv6a's `acts` hold both logits (what the backward pass needs).
    pub fn new(config: &FcnConfig, batch: usize, h: usize, w: usize) -> Result<Self> {
        Self::build(config, batch, h, w, true, false)
    }

    /// For inference: deconv6a's `acts` hold the difference of its 2 logits, `[batch, 1, ho, wo]`
    /// (see `obj_diff`). With `box_head == false` the run leaves out deconv5b and deconv6b (their `acts` are
    /// allocated but not written; the sparse head computes them where they are read) and deconv5a runs alone.
    pub fn for_inference(
        config: &FcnConfig,
        batch: usize,
        h: usize,
        w: usize,
        box_head: bool,
    ) -> Result<Self> {
        Self::build(config, batch, h, w, box_head, true)
    }

    fn build(
        config: &FcnConfig,
        batch: usize,
        h: usize,
        w: usize,
        box_head: bool,
        obj_diff: bool,
    ) -> Result<Self> {
        if batch == 0 {
            return Err(Error::Config("batch must be >= 1".into()));
        }
        let shapes = config.shapes(h, w)?;
        let acts = LAYERS
            .iter()
            .zip(&shapes)
            .map(|(&id, s)| vec![0.0; batch * run_channels(id, s, obj_diff) * s.ho * s.wo])
            .collect();
        let pair = box_head && pairable(config);
        let plans: Vec<Option<DeconvPlan>> = LAYERS
            .iter()
            .zip(&shapes)
            .map(|(&id, s)| match id {
                LayerId::Deconv5a if pair => Some(DeconvPlan::new(&with_channels(
                    s,
                    s.cout() + config.deconv5b.out_channels,
                ))),
                LayerId::Deconv5b if pair => None,
                LayerId::Deconv5b | LayerId::Deconv6b if !box_head => None,
                LayerId::Deconv6a if obj_diff => Some(DeconvPlan::new(&with_channels(s, 1))),
                _ => id.is_deconv().then(|| DeconvPlan::new(s)),
            })
            .collect();
        let convs: Vec<Option<ConvPlan>> = LAYERS
            .iter()
            .zip(&shapes)
            .map(|(id, s)| (!id.is_deconv()).then(|| ConvPlan::new(s)))
            .collect();
        let xp = plans
            .iter()
            .zip(&convs)
            .map(|(p, c)| {
                let n = p.as_ref().map_or(0, DeconvPlan::padded_len);
                vec![0.0; n + c.as_ref().map_or(0, ConvPlan::phase_len)]
            })
            .collect();
        // One scratch slot per thread of the rayon pool that `Par::rayon` would use.
        let workers = rayon::current_num_threads();
        let tmp = vec![0.0; max_len(&plans, |p| p.tmp_len(workers))];
        let wt = plans
            .iter()
            .map(|p| vec![0.0; p.as_ref().map_or(0, DeconvPlan::packed_len)])
            .collect();
        let col_len = max_len(&convs, |c| c.col_len(workers));
        Ok(Self {
            config: config.clone(),
            batch,
            h,
            w,
            shapes,
            acts,
            times: [0.0; 8],
            plans,
            convs,
            xp,
            col: vec![0.0; col_len],
            tmp,
            wt,
            packed_for: 0,
            pair,
            pair_bias: vec![0.0; config.deconv5a.out_channels + config.deconv5b.out_channels],
            obj_diff,
            diff_w: match obj_diff {
                true => {
                    vec![0.0; with_channels(&shapes[LayerId::Deconv6a.index()], 1).weight_len()]
                }
                false => Vec::new(),
            },
            diff_b: [0.0],
            int8: None,
        })
    }

    /// Runs conv2, conv3, deconv4, deconv5a (and deconv5b, when this forward computes it) in int8 with `cal`
    /// from now on (`None`: f32 again).
    ///
    /// Errors: a batch other than 1, or a maximum that is not finite and positive.
    pub fn set_int8(&mut self, cal: Option<Int8Calibration>) -> Result<()> {
        let Some(cal) = cal else {
            self.int8 = None;
            return Ok(());
        };
        if self.batch != 1 {
            return Err(Error::Config("the int8 trunk runs at batch 1 only".into()));
        }
        if let Some(m) = cal.act_max.iter().find(|m| !(m.is_finite() && **m > 0.0)) {
            return Err(Error::Config(format!(
                "int8 calibration maxima must be finite and positive, got {m}"
            )));
        }
        let dense_box_head = self.pair || self.plans[LayerId::Deconv5b.index()].is_some();
        self.int8 = Some(Int8Trunk::new(&self.shapes, cal, dense_box_head));
        Ok(())
    }

    /// The activations and the int8 trunk (when set), borrowed together.
    pub fn acts_and_int8(&mut self) -> (&mut [Vec<f32>], Option<&mut Int8Trunk>) {
        (&mut self.acts, self.int8.as_mut())
    }

    /// The int8 calibration in use, if any.
    pub fn int8(&self) -> Option<Int8Calibration> {
        self.int8.as_ref().map(Int8Trunk::calibration)
    }

    /// The largest output of conv1, conv2, conv3, deconv4 and deconv5b in the last run (what an
    /// [`Int8Calibration`] holds); deconv5b's only when this forward computes it (the dense box head).
    pub fn trunk_max(&self) -> [f32; 5] {
        crate::quant::CALIBRATED
            .map(|id| self.acts[id.index()].iter().fold(0.0f32, |a, &v| a.max(v)))
    }

    /// Number of input values, `batch * 2 * h * w`.
    pub fn input_len(&self) -> usize {
        self.batch * crate::config::IN_CHANNELS * self.h * self.w
    }

    /// Runs all eight layers on `input` (`[batch, 2, h, w]`).
    pub fn run(&mut self, fcn: &Fcn, input: &[f32], par: Par) -> Result<()> {
        self.run_into(fcn, input, None, par)
    }

    /// [`Forward::run`], with deconv6b written into `boxes` (its `acts` entry is left untouched) when given;
    /// `boxes` must have the length of deconv6b's output (checked by the caller).
    pub fn run_into(
        &mut self,
        fcn: &Fcn,
        input: &[f32],
        mut boxes: Option<&mut [f32]>,
        par: Par,
    ) -> Result<()> {
        if fcn.config() != &self.config {
            return Err(Error::ConfigMismatch(
                "model config differs from the context's config",
            ));
        }
        if input.len() != self.input_len() {
            return Err(Error::Shape {
                what: "input",
                expected: self.input_len(),
                got: input.len(),
            });
        }
        let scale = self.config.input_scale;
        for (li, &id) in LAYERS.iter().enumerate() {
            let t0 = std::time::Instant::now();
            let s = self.shapes[li];
            let diff = self.obj_diff && id == LayerId::Deconv6a;
            let out_len = run_channels(id, &s, self.obj_diff) * s.ho * s.wo;
            let p = fcn.layer(id);
            let (before, rest) = self.acts.split_at_mut(li);
            let (cur, above) = rest.split_at_mut(1);
            let out: &mut [f32] = match boxes.as_deref_mut() {
                Some(b) if id == LayerId::Deconv6b => b,
                _ => &mut cur[0],
            };
            if let Some(q) = self.int8.as_mut()
                && q.run(id, fcn, before, out, par)
            {
                self.times[li] = t0.elapsed().as_secs_f64();
                continue;
            }
            match (&self.plans[li], &self.convs[li]) {
                (None, None) => {
                    // deconv5b computed with deconv5a, or the box head left to the sparse head.
                    self.times[li] = 0.0;
                    continue;
                }
                (None, Some(conv)) => {
                    let z = &mut self.xp[li];
                    let in_len = s.cin * s.hi * s.wi;
                    for n in 0..self.batch {
                        let x = if li == 0 {
                            &input[n * in_len..(n + 1) * in_len]
                        } else {
                            &before[li - 1][n * in_len..(n + 1) * in_len]
                        };
                        let sc: &[f32] = if li == 0 { &scale } else { &[] };
                        let y = &mut out[n * out_len..(n + 1) * out_len];
                        conv.space_to_depth(x, sc, z);
                        conv.forward(z, &p.weight, &p.bias, true, &mut self.col, y, par);
                    }
                }
                (Some(plan), _) => {
                    let xp = &mut self.xp[li];
                    let wt = &mut self.wt[li];
                    let pair = self.pair && id == LayerId::Deconv5a;
                    if self.packed_for != fcn.stamp() {
                        if pair {
                            let pb = fcn.layer(LayerId::Deconv5b);
                            plan.pack_weights_pair(&p.weight, &pb.weight, wt);
                            let (ba, bb) = self.pair_bias.split_at_mut(p.bias.len());
                            ba.copy_from_slice(&p.bias);
                            bb.copy_from_slice(&pb.bias);
                        } else if diff {
                            let db = logit_difference(&p.weight, &p.bias, s.cin, &mut self.diff_w);
                            self.diff_b = [db];
                            plan.pack_weights(&self.diff_w, wt);
                        } else {
                            plan.pack_weights(&p.weight, wt);
                        }
                    }
                    for n in 0..self.batch {
                        let mut c0 = 0;
                        for src in sources(id) {
                            let ss = self.shapes[src.index()];
                            let len = ss.cout() * ss.ho * ss.wo;
                            plan.pad_in(&before[src.index()][n * len..(n + 1) * len], c0, xp);
                            c0 += ss.cout();
                        }
                        let y = &mut out[n * out_len..(n + 1) * out_len];
                        if pair {
                            // above[0] is deconv5b's output, filled by the same GEMMs.
                            let sb = self.shapes[LayerId::Deconv5b.index()];
                            let len = sb.cout() * sb.ho * sb.wo;
                            let yb = &mut above[0][n * len..(n + 1) * len];
                            let (b, t) = (&self.pair_bias, &mut self.tmp);
                            plan.forward_pair(xp, wt, b, true, t, y, yb, par);
                        } else {
                            let b = if diff { &self.diff_b[..] } else { &p.bias };
                            plan.forward(xp, wt, b, has_relu(id), &mut self.tmp, y, par);
                        }
                    }
                }
            }
            self.times[li] = t0.elapsed().as_secs_f64();
        }
        self.packed_for = fcn.stamp();
        if let Some(q) = self.int8.as_mut() {
            q.packed(fcn);
        }
        Ok(())
    }
}
