//! Times the FCN: forward of the default model at 1 and 2 threads (median ms, GFLOP/s, and the fraction of the
//! f32 FMA peak measured on this machine at the same thread count), one training step (forward + backward +
//! Adam) at batch 1 and 4; and exports weights / runs a given input for the onnxruntime comparison
//! (`scripts/bench-fcn-vs-onnxruntime`). `fcn-bench --help` lists the commands, `fcn-bench CMD --help` their
//! flags.
//!
//! ```text
//! fcn-bench [all]                                   forward 1t/2t + train step b1/b4
//! fcn-bench export --out W.safetensors [--seed S]   default model, He/Xavier init, random biases
//! fcn-bench forward [--weights W] [--input X.f32] [--output Y.f32] [--threads T] [--iters N] [--layers]
//! fcn-bench train [--batch B] [--threads T] [--iters N]
//! ```
use clap::{Args, Parser, Subcommand};
use std::error::Error;
use std::path::PathBuf;
use std::time::Instant;
use velofcn_fcn::{
    Adam, BoxHeadContext, Fcn, FcnConfig, Gradients, Par, SparseStats, TrainContext,
};

mod peak;

type Res<T> = Result<T, Box<dyn Error>>;

const H: usize = 64;
const W: usize = 512;

/// What the commands print, for `--help`.
const OUTPUT: &str = "Output, one line each:
  forward: cpu=\"MODEL\" isa=ISA threads=T fma_peak_gflops=P
           forward 1x2x64x512 threads=T median_ms=MS gflops=G peak_gflops=P peak_frac=G/P
           (with --layers, one line per layer between the two)
  train:   train_step batch=B threads=T median_ms=MS
  export:  wrote PATH";

/// Benchmarks of the velofcn FCN on a 1x2x64x512 point map.
///
/// With no command, runs `all`. GFLOP/s figures count 2 flops per multiply-add of the network's layers; the
/// peak they are compared with is measured at start-up on this CPU (an f32 FMA loop in its widest vector ISA).
#[derive(Parser)]
#[command(name = "fcn-bench", version, after_help = OUTPUT)]
struct Cli {
    #[command(subcommand)]
    command: Option<Command>,
}

#[derive(Subcommand)]
enum Command {
    /// Forward at 1 and 2 threads, then a training step at batch 1 and 4 (the default command).
    All,
    /// Writes the default model with a He/Xavier init and small non-zero biases to a safetensors file.
    Export {
        /// Output safetensors file.
        #[arg(long, value_name = "W.safetensors")]
        out: PathBuf,
        /// Seed of the random init.
        #[arg(long, value_name = "S", default_value_t = 1)]
        seed: u64,
    },
    /// Times the inference forward: median wall time, GFLOP/s and the fraction of the measured peak.
    Forward(ForwardArgs),
    /// Times one training step (forward, backward with a stand-in loss, Adam update).
    Train {
        /// Images per batch.
        #[arg(long, value_name = "B", default_value_t = 1)]
        batch: usize,
        /// Threads for the GEMMs (1 = sequential).
        #[arg(long, value_name = "T", default_value_t = 2)]
        threads: usize,
        /// Timed steps (one untimed step runs first).
        #[arg(long, value_name = "N", default_value_t = 5)]
        iters: usize,
    },
}

