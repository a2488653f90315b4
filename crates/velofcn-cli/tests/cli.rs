//! The real `velofcn` binary: its help lists every subcommand, and `simulate` writes a tree that `inspect` reads.
//!
//! Being an integration test, this also makes `cargo test --workspace` build the binary that the cross-process
//! tests in `tests/` start.

use std::process::Command;

fn velofcn() -> Command {
    Command::new(env!("CARGO_BIN_EXE_velofcn"))
}

#[test]
fn help_lists_the_subcommands() {
    let out = velofcn().arg("--help").output().unwrap();
    assert!(out.status.success());
    let text = String::from_utf8_lossy(&out.stdout);
    for c in [
        "simulate", "inspect", "decode", "train", "eval", "detect", "export", "realism", "demo",
        "launch", "profile",
    ] {
        assert!(text.contains(c), "missing {c} in {text}");
    }
}

/// Runs `velofcn args`, asserting success (stderr in the message); returns its output.
fn run_ok(args: &[&str]) -> std::process::Output {
    let out = velofcn().args(args).output().unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    out
}

#[test]
fn simulate_then_inspect_reads_the_tree_back() {
    let dir = std::env::temp_dir().join(format!("velofcn-cli-test-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    run_ok(&[
        "simulate",
        "--out",
        dir.to_str().unwrap(),
        "--frames",
        "2",
        "--seed",
        "3",
        "--quiet",
    ]);
    let out = run_ok(&[
        "inspect",
        dir.join("training").to_str().unwrap(),
        "--no-png",
    ]);
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(text.contains("total: 2 frames"), "{text}");
    let _ = std::fs::remove_dir_all(&dir);
}

/// Runs `velofcn args`, asserting failure; returns its stderr.
fn run_err(args: &[&str]) -> String {
    let out = velofcn().args(args).output().unwrap();
    let err = String::from_utf8_lossy(&out.stderr).into_owned();
    assert!(!out.status.success(), "succeeded: {err}");
    err
}

