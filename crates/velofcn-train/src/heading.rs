//! **Not in the paper.** Training the front/rear head alone on top of a trained network: widening a model of 24
//! box channels to 26, and keeping only the head's gradients (`TrainConfig::heading_only`).
//!
//! deconv6b's weight is ONNX's ConvTranspose layout `[cin, cout, kh, kw]` and its bias `[cout]`; the head is
//! output channels 24 and 25 ([`velofcn_fcn::HEADING_CHANNELS`] after [`velofcn_fcn::BOX_CHANNELS`]).

use velofcn_fcn::{BOX_CHANNELS, Fcn, FcnConfig, Gradients, LayerId};

use crate::error::{Result, TrainError};

/// `base` with `target`'s front/rear head: `base` itself when it already has `target`'s config; for a base of 24
/// box channels and a `target` equal to it but for deconv6b's 26 channels, every parameter of `base` is kept and
/// the head's two channels take [`Fcn::init`]'s values for `seed`.
pub fn with_heading(base: &Fcn, target: &FcnConfig, seed: u64) -> Result<Fcn> {
    if base.config() == target {
        return Ok(base.clone());
    }
    let mut widened = base.config().clone();
    widened.deconv6b.out_channels = target.deconv6b.out_channels;
    if &widened != target || base.config().has_heading() || !target.has_heading() {
        return Err(TrainError::Config {
            field: "model",
            reason:
                "the base model differs from the run's network by more than the front/rear head"
                    .into(),
        });
    }
    let mut fcn = Fcn::init(target.clone(), seed)?;
    let d6b = LayerId::Deconv6b.index();
    for (i, (dst, src)) in fcn.layers_mut().iter_mut().zip(base.layers()).enumerate() {
        if i != d6b {
            dst.weight.copy_from_slice(&src.weight);
            dst.bias.copy_from_slice(&src.bias);
            continue;
        }
        let spec = target.deconv6b;
        let (cout_new, taps) = (spec.out_channels, spec.kernel[0] * spec.kernel[1]);
        let cin = target.in_channels(LayerId::Deconv6b);
        for ci in 0..cin {
            let to = ci * cout_new * taps;
            let from = ci * BOX_CHANNELS * taps;
            dst.weight[to..to + BOX_CHANNELS * taps]
                .copy_from_slice(&src.weight[from..from + BOX_CHANNELS * taps]);
        }
        dst.bias[..BOX_CHANNELS].copy_from_slice(&src.bias);
        dst.bias[BOX_CHANNELS..].fill(0.0);
    }
    Ok(fcn)
}

/// Zeroes every gradient but those of deconv6b's front/rear channels (weights and biases), so that the update
/// leaves the rest of the network as it is (with Adam, a parameter whose gradient stays 0 does not move).
pub fn keep_heading_gradients(grads: &mut Gradients) {
    let d6b = LayerId::Deconv6b.index();
    let spec = grads.config().deconv6b;
    let (cout, taps) = (spec.out_channels, spec.kernel[0] * spec.kernel[1]);
    for (i, l) in grads.layers_mut().iter_mut().enumerate() {
        if i != d6b {
            l.weight.fill(0.0);
            l.bias.fill(0.0);
            continue;
        }
        for chunk in l.weight.chunks_exact_mut(cout * taps) {
            chunk[..BOX_CHANNELS * taps].fill(0.0);
        }
        l.bias[..BOX_CHANNELS.min(cout)].fill(0.0);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn paper() -> FcnConfig {
        let mut c = FcnConfig::default();
        c.deconv6b.out_channels = BOX_CHANNELS;
        c
    }

    #[test]
    fn widening_keeps_every_parameter_and_the_24_box_channels() {
        let base = Fcn::init(paper(), 5).unwrap();
        let wide = with_heading(&base, &FcnConfig::default(), 9).unwrap();
        assert!(wide.config().has_heading());
        let d6b = LayerId::Deconv6b.index();
        for (i, (a, b)) in wide.layers().iter().zip(base.layers()).enumerate() {
            if i != d6b {
                assert_eq!((&a.weight, &a.bias), (&b.weight, &b.bias));
            }
        }
        let (w, b) = (&wide.layers()[d6b], &base.layers()[d6b]);
        let taps = 32;
        for ci in 0..96 {
            for co in 0..BOX_CHANNELS {
                for t in 0..taps {
                    assert_eq!(
                        w.weight[(ci * 26 + co) * taps + t],
                        b.weight[(ci * 24 + co) * taps + t]
                    );
                }
            }
        }
        assert_eq!(&w.bias[..24], &b.bias[..]);
        assert_eq!(&w.bias[24..], &[0.0, 0.0]);
        assert!(w.weight[24 * taps..26 * taps].iter().any(|&v| v != 0.0));
        // A base that differs by more than the head is refused; one equal to the target is itself.
        let mut other = paper();
        other.conv1.out_channels = 40;
        assert!(with_heading(&Fcn::init(other, 1).unwrap(), &FcnConfig::default(), 1).is_err());
        assert_eq!(
            with_heading(&wide, &FcnConfig::default(), 1)
                .unwrap()
                .layers(),
            wide.layers()
        );
    }

    #[test]
    fn only_the_heads_gradients_are_kept() {
        let config = FcnConfig::default();
        let mut g = Gradients::zeros(&config);
        for l in g.layers_mut() {
            l.weight.fill(1.0);
            l.bias.fill(1.0);
        }
        keep_heading_gradients(&mut g);
        let d6b = LayerId::Deconv6b.index();
        let taps = 32;
        for (i, l) in g.layers_mut().iter().enumerate() {
            let kept: f32 = l.weight.iter().chain(&l.bias).sum();
            let want = if i == d6b {
                (96 * 2 * taps + 2) as f32
            } else {
                0.0
            };
            assert_eq!(kept, want, "layer {i}");
        }
        let l = &g.layers_mut()[d6b];
        assert_eq!(l.weight[24 * taps], 1.0);
        assert_eq!(l.weight[23 * taps], 0.0);
        assert_eq!(&l.bias[22..], &[0.0, 0.0, 1.0, 1.0]);
    }
}
