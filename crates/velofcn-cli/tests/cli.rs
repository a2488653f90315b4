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
        "simulate", "inspect", "decode", "train", "eval", "demo", "launch", "profile",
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