/// A fresh temporary folder for one test.
fn temp_dir(name: &str) -> std::path::PathBuf {
    let dir = std::env::temp_dir().join(format!("velofcn-cli-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

/// A file of the repository, from this crate.
fn repo(rel: &str) -> String {
    format!("{}/../../{rel}", env!("CARGO_MANIFEST_DIR"))
}

#[test]
fn train_refuses_to_overwrite_a_checkpoint_without_force() {
    let dir = temp_dir("train-force");
    let stem = dir.join("m");
    std::fs::write(dir.join("m.json"), "{}").unwrap();
    let err = run_err(&[
        "train",
        "--config",
        &repo("config/train.toml"),
        "--out",
        stem.to_str().unwrap(),
        "--steps",
        "1",
        "--quiet",
    ]);
    assert!(err.contains("m.json") && err.contains("--force"), "{err}");
    // nothing was written or touched
    assert_eq!(std::fs::read_to_string(dir.join("m.json")).unwrap(), "{}");
    assert!(!dir.join("m.safetensors").exists());
    // --force gets past the check (and then fails on the missing KITTI tree, before any step)
    let missing = dir.join("no-kitti");
    let err = run_err(&[
        "train",
        "--config",
        &repo("config/train.toml"),
        "--out",
        stem.to_str().unwrap(),
        "--force",
        "--kitti",
        missing.to_str().unwrap(),
        "--quiet",
    ]);
    assert!(
        !err.contains("--force") && err.contains("no-kitti"),
        "{err}"
    );
    let _ = std::fs::remove_dir_all(&dir);
}

/// `config/pipeline.toml` with `[model] path` replaced, written into `dir`; returns its path.
fn pipeline_config_with_model(dir: &std::path::Path, model: &str, extra: &str) -> String {
    let text = std::fs::read_to_string(repo("config/pipeline.toml")).unwrap();
    let text = text.replace(
        "path = \"models/velofcn-sim.safetensors\"",
        &format!("path = {model:?}\n{extra}"),
    );
    let path = dir.join("pipeline.toml");
    std::fs::write(&path, text).unwrap();
    path.to_str().unwrap().to_string()
}

#[test]
fn launch_fails_on_a_missing_or_corrupt_model() {
    let dir = temp_dir("launch-model");
    let typo = dir.join("velofcn-sim.safetensor");
    let config = pipeline_config_with_model(&dir, typo.to_str().unwrap(), "");
    let prefix = format!("velofcn_cli_test_{}/", std::process::id());
    let err = run_err(&["launch", &config, "--prefix", &prefix]);
    assert!(
        err.contains(&format!("[model] path = {typo:?}: no such file"))
            && err.contains("untrained = true"),
        "{err}"
    );
    let corrupt = dir.join("corrupt.safetensors");
    std::fs::write(&corrupt, b"not a model").unwrap();
    let config = pipeline_config_with_model(&dir, corrupt.to_str().unwrap(), "");
    let err = run_err(&["launch", &config, "--prefix", &prefix]);
    assert!(
        err.contains(&format!("model {}: ", corrupt.display())),
        "{err}"
    );
    let help = run_ok(&["launch", "--help"]);
    assert!(String::from_utf8_lossy(&help.stdout).contains("untrained = true"));
    let _ = std::fs::remove_dir_all(&dir);
}

fn fixture(rel: &str) -> String {
    repo(&format!("crates/velofcn-velodyne/fixtures/{rel}"))
}

#[test]
fn decode_fails_on_a_calibration_of_another_model_and_on_no_scan() {
    let dir = temp_dir("decode");
    let out = dir.join("out");
    let decode_err = |source: &str, calib: &str| {
        run_err(&[
            "decode",
            "--source",
            source,
            "--calib",
            calib,
            "--out",
            out.to_str().unwrap(),
        ])
    };
    let source = format!(
        "pcap:{}",
        fixture("pcap/mrpt_sample_velodyne_vlp16_gps.pcap")
    );
    let calib = fixture("calibration/rosdrivers_64e_s3-xiesc.yaml");
    let err = decode_err(&source, &calib);
    assert!(
        err.contains("rosdrivers_64e_s3-xiesc.yaml")
            && err.contains(
                "the packets are from a VLP-16 (16 lasers) but the calibration has 64 lasers"
            ),
        "{err}"
    );
    let source = format!("pcap:{}", fixture("pcap/mrpt_sample_velodyne_hdl32.pcap"));
    let calib = fixture("calibration/rosdrivers_VLP16db.yaml");
    let err = decode_err(&source, &calib);
    assert!(
        err.contains("HDL-32E (32 lasers) but the calibration has 16"),
        "{err}"
    );
    // a capture without data packets (a pcap header alone): no scan is an error
    let empty = dir.join("empty.pcap");
    let mut header = Vec::new();
    for w in [0xA1B2_C3D4u32, 0x0004_0002, 0, 0, 65535, 1] {
        header.extend_from_slice(&w.to_le_bytes());
    }
    std::fs::write(&empty, header).unwrap();
    let source = format!("pcap:{}", empty.display());
    let err = decode_err(&source, &calib);
    assert!(err.contains("no scan written"), "{err}");
    // the right calibration still decodes
    let source = format!(
        "pcap:{}",
        fixture("pcap/mrpt_sample_velodyne_vlp16_gps.pcap")
    );
    run_ok(&[
        "decode",
        "--source",
        &source,
        "--calib",
        &calib,
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(out.join("000000.bin").exists());
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn launch_names_file_table_and_key_of_a_value_out_of_range_once() {
    let dir = temp_dir("launch-range");
    let config = dir.join("pipeline.toml");
    let text = std::fs::read_to_string(repo("config/pipeline.toml")).unwrap();
    std::fs::write(
        &config,
        text.replace("objectness_threshold = 0.5", "objectness_threshold = 2.0"),
    )
    .unwrap();
    let err = run_err(&["launch", config.to_str().unwrap()]);
    let want = format!(
        "{}: [detect] objectness_threshold = 2.0: must be in [0, 1]",
        config.display()
    );
    assert_eq!(err.matches(&want).count(), 1, "{err}");
    // a config that cannot be read: the OS error once
    let none = dir.join("none.toml");
    let err = run_err(&["launch", none.to_str().unwrap()]);
    assert_eq!(
        err.matches("No such file").count() + err.matches("no such file").count(),
        1,
        "{err}"
    );
    let _ = std::fs::remove_dir_all(&dir);
}
