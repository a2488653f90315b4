//! The model: a config plus the weights and biases of its eight layers, and gradients of the same shape.

use crate::config::{FcnConfig, LAYERS, LayerId};
use crate::error::{Error, Result};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};

/// Weights and bias of one layer. Weight layout is ONNX's: `[cout, cin, kh, kw]` for a conv,
/// `[cin, cout, kh, kw]` for a transposed conv (see [`crate::LayerShape::weight_shape`]).
#[derive(Clone, Debug, PartialEq)]
pub struct LayerParams {
    /// Row-major weights.
    pub weight: Vec<f32>,
    /// One bias per output channel.
    pub bias: Vec<f32>,
}

/// Weight and bias shapes of a layer, independent of the image size.
pub(crate) fn param_shapes(config: &FcnConfig, id: LayerId) -> ([usize; 4], usize) {
    let s = config.spec(id);
    let (cin, cout) = (config.in_channels(id), s.out_channels);
    let [kh, kw] = s.kernel;
    let w = if id.is_deconv() {
        [cin, cout, kh, kw]
    } else {
        [cout, cin, kh, kw]
    };
    (w, cout)
}

fn zeros(config: &FcnConfig) -> Vec<LayerParams> {
    LAYERS
        .iter()
        .map(|&id| {
            let (w, b) = param_shapes(config, id);
            LayerParams {
                weight: vec![0.0; w.iter().product()],
                bias: vec![0.0; b],
            }
        })
        .collect()
}

/// The read accessors [`Fcn`] and [`Gradients`] share: both are a config and one [`LayerParams`] per layer.
macro_rules! layer_access {
    ($config:literal, $layer:literal) => {
        #[doc = $config]
        pub fn config(&self) -> &FcnConfig {
            &self.config
        }

        #[doc = $layer]
        pub fn layer(&self, id: LayerId) -> &LayerParams {
            &self.layers[id.index()]
        }

        /// All layers in [`LAYERS`] order.
        pub fn layers(&self) -> &[LayerParams] {
            &self.layers
        }
    };
}

/// The network of Fig. 2: an [`FcnConfig`] and its parameters.
#[derive(Clone, Debug)]
pub struct Fcn {
    config: FcnConfig,
    layers: Vec<LayerParams>,
    /// Globally unique per construction and per mutable access (clones share it while both are untouched),
    /// so contexts can cache derived forms of the weights.
    stamp: u64,
}

impl PartialEq for Fcn {
    fn eq(&self, other: &Self) -> bool {
        self.config == other.config && self.layers == other.layers
    }
}

fn next_stamp() -> u64 {
    static NEXT: std::sync::atomic::AtomicU64 = std::sync::atomic::AtomicU64::new(1);
    NEXT.fetch_add(1, std::sync::atomic::Ordering::Relaxed)
}

impl Fcn {
    /// Random init for training from scratch, deterministic in `seed` (ChaCha8):
    /// weights ~ N(0, std^2) with He `std = sqrt(2 / fan_in)` for the layers followed by ReLU and
    /// Xavier/Glorot `std = sqrt(2 / (fan_in + fan_out))` for deconv6a/deconv6b; biases 0.
    /// `fan_in` is `cin*kh*kw` for a conv and `cin*kh*kw / (sh*sw)` for a transposed conv (the taps that reach
    /// one output pixel); `fan_out` is `cout*kh*kw / (sh*sw)` for a transposed conv.
    pub fn init(config: FcnConfig, seed: u64) -> Result<Self> {
        config.validate()?;
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let mut layers = zeros(&config);
        for (&id, l) in LAYERS.iter().zip(&mut layers) {
            let s = config.spec(id);
            let taps = (s.kernel[0] * s.kernel[1]) as f32;
            let cin = config.in_channels(id) as f32;
            let cout = s.out_channels as f32;
            let per = if id.is_deconv() {
                taps / (s.stride[0] * s.stride[1]) as f32
            } else {
                taps
            };
            let (fan_in, fan_out) = (cin * per, cout * per);
            let std = match id {
                LayerId::Deconv6a | LayerId::Deconv6b => (2.0 / (fan_in + fan_out)).sqrt(),
                _ => (2.0 / fan_in).sqrt(),
            };
            let normal = Normal::new(0.0f32, std)
                .map_err(|e| Error::Config(format!("{}: {e}", id.name())))?;
            for v in &mut l.weight {
                *v = normal.sample(&mut rng);
            }
        }
        Ok(Self {
            config,
            layers,
            stamp: next_stamp(),
        })
    }

