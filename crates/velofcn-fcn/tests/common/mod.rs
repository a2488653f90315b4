//! Shared helpers for the integration tests.
#![allow(dead_code)]

use velofcn_fcn::{ConvSpec, FcnConfig};

/// A small config (narrow layers, odd kernels) for fast whole-model tests on an 8 x 16 input.
pub fn tiny() -> FcnConfig {
    let c = |out_channels, kernel, stride, padding| ConvSpec {
        out_channels,
        kernel,
        stride,
        padding,
    };
    FcnConfig {
        input_scale: [0.5, 2.0],
        conv1: c(3, [3, 5], [2, 4], [1, 2]),
        conv2: c(4, [3, 3], [2, 2], [1, 1]),
        conv3: c(5, [1, 1], [2, 2], [0, 0]),
        deconv4: c(3, [2, 2], [2, 2], [0, 0]),
        deconv5a: c(2, [4, 4], [2, 2], [1, 1]),
        deconv5b: c(3, [4, 2], [2, 2], [1, 0]),
        deconv6a: c(2, [4, 8], [2, 4], [1, 2]),
        deconv6b: c(24, [2, 4], [2, 4], [0, 0]),
    }
}

/// Deterministic pseudo-random values in [lo, hi).
pub fn noise(n: usize, seed: u64, lo: f32, hi: f32) -> Vec<f32> {
    let mut s = seed.wrapping_add(0x9E3779B97F4A7C15);
    (0..n)
        .map(|_| {
            s ^= s << 13;
            s ^= s >> 7;
            s ^= s << 17;
            lo + (hi - lo) * ((s >> 40) as f32 / (1u64 << 24) as f32)
        })
        .collect()
}
