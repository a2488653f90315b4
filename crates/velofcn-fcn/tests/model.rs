//! Whole-model tests: backward against finite differences of a loss, training reduces the loss, bad input.

mod common;

use velofcn_fcn::{Adam, Error, Fcn, Gradients, InferenceContext, LAYERS, Par, Sgd, TrainContext};

const H: usize = 8;
const W: usize = 16;

/// Softmax cross-entropy on the objectness (labels: a fixed pattern) + 0.5 * L2 to a box target;
/// returns (loss, dL/dlogits, dL/dboxes).
fn loss(obj: &[f32], logits: &[f32], boxes: &[f32], batch: usize) -> (f64, Vec<f32>, Vec<f32>) {
    let p = H * W;
    let mut l = 0.0f64;
    let mut gl = vec![0.0; logits.len()];
    for n in 0..batch {
        for i in 0..p {
            let label = usize::from((i * 7 + n) % 5 == 0);
            let base = n * 2 * p;
            let q = obj[base + label * p + i] as f64;
            l -= q.ln();
            for c in 0..2 {
                let y = if c == label { 1.0 } else { 0.0 };
                gl[base + c * p + i] = obj[base + c * p + i] - y;
            }
        }
    }
    let target = common::noise(boxes.len(), 99, -1.0, 1.0);
    let mut gb = vec![0.0; boxes.len()];
    for ((g, &b), &t) in gb.iter_mut().zip(boxes).zip(&target) {
        l += 0.5 * ((b - t) as f64).powi(2);
        *g = b - t;
    }
    (l, gl, gb)
}

fn param(f: &mut Fcn, li: usize, k: usize) -> &mut f32 {
    let l = &mut f.layers_mut()[li];
    let nw = l.weight.len();
    if k < nw {
        &mut l.weight[k]
    } else {
        &mut l.bias[k - nw]
    }
}

fn eval(fcn: &Fcn, ctx: &mut TrainContext, input: &[f32], batch: usize) -> f64 {
    let out = ctx.forward(fcn, input, Par::Seq).unwrap();
    loss(out.objectness, out.obj_logits, out.boxes, batch).0
}

#[test]
fn whole_model_backward_matches_finite_differences() {
    whole_model_fd(common::tiny());
}

#[test]
fn whole_model_with_paired_deconv5_matches_finite_differences() {
    // deconv5a and deconv5b with one geometry run as one plan (concatenated output channels).
    let mut c = common::tiny();
    c.deconv5b = velofcn_fcn::ConvSpec {
        out_channels: 3,
        ..c.deconv5a
    };
    whole_model_fd(c);
}

fn whole_model_fd(config: velofcn_fcn::FcnConfig) {
    let batch = 2;
    let fcn = Fcn::init(config, 11).unwrap();
    // Non-zero biases so that ReLU kinks are away from the probe points.
    let mut fcn = fcn;
    for (i, l) in fcn.layers_mut().iter_mut().enumerate() {
        let b = common::noise(l.bias.len(), i as u64, -0.3, 0.3);
        l.bias.copy_from_slice(&b);
    }
    let input = common::noise(batch * 2 * H * W, 5, -1.0, 1.0);
    let mut ctx = TrainContext::new(fcn.config(), batch, H, W).unwrap();
    let out = ctx.forward(&fcn, &input, Par::Seq).unwrap();
    let (_, gl, gb) = loss(out.objectness, out.obj_logits, out.boxes, batch);
    let mut grads = Gradients::zeros(fcn.config());
    ctx.backward(&fcn, &gl, &gb, &mut grads, Par::Seq).unwrap();
    let eps = 1e-2f32;
    let mut checked = 0;
    for (li, id) in LAYERS.iter().enumerate() {
        let nw = fcn.layers()[li].weight.len();
        let nb = fcn.layers()[li].bias.len();
        for k in (0..nw + nb).step_by((nw + nb).div_ceil(6)) {
            let mut f = fcn.clone();
            let orig = *param(&mut f, li, k);
            *param(&mut f, li, k) = orig + eps;
            let up = eval(&f, &mut ctx, &input, batch);
            *param(&mut f, li, k) = orig - eps;
            let down = eval(&f, &mut ctx, &input, batch);
            let fd = (up - down) / (2.0 * eps as f64);
            let g = &grads.layers()[li];
            let an = if k < nw { g.weight[k] } else { g.bias[k - nw] } as f64;
            assert!(
                (fd - an).abs() <= 2e-2 * (1.0 + fd.abs().max(an.abs())),
                "{} param {k}: fd {fd} vs {an}",
                id.name()
            );
            checked += 1;
        }
    }
    assert!(checked > 40);
}

