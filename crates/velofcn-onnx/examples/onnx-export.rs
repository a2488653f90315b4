//! `onnx-export W.safetensors OUT.onnx [ROWS COLS]`: what `velofcn export` does, built from this crate and
//! velofcn-fcn alone (scripts/bench-fcn-vs-onnxruntime builds it instead of the whole command line).

use std::path::PathBuf;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let (weights, out) = match &args[..] {
        [w, o] | [w, o, _, _] => (PathBuf::from(w), PathBuf::from(o)),
        _ => return Err("usage: onnx-export W.safetensors OUT.onnx [ROWS COLS]".into()),
    };
    let (rows, cols) = match &args[..] {
        [_, _, r, c] => (r.parse()?, c.parse()?),
        _ => (64, 512),
    };
    let fcn =
        velofcn_fcn::Fcn::load(&weights).map_err(|e| format!("{}: {e}", weights.display()))?;
    let bytes = velofcn_onnx::write_file(&fcn, rows, cols, &out)?;
    println!("wrote {} ({bytes} bytes)", out.display());
    Ok(())
}
