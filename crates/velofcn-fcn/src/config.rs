//! Network configuration (paper Sec. 3.2, Fig. 2): widths, kernels, strides and paddings of the eight layers.

use crate::error::{Error, Result};
use serde::{Deserialize, Serialize};

/// Number of input channels: `d` (horizontal range, metres) and `z` (height, metres), paper Eq. (1).
pub const IN_CHANNELS: usize = 2;
/// Objectness channels of deconv6a (background, vehicle).
pub const OBJ_CHANNELS: usize = 2;
/// Box channels of deconv6b: 8 corners x 3 coordinates (paper Eq. (4)).
pub const BOX_CHANNELS: usize = 24;
/// Front/rear channels that deconv6b may add after the 24 box channels (not in the paper): logits, then (after
/// inference's softmax) probabilities, that the vehicle faces along the canonical heading of the cell's box
/// (`velofcn_geom::Box3::canonical_for_view`, channel 24) or the opposite way (channel 25).
pub const HEADING_CHANNELS: usize = 2;

/// One convolution or transposed convolution: `out_channels`, `kernel = [kh, kw]`, `stride = [sh, sw]`,
/// `padding = [ph, pw]` (rows first, like the input's elevation x azimuth layout).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ConvSpec {
    /// Output channels.
    pub out_channels: usize,
    /// Kernel `[rows, cols]`.
    pub kernel: [usize; 2],
    /// Stride `[rows, cols]`.
    pub stride: [usize; 2],
    /// Zero padding `[rows, cols]`, on both sides.
    pub padding: [usize; 2],
}

impl ConvSpec {
    const fn new(
        out_channels: usize,
        kernel: [usize; 2],
        stride: [usize; 2],
        padding: [usize; 2],
    ) -> Self {
        Self {
            out_channels,
            kernel,
            stride,
            padding,
        }
    }
}

/// The network of Fig. 2. ReLU follows conv1..conv3, deconv4, deconv5a and deconv5b; deconv6a is followed by a
/// softmax over its 2 channels, deconv6b has no activation.
///
/// Concatenations (channel order matters for the weights): deconv5a and deconv5b read `concat(conv2, deconv4)`,
/// deconv6a reads `concat(conv1, deconv5a)`, deconv6b reads `concat(conv1, deconv5b)`.
///
/// Input scaling: channel `c` of the input is multiplied by `input_scale[c]` as it enters conv1 (it is part of
/// the model, the caller feeds raw metres). The default maps `d` in 0..80 m to 0..1 and `z` in -3..3 m to
/// -0.75..0.75.
///
/// The default at 64 x 512 costs 0.80 GMAC (see [`FcnConfig::macs`]) with 0.88 M parameters.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FcnConfig {
    /// Per-channel scale applied to the input (`[d, z]`).
    pub input_scale: [f32; 2],
    /// Down-samples by (2 rows, 4 cols) in the paper.
    pub conv1: ConvSpec,
    /// Down-samples by 2.
    pub conv2: ConvSpec,
    /// Down-samples by 2.
    pub conv3: ConvSpec,
    /// Up-samples by 2 back to conv2's size.
    pub deconv4: ConvSpec,
    /// Objectness branch, up-samples to conv1's size.
    pub deconv5a: ConvSpec,
    /// Box branch, up-samples to conv1's size.
    pub deconv5b: ConvSpec,
    /// Objectness map, `out_channels` must be 2; output is the input's size.
    pub deconv6a: ConvSpec,
    /// Box map, `out_channels` 24 (the paper's) or 26 (24 + the [`HEADING_CHANNELS`] front/rear head); output
    /// is the input's size.
    pub deconv6b: ConvSpec,
}

impl Default for FcnConfig {
    fn default() -> Self {
        Self {
            input_scale: [0.0125, 0.25],
            conv1: ConvSpec::new(48, [4, 8], [2, 4], [1, 2]),
            conv2: ConvSpec::new(96, [3, 3], [2, 2], [1, 1]),
            conv3: ConvSpec::new(192, [3, 3], [2, 2], [1, 1]),
            deconv4: ConvSpec::new(96, [4, 4], [2, 2], [1, 1]),
            deconv5a: ConvSpec::new(48, [4, 4], [2, 2], [1, 1]),
            deconv5b: ConvSpec::new(48, [4, 4], [2, 2], [1, 1]),
            deconv6a: ConvSpec::new(OBJ_CHANNELS, [4, 8], [2, 4], [1, 2]),
            deconv6b: ConvSpec::new(BOX_CHANNELS + HEADING_CHANNELS, [4, 8], [2, 4], [1, 2]),
        }
    }
}