#[test]
fn training_steps_reduce_the_loss() {
    let batch = 2;
    let input = common::noise(batch * 2 * H * W, 8, -2.0, 2.0);
    for use_adam in [false, true] {
        let mut fcn = Fcn::init(common::tiny(), 4).unwrap();
        let mut ctx = TrainContext::new(fcn.config(), batch, H, W).unwrap();
        let mut grads = Gradients::zeros(fcn.config());
        let mut sgd = Sgd::new(2e-3, 0.9);
        let mut adam = Adam::new(3e-3);
        let first = eval(&fcn, &mut ctx, &input, batch);
        for _ in 0..60 {
            let out = ctx.forward(&fcn, &input, Par::Seq).unwrap();
            let (_, gl, gb) = loss(out.objectness, out.obj_logits, out.boxes, batch);
            ctx.backward(&fcn, &gl, &gb, &mut grads, Par::Seq).unwrap();
            if use_adam {
                adam.step(&mut fcn, &grads).unwrap()
            } else {
                sgd.step(&mut fcn, &grads).unwrap()
            }
        }
        let last = eval(&fcn, &mut ctx, &input, batch);
        assert!(last < 0.7 * first, "adam={use_adam}: {first} -> {last}");
    }
}

#[test]
fn batch_items_are_independent() {
    // Image 1 of a batch of 2 equals the same image run alone.
    let fcn = Fcn::init(common::tiny(), 2).unwrap();
    let input = common::noise(2 * 2 * H * W, 1, -3.0, 3.0);
    let mut two = InferenceContext::new(fcn.config(), 2, H, W).unwrap();
    let mut one = InferenceContext::new(fcn.config(), 1, H, W).unwrap();
    let o2 = two.forward(&fcn, &input, Par::Seq).unwrap();
    let (obj2, box2) = (o2.objectness.to_vec(), o2.boxes.to_vec());
    let o1 = one.forward(&fcn, &input[2 * H * W..], Par::Seq).unwrap();
    assert_eq!(o1.objectness, &obj2[2 * H * W..]);
    assert_eq!(o1.boxes, &box2[24 * H * W..]);
}

#[test]
fn bad_input_is_an_error_and_nan_does_not_panic() {
    let fcn = Fcn::init(common::tiny(), 2).unwrap();
    let mut ctx = InferenceContext::new(fcn.config(), 1, H, W).unwrap();
    let short = vec![0.0; 2 * H * W - 1];
    assert!(matches!(
        ctx.forward(&fcn, &short, Par::Seq),
        Err(Error::Shape { what: "input", .. })
    ));
    let other = Fcn::init(velofcn_fcn::FcnConfig::default(), 2).unwrap();
    assert!(matches!(
        ctx.forward(&other, &short, Par::Seq),
        Err(Error::ConfigMismatch(_))
    ));
    assert!(InferenceContext::new(fcn.config(), 1, H, W + 1).is_err());
    assert!(InferenceContext::new(fcn.config(), 0, H, W).is_err());
    let mut input = common::noise(2 * H * W, 1, -3.0, 3.0);
    input[5] = f32::NAN;
    input[H * W + 9] = f32::INFINITY;
    let out = ctx.forward(&fcn, &input, Par::Seq).unwrap();
    // NaN propagates (documented): some outputs are NaN, and the call returned normally.
    assert!(out.objectness.iter().any(|p| p.is_nan()));
    let mut tctx = TrainContext::new(fcn.config(), 1, H, W).unwrap();
    let mut grads = Gradients::zeros(fcn.config());
    let g = vec![0.0; 2 * H * W];
    assert!(
        tctx.backward(&fcn, &g, &g, &mut grads, Par::Seq).is_err(),
        "backward before forward"
    );
    tctx.forward(&fcn, &input, Par::Seq).unwrap();
    assert!(matches!(
        tctx.backward(&fcn, &g, &g, &mut grads, Par::Seq),
        Err(Error::Shape {
            what: "grad_boxes",
            ..
        })
    ));
}

#[test]
fn a_context_sees_weight_updates() {
    // Contexts cache repacked weights; a mutation through layers_mut must invalidate them.
    let mut fcn = Fcn::init(common::tiny(), 2).unwrap();
    let input = common::noise(2 * H * W, 1, -3.0, 3.0);
    let mut ctx = InferenceContext::new(fcn.config(), 1, H, W).unwrap();
    let before = ctx.forward(&fcn, &input, Par::Seq).unwrap().boxes.to_vec();
    let clone = fcn.clone();
    fcn.layers_mut()[7]
        .weight
        .iter_mut()
        .for_each(|w| *w *= 2.0);
    let after = ctx.forward(&fcn, &input, Par::Seq).unwrap().boxes.to_vec();
    let mut fresh = InferenceContext::new(fcn.config(), 1, H, W).unwrap();
    assert_eq!(after, fresh.forward(&fcn, &input, Par::Seq).unwrap().boxes);
    assert_ne!(before, after);
    assert_eq!(before, ctx.forward(&clone, &input, Par::Seq).unwrap().boxes);
}

