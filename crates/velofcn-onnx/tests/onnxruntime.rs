//! The exported model on onnxruntime gives velofcn-fcn's own outputs on one simulated point map, both outputs
//! within 1e-5 of the largest value (max |ours - ort| / max |ort|): the shipped model (24 box channels) and the
//! default network with the front/rear head (26 channels: Split, Softmax, Concat), untrained.
//!
//! It needs python3 with onnxruntime (and numpy; onnx, when present, also checks the model). It uses the venv of
//! `scripts/bench-fcn-vs-onnxruntime`, `target/bench-venv` (or `$VELOFCN_VENV`), creating it and installing
//! `onnx onnxruntime numpy` from PyPI when they are missing. When that is not possible the test prints why and
//! passes, unless `CI=true`: then it fails.

use std::path::{Path, PathBuf};
use std::process::Command;

use velofcn_fcn::{Fcn, FcnConfig, InferenceContext, Par};
use velofcn_geom::{Projector, ProjectorConfig};
use velofcn_sim::{SimConfig, Simulator};

fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../..")
}

/// The venv's python with onnxruntime and numpy, or why there is none.
fn python() -> Result<PathBuf, String> {
    let venv = std::env::var_os("VELOFCN_VENV")
        .map(PathBuf::from)
        .unwrap_or_else(|| root().join("target/bench-venv"));
    let py = venv.join("bin/python");
    let run = |cmd: &mut Command, what: &str| -> Result<(), String> {
        let out = cmd.output().map_err(|e| format!("{what}: {e}"))?;
        if out.status.success() {
            Ok(())
        } else {
            Err(format!(
                "{what}: {}\n{}",
                out.status,
                String::from_utf8_lossy(&out.stderr)
            ))
        }
    };
    if !py.is_file() {
        run(
            Command::new("python3").args(["-m", "venv"]).arg(&venv),
            &format!("python3 -m venv {}", venv.display()),
        )?;
    }
    let imports = || {
        run(
            Command::new(&py).args(["-c", "import onnxruntime, numpy"]),
            "import",
        )
    };
    if imports().is_err() {
        run(
            Command::new(venv.join("bin/pip")).args([
                "install",
                "-q",
                "onnx",
                "onnxruntime",
                "numpy",
            ]),
            "pip install onnx onnxruntime numpy",
        )?;
        imports()?;
    }
    Ok(py)
}

const SCRIPT: &str = r#"
import sys
import numpy as np
import onnxruntime as ort
model, x_path, h, w, out_dir = sys.argv[1], sys.argv[2], int(sys.argv[3]), int(sys.argv[4]), sys.argv[5]
try:
    import onnx
    onnx.checker.check_model(onnx.load(model), full_check=True)
    print("onnx.checker: ok, onnx", onnx.__version__)
except ImportError:
    print("onnx not installed: checker skipped")
so = ort.SessionOptions()
so.intra_op_num_threads = 1
sess = ort.InferenceSession(model, so, providers=["CPUExecutionProvider"])
names = [o.name for o in sess.get_outputs()]
assert [i.name for i in sess.get_inputs()] == ["input"], sess.get_inputs()
assert names == ["objectness", "boxes"], names
x = np.fromfile(x_path, dtype="<f4").reshape(1, 2, h, w)
for name, y in zip(names, sess.run(None, {"input": x})):
    y.astype("<f4").tofile(f"{out_dir}/{name}.f32")
print("onnxruntime", ort.__version__)
"#;

fn read_f32(path: &Path) -> Vec<f32> {
    std::fs::read(path)
        .unwrap_or_else(|e| panic!("{}: {e}", path.display()))
        .chunks_exact(4)
        .map(|b| f32::from_le_bytes([b[0], b[1], b[2], b[3]]))
        .collect()
}

/// max |a - b| / max |b|.
fn relative(a: &[f32], b: &[f32]) -> f64 {
    assert_eq!(a.len(), b.len());
    let scale = b.iter().fold(0.0f64, |m, v| m.max(f64::from(v.abs())));
    let diff = a
        .iter()
        .zip(b)
        .fold(0.0f64, |m, (x, y)| m.max(f64::from((x - y).abs())));
    diff / scale
}

#[test]
fn onnxruntime_agrees_with_velofcn_on_a_simulated_scan() {
    let py = match python() {
        Ok(p) => p,
        Err(why) => {
            if std::env::var("CI").is_ok_and(|v| v == "true") {
                panic!("CI=true and onnxruntime is not available: {why}");
            }
            eprintln!("skipped: onnxruntime is not available: {why}");
            return;
        }
    };
    let shipped = Fcn::load(root().join("models/velofcn-sim.safetensors")).unwrap();
    let headed = Fcn::init(FcnConfig::default(), 5).unwrap();
    assert!(headed.config().has_heading());
    let dir = std::env::temp_dir().join(format!("velofcn-onnx-ort-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    for (what, fcn) in [("shipped", &shipped), ("default, untrained", &headed)] {
        println!(
            "{what} model, {} box channels:",
            fcn.config().deconv6b.out_channels
        );
        compare(&py, fcn, &dir);
    }
    let _ = std::fs::remove_dir_all(&dir);
}

fn compare(py: &Path, fcn: &Fcn, dir: &Path) {
    let projector = Projector::new(ProjectorConfig::default()).unwrap();
    let (rows, cols) = (projector.rows(), projector.cols());
    let n = rows * cols;
    let mut map = vec![0.0f32; projector.map_len()];
    let frame = Simulator::new(SimConfig::default(), 7).unwrap().frame(0);
    projector.project_into(&frame.points, &mut map).unwrap();
    let input = &map[..2 * n];
    let mut ctx = InferenceContext::new(fcn.config(), 1, rows, cols).unwrap();
    let ours = ctx.forward(fcn, input, Par::Seq).unwrap();
    let model = dir.join("fcn.onnx");
    velofcn_onnx::write_file(fcn, rows, cols, &model).unwrap();
    let x_path = dir.join("input.f32");
    let bytes: Vec<u8> = input.iter().flat_map(|v| v.to_le_bytes()).collect();
    std::fs::write(&x_path, bytes).unwrap();
    let out = Command::new(py)
        .args(["-c", SCRIPT])
        .arg(&model)
        .arg(&x_path)
        .arg(rows.to_string())
        .arg(cols.to_string())
        .arg(dir)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    print!("{}", String::from_utf8_lossy(&out.stdout));
    for (name, a) in [("objectness", ours.objectness), ("boxes", ours.boxes)] {
        let b = read_f32(&dir.join(format!("{name}.f32")));
        let rel = relative(a, &b);
        println!("{name}: max|velofcn - onnxruntime| / max|onnxruntime| = {rel:.2e}");
        assert!(rel <= 1e-5, "{name}: relative difference {rel:.2e} > 1e-5");
    }
}