/// The eight layers, in forward order.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum LayerId {
    /// conv1
    Conv1,
    /// conv2
    Conv2,
    /// conv3
    Conv3,
    /// deconv4
    Deconv4,
    /// deconv5a
    Deconv5a,
    /// deconv5b
    Deconv5b,
    /// deconv6a
    Deconv6a,
    /// deconv6b
    Deconv6b,
}

/// All layers in forward order; parameter vectors are indexed the same way.
pub const LAYERS: [LayerId; 8] = [
    LayerId::Conv1,
    LayerId::Conv2,
    LayerId::Conv3,
    LayerId::Deconv4,
    LayerId::Deconv5a,
    LayerId::Deconv5b,
    LayerId::Deconv6a,
    LayerId::Deconv6b,
];

impl LayerId {
    /// Tensor name prefix (`conv1`, ..., `deconv6b`).
    pub fn name(self) -> &'static str {
        match self {
            Self::Conv1 => "conv1",
            Self::Conv2 => "conv2",
            Self::Conv3 => "conv3",
            Self::Deconv4 => "deconv4",
            Self::Deconv5a => "deconv5a",
            Self::Deconv5b => "deconv5b",
            Self::Deconv6a => "deconv6a",
            Self::Deconv6b => "deconv6b",
        }
    }
    /// True for the transposed convolutions.
    pub fn is_deconv(self) -> bool {
        !matches!(self, Self::Conv1 | Self::Conv2 | Self::Conv3)
    }
    /// Index into [`LAYERS`].
    pub fn index(self) -> usize {
        self as usize
    }
}

/// Static shape of one layer for a given input size: `(channels, rows, cols)` in and out.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct LayerShape {
    /// The layer's spec.
    pub spec: ConvSpec,
    /// Input channels (after concatenation).
    pub cin: usize,
    /// Input rows.
    pub hi: usize,
    /// Input cols.
    pub wi: usize,
    /// Output rows.
    pub ho: usize,
    /// Output cols.
    pub wo: usize,
}

impl LayerShape {
    /// Output channels.
    pub fn cout(&self) -> usize {
        self.spec.out_channels
    }
    /// Weight tensor shape: `[cout, cin, kh, kw]` for a conv, `[cin, cout, kh, kw]` for a deconv (the ONNX
    /// layouts of Conv and ConvTranspose).
    pub fn weight_shape(&self, deconv: bool) -> [usize; 4] {
        let [kh, kw] = self.spec.kernel;
        if deconv {
            [self.cin, self.cout(), kh, kw]
        } else {
            [self.cout(), self.cin, kh, kw]
        }
    }
    /// Number of weights.
    pub fn weight_len(&self) -> usize {
        self.cin * self.cout() * self.spec.kernel[0] * self.spec.kernel[1]
    }
    /// Multiply-accumulates for one image: per output pixel of a conv, per input pixel of a deconv, every
    /// kernel tap (taps on padding included, the usual count).
    pub fn macs(&self, deconv: bool) -> u64 {
        let taps = (self.cin * self.cout() * self.spec.kernel[0] * self.spec.kernel[1]) as u64;
        let pixels = if deconv {
            self.hi * self.wi
        } else {
            self.ho * self.wo
        } as u64;
        taps * pixels
    }
}

pub(crate) fn conv_out(n: usize, k: usize, s: usize, p: usize) -> Option<usize> {
    let padded = n + 2 * p;
    (s > 0 && k > 0 && padded >= k).then(|| (padded - k) / s + 1)
}

pub(crate) fn deconv_out(n: usize, k: usize, s: usize, p: usize) -> Option<usize> {
    if n == 0 || s == 0 || k == 0 {
        return None;
    }
    ((n - 1) * s + k).checked_sub(2 * p).filter(|&o| o > 0)
}