    /// Builds a model from explicit parameters, checking every length against the config.
    pub fn from_params(config: FcnConfig, layers: Vec<LayerParams>) -> Result<Self> {
        config.validate()?;
        if layers.len() != LAYERS.len() {
            return Err(Error::ConfigMismatch("expected 8 layers of parameters"));
        }
        for (&id, l) in LAYERS.iter().zip(&layers) {
            let (w, b) = param_shapes(&config, id);
            let n: usize = w.iter().product();
            if l.weight.len() != n {
                return Err(Error::TensorShape {
                    name: format!("{}.weight", id.name()),
                    expected: w.to_vec(),
                    got: vec![l.weight.len()],
                    dtype: "F32".into(),
                });
            }
            if l.bias.len() != b {
                return Err(Error::TensorShape {
                    name: format!("{}.bias", id.name()),
                    expected: vec![b],
                    got: vec![l.bias.len()],
                    dtype: "F32".into(),
                });
            }
        }
        Ok(Self {
            config,
            layers,
            stamp: next_stamp(),
        })
    }

    /// Identifies the current parameter values: it changes on every [`Fcn::layers_mut`].
    pub(crate) fn stamp(&self) -> u64 {
        self.stamp
    }

    layer_access!("The config.", "Parameters of one layer.");

    /// Mutable parameters in [`LAYERS`] order (lengths must not be changed; optimizers use this).
    pub fn layers_mut(&mut self) -> &mut [LayerParams] {
        self.stamp = next_stamp();
        &mut self.layers
    }
}

/// dL/d(parameters), mirroring [`Fcn`]'s layers.
#[derive(Clone, Debug, PartialEq)]
pub struct Gradients {
    config: FcnConfig,
    layers: Vec<LayerParams>,
}

impl Gradients {
    /// Zero gradients for `config`.
    pub fn zeros(config: &FcnConfig) -> Self {
        Self {
            config: config.clone(),
            layers: zeros(config),
        }
    }

    /// Sets every gradient to 0.
    pub fn fill_zero(&mut self) {
        for l in &mut self.layers {
            l.weight.fill(0.0);
            l.bias.fill(0.0);
        }
    }

    layer_access!(
        "The config these gradients are shaped for.",
        "Gradients of one layer."
    );

    /// Mutable gradients in [`LAYERS`] order.
    pub fn layers_mut(&mut self) -> &mut [LayerParams] {
        &mut self.layers
    }

    /// Euclidean norm over all gradients.
    pub fn global_norm(&self) -> f32 {
        let ss: f64 = self
            .layers
            .iter()
            .flat_map(|l| l.weight.iter().chain(&l.bias))
            .map(|&v| (v as f64) * (v as f64))
            .sum();
        ss.sqrt() as f32
    }

    /// Multiplies every gradient by `s` (e.g. for clipping by [`Gradients::global_norm`]).
    pub fn scale(&mut self, s: f32) {
        for l in &mut self.layers {
            l.weight
                .iter_mut()
                .chain(l.bias.iter_mut())
                .for_each(|v| *v *= s);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn init_is_deterministic_and_scaled() {
        let a = Fcn::init(FcnConfig::default(), 7).unwrap();
        let b = Fcn::init(FcnConfig::default(), 7).unwrap();
        let c = Fcn::init(FcnConfig::default(), 8).unwrap();
        assert_eq!(a, b);
        assert_ne!(a, c);
        // conv3: He std = sqrt(2 / (96*9)) = 0.0481.
        let w = &a.layer(LayerId::Conv3).weight;
        let var = w.iter().map(|v| v * v).sum::<f32>() / w.len() as f32;
        assert!((var.sqrt() - 0.0481).abs() < 0.002, "std {}", var.sqrt());
        assert!(a.layer(LayerId::Conv3).bias.iter().all(|&b| b == 0.0));
    }

    #[test]
    fn from_params_names_the_bad_tensor() {
        let mut layers = Fcn::init(FcnConfig::default(), 1)
            .unwrap()
            .layers()
            .to_vec();
        layers[4].bias.pop();
        let err = Fcn::from_params(FcnConfig::default(), layers).unwrap_err();
        assert!(err.to_string().contains("deconv5a.bias"), "{err}");
    }
}
