use super::*;
use crate::reference::{self, each_tap, noise};
use proptest::prelude::*;

/// A conv (`deconv == false`) or transposed conv shape with the output size the network's configs give.
fn shape(
    deconv: bool,
    cin: usize,
    cout: usize,
    k: [usize; 2],
    s: [usize; 2],
    p: [usize; 2],
    hw: [usize; 2],
) -> LayerShape {
    reference::layer_shape(deconv, [cin, cout], k, s, p, hw).expect("a valid geometry")
}

/// The layer run on `x` against the exact integer definition: each output element is `act(bias + scale *
/// sum Wq xq)` over the taps that reach it (`reference::each_tap`), with the quantized input computed here
/// and the layer's own quantized weights of the output's phase. Equal bit for bit, at 1 and 2 workers.
fn check_exact(s: &LayerShape, deconv: bool, seed: u64) -> Result<(), TestCaseError> {
    let mut q = QLayer::new(s, deconv);
    let w = noise(s.weight_len(), seed + 1);
    let b = noise(s.cout(), seed + 2);
    let in_scale: Vec<f32> = (0..s.cin).map(|c| 0.01 * (1 + c % 3) as f32).collect();
    q.pack(&w, &b, &in_scale);
    let plane = s.hi * s.wi;
    // Two sources with their own scales, as concat(conv2, deconv4).
    let split = s.cin / 2;
    let x: Vec<f32> = noise(s.cin * plane, seed + 3)
        .iter()
        .map(|v| v.abs() * 3.0)
        .collect();
    let xq: Vec<i32> = x
        .iter()
        .enumerate()
        .map(|(i, &v)| {
            let inv = if i / plane < split { 40.0 } else { 35.0 };
            (v * inv + 0.5).clamp(0.0, 127.0) as u8 as i32
        })
        .collect();
    q.quantize_source(&x[..split * plane], 0, 40.0);
    q.quantize_source(&x[split * plane..], split, 35.0);
    let po = s.ho * s.wo;
    let grids: Vec<[usize; 4]> = q
        .passes
        .iter()
        .map(|p| [p.oy0, p.oys, p.ox0, p.oxs])
        .collect();
    let pass_of = |o: usize| {
        let (oy, ox) = (o / s.wo, o % s.wo);
        grids
            .iter()
            .position(|g| g[0] == oy % g[1] && g[2] == ox % g[3])
    };
    let mut acc = vec![0i64; s.cout() * po];
    for co in 0..s.cout() {
        for ci in 0..s.cin {
            each_tap(s, deconv, |t, i, o| {
                let pi = pass_of(o).expect("every output pixel has a pass");
                let wq = q
                    .weight(pi, co, ci, t)
                    .expect("a connecting tap is in its pass");
                acc[co * po + o] += wq as i64 * xq[ci * plane + i] as i64;
            });
        }
    }
    let (scales, cop) = (q.scale.clone(), q.cop);
    for relu in [false, true] {
        for par in [Par::Seq, Par::rayon(2)] {
            let mut y = vec![f32::NAN; s.cout() * po];
            q.forward(relu, &mut y, par);
            for (i, &g) in y.iter().enumerate() {
                let co = i / po;
                let sc = scales[pass_of(i % po).expect("a pass") * cop + co];
                let want = crate::simd::act(acc[i] as i32 as f32 * sc + b[co], relu);
                prop_assert_eq!(
                    g.to_bits(),
                    want.to_bits(),
                    "{:?} at {}: {} vs {}",
                    s,
                    i,
                    g,
                    want
                );
            }
        }
    }
    Ok(())
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(60))]

    /// Strided convs of any small geometry, odd channel counts included (padded to 4 and 16).
    #[test]
    fn conv_equals_the_integer_definition(
        cin in 1usize..11, cout in 1usize..21, kh in 1usize..4, kw in 1usize..6, sh in 1usize..3,
        sw in 1usize..4, ph in 0usize..2, pw in 0usize..3, hi in 4usize..9, wi in 6usize..15, seed in 0u64..1000,
    ) {
        check_exact(&shape(false, cin, cout, [kh, kw], [sh, sw], [ph, pw], [hi, wi]), false, seed)?;
    }

    /// Transposed convs with the network's kernel-over-stride geometries and others.
    #[test]
    fn deconv_equals_the_integer_definition(
        cin in 1usize..11, cout in 1usize..21, geo in 0usize..4, hi in 2usize..7, wi in 2usize..9, seed in 0u64..1000,
    ) {
        let (k, s, p) = [([4, 4], [2, 2], [1, 1]), ([4, 8], [2, 4], [1, 2]), ([3, 3], [2, 2], [1, 1]), ([2, 3], [1, 2], [0, 1])][geo];
        check_exact(&shape(true, cin, cout, k, s, p, [hi, wi]), true, seed)?;
    }
}