impl FcnConfig {
    /// Whether deconv6b carries the front/rear head ([`HEADING_CHANNELS`] after the 24 box channels).
    pub fn has_heading(&self) -> bool {
        self.deconv6b.out_channels == BOX_CHANNELS + HEADING_CHANNELS
    }

    /// The spec of one layer.
    pub fn spec(&self, id: LayerId) -> &ConvSpec {
        match id {
            LayerId::Conv1 => &self.conv1,
            LayerId::Conv2 => &self.conv2,
            LayerId::Conv3 => &self.conv3,
            LayerId::Deconv4 => &self.deconv4,
            LayerId::Deconv5a => &self.deconv5a,
            LayerId::Deconv5b => &self.deconv5b,
            LayerId::Deconv6a => &self.deconv6a,
            LayerId::Deconv6b => &self.deconv6b,
        }
    }

    /// Input channels of a layer (after concatenation); independent of the image size.
    pub fn in_channels(&self, id: LayerId) -> usize {
        match id {
            LayerId::Conv1 => IN_CHANNELS,
            LayerId::Conv2 => self.conv1.out_channels,
            LayerId::Conv3 => self.conv2.out_channels,
            LayerId::Deconv4 => self.conv3.out_channels,
            LayerId::Deconv5a | LayerId::Deconv5b => {
                self.conv2.out_channels + self.deconv4.out_channels
            }
            LayerId::Deconv6a => self.conv1.out_channels + self.deconv5a.out_channels,
            LayerId::Deconv6b => self.conv1.out_channels + self.deconv5b.out_channels,
        }
    }

    /// Checks the size-independent invariants (non-zero sizes, the fixed output widths, finite scales).
    pub fn validate(&self) -> Result<()> {
        for id in LAYERS {
            let s = self.spec(id);
            if s.out_channels == 0 || s.kernel.contains(&0) || s.stride.contains(&0) {
                return Err(Error::Config(format!(
                    "{}: channels, kernel and stride must be > 0",
                    id.name()
                )));
            }
        }
        if self.deconv6a.out_channels != OBJ_CHANNELS {
            return Err(Error::Config(format!(
                "deconv6a.out_channels must be {OBJ_CHANNELS}"
            )));
        }
        if ![BOX_CHANNELS, BOX_CHANNELS + HEADING_CHANNELS].contains(&self.deconv6b.out_channels) {
            return Err(Error::Config(format!(
                "deconv6b.out_channels must be {BOX_CHANNELS} or {} (with the front/rear head)",
                BOX_CHANNELS + HEADING_CHANNELS
            )));
        }
        if !self.input_scale.iter().all(|s| s.is_finite()) {
            return Err(Error::Config("input_scale must be finite".into()));
        }
        Ok(())
    }

