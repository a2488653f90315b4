//! The f32 FMA peak of the machine this runs on, measured: independent chains of vector FMAs in the widest ISA
//! the CPU has (AVX-512F, else AVX2 + FMA), on one thread per requested thread, for about 80 ms.

use std::time::{Duration, Instant};

/// Measuring time per call.
const RUN: Duration = Duration::from_millis(80);
/// Warm-up before timing, so that the clock has settled at the vector units' frequency.
const WARM: Duration = Duration::from_millis(10);
/// FMA rounds per timed chunk (a fraction of a millisecond).
const ROUNDS: u64 = 20_000;

/// A vector ISA with FMA that the loop can use.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Isa {
    /// 16 lanes, 16 chains.
    Avx512,
    /// 8 lanes, 12 chains.
    Avx2Fma,
    /// Neither: 8 chains of `x*a + b` (a multiply and an add) as the compiler builds them for the target.
    Baseline,
}

impl Isa {
    /// The widest ISA this CPU supports.
    pub fn detect() -> Self {
        #[cfg(target_arch = "x86_64")]
        {
            if std::arch::is_x86_feature_detected!("avx512f") {
                return Isa::Avx512;
            }
            if std::arch::is_x86_feature_detected!("avx2")
                && std::arch::is_x86_feature_detected!("fma")
            {
                return Isa::Avx2Fma;
            }
        }
        Isa::Baseline
    }

    /// Name as printed.
    pub fn name(self) -> &'static str {
        match self {
            Isa::Avx512 => "AVX-512F",
            Isa::Avx2Fma => "AVX2+FMA",
            Isa::Baseline => "baseline (no AVX2+FMA)",
        }
    }

    /// Runs `rounds` rounds of the loop; returns its flops and a value that depends on every chain.
    fn run(self, rounds: u64) -> (f64, f32) {
        match self {
            #[cfg(target_arch = "x86_64")]
            Isa::Avx512 => {
                // SAFETY: `Isa::detect` gives `Avx512` only when the CPU has AVX-512F.
                let v = unsafe { fma_avx512(rounds) };
                (flops(rounds, AVX512_CHAINS, 16), v)
            }
            #[cfg(target_arch = "x86_64")]
            Isa::Avx2Fma => {
                // SAFETY: `Isa::detect` gives `Avx2Fma` only when the CPU has AVX2 and FMA.
                let v = unsafe { fma_avx2(rounds) };
                (flops(rounds, AVX2_CHAINS, 8), v)
            }
            _ => (flops(rounds, 8, 1), fma_baseline(rounds)),
        }
    }
}

/// Two flops (a multiply and an add) per lane per chain per round.
fn flops(rounds: u64, chains: usize, lanes: usize) -> f64 {
    2.0 * rounds as f64 * (chains * lanes) as f64
}

/// The CPU model from `/proc/cpuinfo`, or `unknown`.
pub fn cpu_model() -> String {
    std::fs::read_to_string("/proc/cpuinfo")
        .ok()
        .and_then(|s| {
            s.lines()
                .find(|l| l.starts_with("model name"))
                .and_then(|l| l.split_once(':'))
                .map(|(_, v)| v.trim().to_string())
        })
        .unwrap_or_else(|| "unknown".into())
}

/// Measured f32 peak in GFLOP/s of `threads` threads running the loop at once (each thread its own chains).
pub fn measure(isa: Isa, threads: usize) -> f64 {
    let threads = threads.max(1);
    let start = Instant::now();
    let per_thread: Vec<(f64, f64)> = std::thread::scope(|s| {
        let handles: Vec<_> = (0..threads)
            .map(|_| {
                s.spawn(move || {
                    while start.elapsed() < WARM {
                        std::hint::black_box(isa.run(ROUNDS));
                    }
                    let t0 = Instant::now();
                    let mut total = 0.0;
                    while t0.elapsed() < RUN {
                        let (f, v) = isa.run(std::hint::black_box(ROUNDS));
                        std::hint::black_box(v);
                        total += f;
                    }
                    (total, t0.elapsed().as_secs_f64())
                })
            })
            .collect();
        handles.into_iter().filter_map(|h| h.join().ok()).collect()
    });
    per_thread.iter().map(|(f, t)| f / t).sum::<f64>() / 1e9
}

#[cfg(target_arch = "x86_64")]
const AVX512_CHAINS: usize = 16;
#[cfg(target_arch = "x86_64")]
const AVX2_CHAINS: usize = 12;

/// Defines `unsafe fn $name(rounds) -> f32`: `$chains` independent chains `x = x*a + b` of `$lanes`-lane FMAs
/// (`$set1`, `$fmadd`, `$store` are the ISA's intrinsics), `rounds` times, and the sum of all lanes. `x`
/// converges to b / (1 - a) = 1: no overflow and no subnormals, however long it runs.
#[cfg(target_arch = "x86_64")]
macro_rules! fma_chains {
    ($(#[$doc:meta])* $name:ident, $feature:literal, $chains:expr, $lanes:literal,
     $set1:ident, $fmadd:ident, $store:ident) => {
        $(#[$doc])*
        #[target_feature(enable = $feature)]
        unsafe fn $name(rounds: u64) -> f32 {
            use std::arch::x86_64::{$fmadd, $set1, $store};
            let (a, b) = ($set1(0.999_9), $set1(1e-4));
            let mut x = [$set1(0.5); $chains];
            for _ in 0..rounds {
                for v in &mut x {
                    *v = $fmadd(*v, a, b);
                }
            }
            let (mut lanes, mut sum) = ([0.0f32; $lanes], 0.0);
            for v in x {
                // SAFETY: `lanes` holds the `$lanes` f32 that an unaligned store of one vector writes.
                unsafe { $store(lanes.as_mut_ptr(), v) };
                sum += lanes.iter().sum::<f32>();
            }
            sum
        }
    };
}

#[cfg(target_arch = "x86_64")]
fma_chains!(
    /// The loop on AVX-512F.
    ///
    /// # Safety
    /// The CPU must support AVX-512F (`is_x86_feature_detected!("avx512f")`).
    fma_avx512, "avx512f", AVX512_CHAINS, 16, _mm512_set1_ps, _mm512_fmadd_ps, _mm512_storeu_ps
);

#[cfg(target_arch = "x86_64")]
fma_chains!(
    /// The loop on AVX2 + FMA.
    ///
    /// # Safety
    /// The CPU must support AVX2 and FMA (`is_x86_feature_detected!("avx2")` and `("fma")`).
    fma_avx2, "avx2,fma", AVX2_CHAINS, 8, _mm256_set1_ps, _mm256_fmadd_ps, _mm256_storeu_ps
);

/// 8 chains of `x = x*a + b` in plain f32 (what the baseline target compiles to).
fn fma_baseline(rounds: u64) -> f32 {
    let (a, b) = (std::hint::black_box(0.999_9f32), 1e-4f32);
    let mut x = [0.5f32; 8];
    for _ in 0..rounds {
        for v in &mut x {
            *v = *v * a + b;
        }
    }
    x.iter().sum()
}