#[test]
fn forward_into_matches_forward_and_checks_lengths() {
    let fcn = Fcn::init(common::tiny(), 4).unwrap();
    let batch = 2;
    let input = common::noise(batch * 2 * H * W, 8, -3.0, 3.0);
    let mut ctx = InferenceContext::new(fcn.config(), batch, H, W).unwrap();
    let (n_obj, n_box) = ctx.output_lens();
    assert_eq!((n_obj, n_box), (batch * 2 * H * W, batch * 24 * H * W));
    let mut obj = vec![f32::NAN; n_obj];
    let mut boxes = vec![f32::NAN; n_box];
    ctx.forward_into(&fcn, &input, &mut obj, &mut boxes, Par::Seq)
        .unwrap();
    let want = ctx.forward(&fcn, &input, Par::rayon(2)).unwrap();
    assert_eq!(obj, want.objectness);
    assert_eq!(boxes, want.boxes);
    // Wrong lengths are errors naming the buffer, and leave the buffers alone.
    let mut short = vec![7.0; n_obj - 1];
    assert!(matches!(
        ctx.forward_into(&fcn, &input, &mut short, &mut boxes, Par::Seq),
        Err(Error::Shape {
            what: "objectness_out",
            ..
        })
    ));
    let mut long = vec![7.0; n_box + 1];
    assert!(matches!(
        ctx.forward_into(&fcn, &input, &mut obj, &mut long, Par::Seq),
        Err(Error::Shape {
            what: "boxes_out",
            ..
        })
    ));
    assert!(short.iter().chain(&long).all(|&v| v == 7.0));
    assert!(matches!(
        ctx.forward_into(&fcn, &input[1..], &mut obj, &mut boxes, Par::Seq),
        Err(Error::Shape { what: "input", .. })
    ));
}

#[test]
fn default_model_gives_the_same_output_at_1_and_2_threads() {
    // At 64 x 512 every layer splits its work over 2 rayon tasks (the small test shapes do not reach the
    // splits of the all-taps gather GEMM); the results agree up to float reassociation.
    let (h, w) = (64, 512);
    let fcn = Fcn::init(velofcn_fcn::FcnConfig::default(), 3).unwrap();
    let input = common::noise(2 * h * w, 2, -3.0, 40.0);
    let mut ctx = InferenceContext::new(fcn.config(), 1, h, w).unwrap();
    let one = ctx.forward(&fcn, &input, Par::Seq).unwrap();
    let (obj1, box1) = (one.objectness.to_vec(), one.boxes.to_vec());
    let two = ctx.forward(&fcn, &input, Par::rayon(2)).unwrap();
    let scale = box1.iter().fold(0.0f32, |m, v| m.max(v.abs()));
    for (a, b) in obj1.iter().zip(two.objectness) {
        assert!((a - b).abs() <= 1e-5, "{a} vs {b}");
    }
    for (a, b) in box1.iter().zip(two.boxes) {
        assert!((a - b).abs() <= 1e-5 * scale, "{a} vs {b}");
    }
}

#[test]
fn the_front_rear_head_is_the_softmax_of_its_two_logits() {
    // deconv6b with 26 channels: inference gives channels 24-25 as the softmax of the training context's logits,
    // forward_into equals forward, and channels 0-23 stay raw.
    let mut config = common::tiny();
    config.deconv6b.out_channels = 26;
    assert!(config.has_heading());
    let fcn = Fcn::init(config.clone(), 6).unwrap();
    let batch = 2;
    let hw = H * W;
    let input = common::noise(batch * 2 * hw, 9, -3.0, 3.0);
    let mut infer = InferenceContext::new(&config, batch, H, W).unwrap();
    let mut train = TrainContext::new(&config, batch, H, W).unwrap();
    let raw = train
        .forward(&fcn, &input, Par::Seq)
        .unwrap()
        .boxes
        .to_vec();
    let (n_obj, n_box) = infer.output_lens();
    assert_eq!(n_box, batch * 26 * hw);
    let (mut obj, mut boxes) = (vec![0.0; n_obj], vec![0.0; n_box]);
    infer
        .forward_into(&fcn, &input, &mut obj, &mut boxes, Par::Seq)
        .unwrap();
    assert_eq!(boxes, infer.forward(&fcn, &input, Par::Seq).unwrap().boxes);
    for b in 0..batch {
        let img = b * 26 * hw;
        assert_eq!(boxes[img..img + 24 * hw], raw[img..img + 24 * hw]);
        for k in 0..hw {
            let (a, c) = (raw[img + 24 * hw + k] as f64, raw[img + 25 * hw + k] as f64);
            let want = 1.0 / (1.0 + (a - c).exp());
            let (p0, p1) = (boxes[img + 24 * hw + k], boxes[img + 25 * hw + k]);
            assert!((p1 as f64 - want).abs() < 1e-5, "{p1} vs {want}");
            assert!((p0 + p1 - 1.0).abs() < 1e-5);
        }
    }
}