    /// Shapes of all layers for an `h x w` input, in [`LAYERS`] order. Errors when a layer's output does not
    /// match what the next layer or the skip connection needs (deconv4 = conv2's size, deconv5 = conv1's size,
    /// deconv6 = the input's size).
    pub fn shapes(&self, h: usize, w: usize) -> Result<[LayerShape; 8]> {
        self.validate()?;
        let conv = |id: LayerId, hi: usize, wi: usize| -> Result<LayerShape> {
            let s = *self.spec(id);
            let ho = conv_out(hi, s.kernel[0], s.stride[0], s.padding[0]);
            let wo = conv_out(wi, s.kernel[1], s.stride[1], s.padding[1]);
            match (ho, wo) {
                (Some(ho), Some(wo)) => Ok(LayerShape {
                    spec: s,
                    cin: self.in_channels(id),
                    hi,
                    wi,
                    ho,
                    wo,
                }),
                _ => Err(Error::Config(format!(
                    "{}: input {hi}x{wi} is smaller than the kernel",
                    id.name()
                ))),
            }
        };
        let deconv = |id: LayerId,
                      hi: usize,
                      wi: usize,
                      want: (usize, usize)|
         -> Result<LayerShape> {
            let s = *self.spec(id);
            let ho = deconv_out(hi, s.kernel[0], s.stride[0], s.padding[0]);
            let wo = deconv_out(wi, s.kernel[1], s.stride[1], s.padding[1]);
            if (ho, wo) != (Some(want.0), Some(want.1)) {
                return Err(Error::Config(format!(
                    "{}: output {ho:?}x{wo:?} from {hi}x{wi} must be {}x{} to match its skip connection",
                    id.name(),
                    want.0,
                    want.1
                )));
            }
            Ok(LayerShape {
                spec: s,
                cin: self.in_channels(id),
                hi,
                wi,
                ho: want.0,
                wo: want.1,
            })
        };
        let c1 = conv(LayerId::Conv1, h, w)?;
        let c2 = conv(LayerId::Conv2, c1.ho, c1.wo)?;
        let c3 = conv(LayerId::Conv3, c2.ho, c2.wo)?;
        let d4 = deconv(LayerId::Deconv4, c3.ho, c3.wo, (c2.ho, c2.wo))?;
        let d5a = deconv(LayerId::Deconv5a, d4.ho, d4.wo, (c1.ho, c1.wo))?;
        let d5b = deconv(LayerId::Deconv5b, d4.ho, d4.wo, (c1.ho, c1.wo))?;
        let d6a = deconv(LayerId::Deconv6a, c1.ho, c1.wo, (h, w))?;
        let d6b = deconv(LayerId::Deconv6b, c1.ho, c1.wo, (h, w))?;
        Ok([c1, c2, c3, d4, d5a, d5b, d6a, d6b])
    }

    /// Multiply-accumulates of one forward pass on one `h x w` image (see [`LayerShape::macs`]).
    pub fn macs(&self, h: usize, w: usize) -> Result<u64> {
        let shapes = self.shapes(h, w)?;
        Ok(LAYERS
            .iter()
            .zip(&shapes)
            .map(|(id, s)| s.macs(id.is_deconv()))
            .sum())
    }

    /// Number of trainable parameters (weights and biases).
    pub fn num_params(&self) -> usize {
        LAYERS
            .iter()
            .map(|&id| {
                let s = self.spec(id);
                let taps = s.kernel[0] * s.kernel[1];
                self.in_channels(id) * s.out_channels * taps + s.out_channels
            })
            .sum()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn default_shapes_and_cost() {
        let c = FcnConfig::default();
        let s = c.shapes(64, 512).unwrap();
        assert_eq!((s[0].ho, s[0].wo), (32, 128));
        assert_eq!((s[2].ho, s[2].wo), (8, 32));
        assert_eq!((s[6].ho, s[6].wo), (64, 512));
        let macs = c.macs(64, 512).unwrap();
        // Hand count: 12.6M + 42.5M + 42.5M + 75.5M + 2 x 151M + 25.2M + 302M, and the front/rear head's 2 of
        // deconv6b's 26 channels: 25.2M MACs and 2 x (96 x 32 + 1) parameters.
        assert_eq!(macs, 802_160_640 + 25_165_824);
        assert_eq!(c.num_params(), 880_682 + 6_146);
        let mut paper = c.clone();
        paper.deconv6b.out_channels = BOX_CHANNELS;
        assert!(!paper.has_heading() && c.has_heading());
        assert_eq!(paper.macs(64, 512).unwrap(), 802_160_640);
    }

    #[test]
    fn rejects_bad_configs() {
        let mut c = FcnConfig::default();
        c.deconv6a.out_channels = 3;
        assert!(c.validate().is_err());
        let mut c = FcnConfig::default();
        c.deconv6b.out_channels = 25;
        assert!(c.validate().is_err());
        let c = FcnConfig::default();
        assert!(matches!(c.shapes(64, 510), Err(Error::Config(m)) if m.contains("deconv")));
        assert!(c.shapes(1, 2).is_err());
        let json = r#"{"input_scale":[1,1],"bogus":1}"#;
        assert!(serde_json::from_str::<FcnConfig>(json).is_err());
    }

    #[test]
    fn json_round_trip() {
        let c = FcnConfig::default();
        let back: FcnConfig = serde_json::from_str(&serde_json::to_string(&c).unwrap()).unwrap();
        assert_eq!(c, back);
    }
}