#[derive(Args)]
struct ForwardArgs {
    /// Weights to load (safetensors, config in the metadata); default: the default config, random init with
    /// seed 1.
    #[arg(long, value_name = "W")]
    weights: Option<PathBuf>,
    /// Input point map, raw little-endian f32 `[1, 2, 64, 512]`; default: a deterministic plausible map.
    #[arg(long, value_name = "X.f32")]
    input: Option<PathBuf>,
    /// Writes objectness then boxes of one more forward, raw little-endian f32, to this file.
    #[arg(long, value_name = "Y.f32")]
    output: Option<PathBuf>,
    /// Threads for the GEMMs (1 = sequential).
    #[arg(long, value_name = "T", default_value_t = 1)]
    threads: usize,
    /// Timed forwards (one untimed forward runs first).
    #[arg(long, value_name = "N", default_value_t = 50)]
    iters: usize,
    /// Also prints each layer's median time and GFLOP/s.
    #[arg(long)]
    layers: bool,
    /// The sparse box head (`SparseInferenceContext`, what infer runs with `[infer] box_head = "sparse"`):
    /// deconv6b at the candidate cells only, deconv5b where those read. The valid cells are those with d != 0.
    /// GFLOP/s then count the operations done: those two layers' per-cell work times the cells computed.
    #[arg(long)]
    sparse: bool,
    /// The objectness threshold of the candidates, with --sparse (`[detect] objectness_threshold`).
    #[arg(long, value_name = "P", default_value_t = 0.5)]
    threshold: f32,
    /// Sleep this many milliseconds before each timed forward (the idle time between frames of a paced
    /// stream: 85 at 10 Hz for a 15 ms forward); 0: back to back.
    #[arg(long, value_name = "MS", default_value_t = 0)]
    idle_ms: u64,
    /// After the idle time, keep every thread busy this many milliseconds before the forward (what
    /// `[infer] prewarm_ms` does between frames); 0: no.
    #[arg(long, value_name = "MS", default_value_t = 0)]
    spin_ms: u64,
    /// The trunk (conv2, conv3, deconv4, deconv5a; and deconv5b without --sparse) in int8, what infer runs
    /// with `[infer] precision = "int8"`, calibrated on the --calib maps (default: on the input itself).
    #[arg(long)]
    int8: bool,
    /// Point maps (raw f32 `[1, 2, 64, 512]`, as --input) whose f32 forwards give the int8 calibration.
    #[arg(long, value_name = "X.f32", num_args = 1.., requires = "int8")]
    calib: Vec<PathBuf>,
}

impl ForwardArgs {
    fn with_threads(threads: usize) -> Self {
        Self {
            weights: None,
            input: None,
            output: None,
            threads,
            iters: 50,
            layers: false,
            sparse: false,
            threshold: 0.5,
            idle_ms: 0,
            spin_ms: 0,
            int8: false,
            calib: Vec::new(),
        }
    }
}

fn par(threads: usize) -> Par {
    if threads <= 1 {
        Par::Seq
    } else {
        Par::rayon(threads)
    }
}

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v.get(v.len() / 2).copied().unwrap_or(f64::NAN)
}

fn read_f32(path: &std::path::Path) -> Res<Vec<f32>> {
    let b = std::fs::read(path)?;
    Ok(b.chunks_exact(4)
        .map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]]))
        .collect())
}

fn default_input() -> Vec<f32> {
    // A plausible point map: d in 0..80 m, z in -3..3 m, deterministic.
    let mut s = 0x2545F4914F6CDD1Du64;
    let mut next = || {
        s ^= s << 13;
        s ^= s >> 7;
        s ^= s << 17;
        (s >> 40) as f32 / (1u64 << 24) as f32
    };
    let mut v: Vec<f32> = (0..H * W).map(|_| 80.0 * next()).collect();
    v.extend((0..H * W).map(|_| 6.0 * next() - 3.0));
    v
}

/// Measures the f32 FMA peak at `threads` threads and prints it with the CPU model and the ISA used.
fn measured_peak(threads: usize) -> f64 {
    let isa = peak::Isa::detect();
    let gflops = peak::measure(isa, threads);
    println!(
        "cpu=\"{}\" isa={} threads={threads} fma_peak_gflops={gflops:.1}",
        peak::cpu_model(),
        isa.name()
    );
    gflops
}

