//! `velofcn export`: the trained network as an ONNX model, written from Rust (crate `velofcn-onnx`).

use std::path::PathBuf;

use anyhow::Context;
use velofcn_fcn::Fcn;

/// Write the trained network as an ONNX model (IR 8, opset 17), for onnxruntime, TensorRT or any other ONNX
/// runtime.
///
/// Input `input` [1, 2, H, W] float32: the point map's d (horizontal range) and z (height) planes in metres, raw
/// (the model's input scale is the graph's first node), empty cells 0. Outputs `objectness` [1, 2, H, W] (softmax:
/// background, vehicle) and `boxes` [1, C, H, W] (the 24 corner offsets of eq. (4); with C = 26, channels 24-25
/// are the front/rear probabilities, after their own softmax). C is 24 or 26 as the model's config says; H x W is
/// fixed at export (--rows, --cols). The model's metadata holds its network config as JSON under
/// `velofcn.config`. Building a TensorRT engine from the file: docs/onnx.md.
#[derive(clap::Args, Debug)]
#[command(
    after_help = "Example (from the repository root):\n  velofcn export --model models/velofcn-sim.safetensors \
--onnx velofcn-sim.onnx\n  trtexec --onnx=velofcn-sim.onnx --fp16 --saveEngine=velofcn-sim.plan   (see docs/onnx.md)"
)]
pub struct Args {
    /// Model weights (safetensors, as written by `velofcn train`).
    #[arg(long)]
    pub model: PathBuf,
    /// The ONNX file to write.
    #[arg(long, value_name = "OUT.onnx")]
    pub onnx: PathBuf,
    /// Rows H of the input (the projection's rows).
    #[arg(long, default_value_t = 64)]
    pub rows: usize,
    /// Columns W of the input (the projection's columns).
    #[arg(long, default_value_t = 512)]
    pub cols: usize,
}

/// Runs the command.
pub fn run(args: Args) -> anyhow::Result<()> {
    let fcn = Fcn::load(&args.model)
        .with_context(|| format!("loading model {}", args.model.display()))?;
    let bytes = velofcn_onnx::write_file(&fcn, args.rows, args.cols, &args.onnx)?;
    let (h, w, c) = (args.rows, args.cols, fcn.config().deconv6b.out_channels);
    eprintln!(
        "wrote {} ({bytes} bytes, opset {}): input [1,2,{h},{w}] (d, z in metres) -> objectness \
         [1,2,{h},{w}], boxes [1,{c},{h},{w}]",
        args.onnx.display(),
        velofcn_onnx::OPSET
    );
    Ok(())
}
