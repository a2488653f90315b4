//! The real `velofcn export`: the shipped model as an ONNX file, its input and output names in `--help`.

use std::process::Command;

fn velofcn(args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_velofcn"))
        .args(args)
        .output()
        .unwrap()
}

#[test]
fn export_writes_an_onnx_file_of_the_shipped_model() {
    let dir = std::env::temp_dir().join(format!("velofcn-export-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let onnx = dir.join("m.onnx");
    let model = format!(
        "{}/../../models/velofcn-sim.safetensors",
        env!("CARGO_MANIFEST_DIR")
    );
    let out = velofcn(&[
        "export",
        "--model",
        &model,
        "--onnx",
        onnx.to_str().unwrap(),
    ]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(
        stderr.contains("objectness [1,2,64,512], boxes [1,") && stderr.contains(",64,512]"),
        "{stderr}"
    );
    let bytes = std::fs::read(&onnx).unwrap();
    // ModelProto field 1 (ir_version) = 8 comes first; the weights are in it.
    assert_eq!(bytes[..2], [0x08, 0x08]);
    assert!(bytes.len() > 4_000_000, "{}", bytes.len());
    // A size the network does not fit is an error, and a missing model is named.
    let bad = velofcn(&[
        "export",
        "--model",
        &model,
        "--onnx",
        onnx.to_str().unwrap(),
        "--cols",
        "510",
    ]);
    assert!(!bad.status.success());
    let missing = velofcn(&["export", "--model", "nope.safetensors", "--onnx", "x.onnx"]);
    assert!(String::from_utf8_lossy(&missing.stderr).contains("nope.safetensors"));
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn export_help_names_the_inputs_and_outputs() {
    let out = velofcn(&["export", "--help"]);
    let text = String::from_utf8_lossy(&out.stdout);
    for word in [
        "`input` [1, 2, H, W]",
        "`objectness` [1, 2, H, W]",
        "`boxes` [1, C, H, W]",
        "metres",
    ] {
        assert!(text.contains(word), "{word} missing from {text}");
    }
}