fn forward(a: &ForwardArgs) -> Res<()> {
    let fcn = match &a.weights {
        Some(p) => Fcn::load(p)?,
        None => Fcn::init(FcnConfig::default(), 1)?,
    };
    let input = match &a.input {
        Some(p) => read_f32(p)?,
        None => default_input(),
    };
    let (threads, iters) = (a.threads, a.iters);
    let peak = measured_peak(threads);
    let p = par(threads);
    let mut run = Runner::new(&fcn, &input, a)?;
    run.forward(&fcn, &input, p)?;
    let mut times = Vec::with_capacity(iters);
    let mut layer_times = Vec::with_capacity(iters);
    for _ in 0..iters {
        if a.idle_ms > 0 {
            std::thread::sleep(std::time::Duration::from_millis(a.idle_ms));
        }
        if a.spin_ms > 0 {
            // Every thread of the pool busy until then, as infer's `[infer] prewarm_ms` keeps its cores.
            let until = Instant::now() + std::time::Duration::from_millis(a.spin_ms);
            rayon::broadcast(|_| {
                while Instant::now() < until {
                    std::hint::spin_loop();
                }
            });
        }
        let t = Instant::now();
        run.forward(&fcn, &input, p)?;
        times.push(t.elapsed().as_secs_f64());
        layer_times.push(run.layer_times());
    }
    if let Some(stats) = run.stats {
        println!(
            "sparse box head: threshold={} candidates={} deconv5b_cells={}",
            a.threshold, stats.candidates, stats.deconv5b_cells
        );
    }
    let med = median(times);
    if a.layers {
        let shapes = fcn.config().shapes(H, W)?;
        let t_of = |i: usize| median(layer_times.iter().map(|l| l[i]).collect());
        let d5b = velofcn_fcn::LayerId::Deconv5b.index();
        // deconv5a and deconv5b run as one plan when their geometry agrees; deconv5b's time then reads 0.
        let paired = t_of(d5b) == 0.0;
        for id in velofcn_fcn::LAYERS {
            let i = id.index();
            let t = t_of(i);
            let mut macs = run.macs(&shapes, i);
            let mut name = id.name().to_string();
            if paired && i == d5b {
                println!("  {name:11} (in deconv5a+5b)");
                continue;
            }
            if paired && i + 1 == d5b {
                macs += shapes[d5b].macs(true) as f64;
                name.push_str("+5b");
            }
            println!(
                "  {name:11} {:7.3} ms {:6.1} GFLOP/s",
                t * 1e3,
                2.0 * macs / t / 1e9
            );
        }
    }
    let shapes = fcn.config().shapes(H, W)?;
    let flop = 2.0 * (0..shapes.len()).map(|i| run.macs(&shapes, i)).sum::<f64>();
    let gflops = flop / med / 1e9;
    println!(
        "forward 1x2x{H}x{W} threads={threads} median_ms={:.3} gflops={gflops:.1} peak_gflops={peak:.1} \
         peak_frac={:.2}",
        med * 1e3,
        gflops / peak
    );
    if let Some(path) = &a.output {
        let (obj, boxes) = run.forward(&fcn, &input, p)?;
        let bytes: Vec<u8> = obj
            .iter()
            .chain(boxes)
            .flat_map(|v| v.to_le_bytes())
            .collect();
        std::fs::write(path, bytes)?;
    }
    Ok(())
}

/// The dense or the sparse context with its valid mask (d != 0), its output buffers and the sparse head's
/// counts of the last forward.
struct Runner {
    head: BoxHeadContext,
    valid: Vec<f32>,
    obj: Vec<f32>,
    boxes: Vec<f32>,
    stats: Option<SparseStats>,
}

impl Runner {
    fn new(fcn: &Fcn, input: &[f32], a: &ForwardArgs) -> Res<Self> {
        let mut head = BoxHeadContext::new(fcn.config(), H, W, a.sparse.then_some(a.threshold))?;
        if a.int8 {
            let maps = a
                .calib
                .iter()
                .map(|p| read_f32(p))
                .collect::<Res<Vec<_>>>()?;
            let mut refs: Vec<&[f32]> = maps.iter().map(Vec::as_slice).collect();
            if refs.is_empty() {
                refs.push(input);
            }
            // The calibration does not depend on the box head: a dense context calibrates both.
            let mut cal_ctx = velofcn_fcn::InferenceContext::new(fcn.config(), 1, H, W)?;
            let cal = cal_ctx.calibrate_int8(fcn, &refs, Par::Seq)?;
            head.set_int8(Some(cal))?;
            println!(
                "int8 trunk: calibrated on {} maps, act_max={:?}",
                refs.len(),
                cal.act_max
            );
        }
        let (lo, lb) = head.output_lens();
        Ok(Self {
            head,
            valid: input[..H * W]
                .iter()
                .map(|&d| (d != 0.0) as u8 as f32)
                .collect(),
            obj: vec![0.0; lo],
            boxes: vec![0.0; lb],
            stats: None,
        })
    }