/// On the network's deconv5a geometry the int8 layer stays within 2% of the largest output of the f32 one.
#[test]
fn deconv5a_is_close_to_f32() {
    let s = shape(true, 192, 48, [4, 4], [2, 2], [1, 1], [16, 64]);
    let x: Vec<f32> = noise(s.cin * s.hi * s.wi, 5)
        .iter()
        .map(|v| v.max(0.0) * 2.0)
        .collect();
    let w: Vec<f32> = noise(s.weight_len(), 6).iter().map(|v| v * 0.05).collect();
    let b = noise(s.cout(), 7);
    let want = reference::deconv(&s, &x, &w, &b);
    let max = x.iter().fold(0.0f32, |a, &v| a.max(v));
    let mut q = QLayer::new(&s, true);
    q.pack(&w, &b, &vec![max / 127.0; s.cin]);
    q.quantize_source(&x, 0, 127.0 / max);
    let mut y = vec![f32::NAN; want.len()];
    q.forward(false, &mut y, Par::Seq);
    let top = want.iter().fold(0.0f32, |a, v| a.max(v.abs()));
    let err = y
        .iter()
        .zip(&want)
        .fold(0.0f32, |a, (g, r)| a.max((g - r).abs()));
    assert!(
        err <= 0.02 * top,
        "max error {err} against max output {top}"
    );
}

/// Quantization rounds to nearest, clamps to 0..=127 and takes NaN and negatives to 0, on the four-channel path
/// (channels 0..4) and the one-channel path (channel 4, and every channel of a source at an odd offset).
#[test]
fn quantize_rounds_clamps_and_zeroes_nan() {
    let s = shape(false, 6, 3, [1, 1], [1, 1], [0, 0], [1, 9]);
    let vals = [
        0.0,
        0.49,
        0.51,
        1.0,
        126.6,
        200.0,
        -3.0,
        f32::NAN,
        f32::INFINITY,
    ];
    let want = [0u8, 0, 1, 1, 127, 127, 0, 0, 127];
    let x: Vec<f32> = (0..5).flat_map(|_| vals).collect();
    let mut q = QLayer::new(&s, false);
    q.quantize_source(&x, 0, 1.0);
    q.quantize_source(&vals, 5, 1.0);
    for (ix, &w) in want.iter().enumerate() {
        for c in 0..6 {
            assert_eq!(q.xq[ix * q.cp + c], w, "pixel {ix} channel {c}");
        }
    }
}

/// At chosen cells, sorted by phase as the sparse head sorts them, the layer gives the dense int8 values bit
/// for bit and leaves every other cell alone, at 1 and 2 workers; a layer without its own image reads another's.
#[test]
fn forward_cells_equals_the_dense_layer_at_those_cells() {
    let s = shape(true, 20, 19, [4, 4], [2, 2], [1, 1], [6, 9]);
    let w = noise(s.weight_len(), 11);
    let b = noise(s.cout(), 12);
    let x: Vec<f32> = noise(s.cin * s.hi * s.wi, 13)
        .iter()
        .map(|v| v.abs())
        .collect();
    let mut q = QLayer::new(&s, true);
    q.pack(&w, &b, &vec![0.01; s.cin]);
    q.quantize_source(&x, 0, 100.0);
    let plane = s.ho * s.wo;
    let mut dense = vec![0.0; s.cout() * plane];
    q.forward(true, &mut dense, Par::Seq);
    let [sh, sw] = s.spec.stride;
    let mut cells: Vec<Vec<u32>> = vec![Vec::new(); sh * sw];
    let chosen: Vec<usize> = (0..plane).filter(|k| (k * 7919) % 5 < 2).collect();
    for &k in &chosen {
        let (oy, ox) = (k / s.wo, k % s.wo);
        cells[(oy % sh) * sw + ox % sw].push(k as u32);
    }
    let mut other = QLayer::new(&s, true).without_image();
    other.pack(&w, &b, &vec![0.01; s.cin]);
    for par in [Par::Seq, Par::rayon(2)] {
        let mut got = vec![f32::NAN; dense.len()];
        other.forward_cells(q.image(), &cells, true, &mut got, par);
        for (i, (g, d)) in got.iter().zip(&dense).enumerate() {
            if chosen.contains(&(i % plane)) {
                assert_eq!(g.to_bits(), d.to_bits(), "cell {i}");
            } else {
                assert!(g.is_nan(), "cell {i} was written");
            }
        }
    }
}
