//! Times faer f32 matmul on the GEMM shapes of the default network's layers.
use faer::linalg::matmul::matmul;
use faer::{Accum, MatMut, MatRef, Par};
use std::time::Instant;

fn bench(name: &str, m: usize, k: usize, n: usize, par: Par, taps: usize) {
    bench_kk(name, m, k, n, par, taps, 1);
}

/// `kk > 1`: the lhs is a strided tap view of a `[k, m, kk]` weight, like ConvTranspose's layout.
fn bench_kk(name: &str, m: usize, k: usize, n: usize, par: Par, taps: usize, kk: usize) {
    let a = vec![0.5f32; m * k * kk];
    let b = vec![0.25f32; k * (n + 300)];
    let mut c = vec![0.0f32; m * n];
    let mut times = Vec::new();
    for _ in 0..30 {
        let t = Instant::now();
        for tap in 0..taps {
            let lhs = if kk == 1 {
                MatRef::from_row_major_slice(&a, m, k)
            } else {
                MatRef::from_column_major_slice_with_stride(&a, m * kk, k, m * kk)
                    .subrows(0, m * kk - kk + 1)
            };
            let lhs = if kk == 1 {
                lhs
            } else {
                strided_rows(lhs, kk, m)
            };
            let rhs = MatRef::from_row_major_slice_with_stride(&b[tap..], k, n, n + 300);
            let dst = MatMut::from_row_major_slice_mut(&mut c, m, n);
            matmul(
                dst,
                if tap == 0 { Accum::Replace } else { Accum::Add },
                lhs,
                rhs,
                1.0f32,
                par,
            );
        }
        times.push(t.elapsed().as_secs_f64());
    }
    times.sort_by(|x, y| x.partial_cmp(y).unwrap());
    let med = times[times.len() / 2];
    let gf = 2.0 * (m * k * n * taps) as f64 / med / 1e9;
    println!(
        "{name:30} m={m:4} k={k:4} n={n:5} taps={taps} {:8.3} ms {gf:6.1} GFLOP/s",
        med * 1e3
    );
}

fn strided_rows(a: MatRef<'_, f32>, step: usize, m: usize) -> MatRef<'_, f32> {
    // SAFETY: rows 0, step, .., (m-1)*step are inside `a` (it has (m-1)*step+1 rows).
    unsafe {
        MatRef::from_raw_parts(
            a.as_ptr(),
            m,
            a.ncols(),
            a.row_stride() * step as isize,
            a.col_stride(),
        )
    }
}

fn main() {
    // Tap GEMMs with a contiguous lhs versus a strided view into the ConvTranspose weight layout.
    let par = Par::Seq;
    bench("d6b contiguous lhs", 24, 96, 4160, par, 4);
    bench_kk("d6b strided lhs", 24, 96, 4160, par, 4, 32);
    bench("d4 contiguous lhs", 96, 192, 272, par, 4);
    bench_kk("d4 strided lhs", 96, 192, 272, par, 4, 16);
    bench("d5 contiguous lhs", 48, 192, 1040, par, 4);
    bench_kk("d5 strided lhs", 48, 192, 1040, par, 4, 16);
    if std::env::args().count() < 2 {
        return;
    }
    for par in [Par::Seq, Par::rayon(2)] {
        println!("{par:?}");
        bench("d6b tap", 24, 96, 4160, par, 4);
        bench("d6b tap nhwc-k", 24, 192, 4160, par, 2);
        bench("d6a tap", 2, 96, 4160, par, 4);
        bench("d5 tap", 48, 192, 1040, par, 4);
        bench("d5ab fused tap", 96, 192, 1040, par, 4);
        bench("d4 tap", 96, 192, 272, par, 4);
        bench("ort d6b col", 768, 96, 4096, par, 1);
        bench("ort d5 col", 768, 192, 1024, par, 1);
        bench("conv2 im2col", 96, 432, 1024, par, 1);
        bench("conv1 im2col", 48, 64, 4096, par, 1);
        bench("big", 512, 512, 4096, par, 1);
    }
}