    /// One forward; the objectness and box maps.
    fn forward(&mut self, fcn: &Fcn, input: &[f32], p: Par) -> Res<(&[f32], &[f32])> {
        self.stats =
            self.head
                .forward_into(fcn, input, &self.valid, &mut self.obj, &mut self.boxes, p)?;
        Ok((&self.obj, &self.boxes))
    }

    /// Multiply-adds layer `i` did in the last forward: the dense count, or for the sparse deconv5b and
    /// deconv6b their per-cell count times the cells computed.
    fn macs(&self, shapes: &[velofcn_fcn::LayerShape], i: usize) -> f64 {
        let s = &shapes[i];
        let dense = s.macs(velofcn_fcn::LAYERS[i].is_deconv()) as f64;
        let cells = match self.stats {
            Some(st) if i == velofcn_fcn::LayerId::Deconv5b.index() => st.deconv5b_cells,
            Some(st) if i == velofcn_fcn::LayerId::Deconv6b.index() => st.candidates,
            _ => return dense,
        };
        dense * cells as f64 / (s.ho * s.wo) as f64
    }

    fn layer_times(&self) -> [f64; 8] {
        self.head.layer_times()
    }
}

fn train(batch: usize, threads: usize, iters: usize) -> Res<()> {
    let mut fcn = Fcn::init(FcnConfig::default(), 1)?;
    let mut ctx = TrainContext::new(fcn.config(), batch, H, W)?;
    let mut grads = Gradients::zeros(fcn.config());
    let mut adam = Adam::new(1e-4);
    let one = default_input();
    let input: Vec<f32> = (0..batch).flat_map(|_| one.iter().copied()).collect();
    let p = par(threads);
    let mut g_obj = vec![0.0; batch * 2 * H * W];
    let mut g_box = vec![0.0; batch * fcn.config().deconv6b.out_channels * H * W];
    let mut times = Vec::new();
    for i in 0..=iters {
        let t = Instant::now();
        let out = ctx.forward(&fcn, &input, p)?;
        // Cross-entropy to "background everywhere" and L2 to zero boxes: a stand-in loss of the same cost.
        for (k, (g, &q)) in g_obj.iter_mut().zip(out.objectness).enumerate() {
            *g = q - if (k / (H * W)).is_multiple_of(2) {
                1.0
            } else {
                0.0
            };
        }
        g_box.copy_from_slice(out.boxes);
        ctx.backward(&fcn, &g_obj, &g_box, &mut grads, p)?;
        adam.step(&mut fcn, &grads)?;
        if i > 0 {
            times.push(t.elapsed().as_secs_f64());
        }
    }
    println!(
        "train_step batch={batch} threads={threads} median_ms={:.1}",
        median(times) * 1e3
    );
    Ok(())
}

fn export(out: &std::path::Path, seed: u64) -> Res<()> {
    let mut fcn = Fcn::init(FcnConfig::default(), seed)?;
    // Non-zero biases so that the comparison exercises them.
    for (i, l) in fcn.layers_mut().iter_mut().enumerate() {
        for (j, b) in l.bias.iter_mut().enumerate() {
            *b = 0.05 * (((i * 31 + j * 17) % 13) as f32 - 6.0) / 6.0;
        }
    }
    fcn.save(out)?;
    println!("wrote {}", out.display());
    Ok(())
}

fn main() -> Res<()> {
    match Cli::parse().command.unwrap_or(Command::All) {
        Command::Export { out, seed } => export(&out, seed),
        Command::Forward(a) => forward(&a),
        Command::Train {
            batch,
            threads,
            iters,
        } => train(batch, threads, iters),
        Command::All => {
            for t in [1, 2] {
                forward(&ForwardArgs::with_threads(t))?;
            }
            for b in [1, 4] {
                train(b, 2, 5)?;
            }
            Ok(())
        }
    }
}
