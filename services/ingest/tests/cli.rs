//! The real `velofcn-ingest` binary explains itself and rejects a bad config with a message naming the file.
//!
//! Being an integration test, this also makes `cargo test --workspace` build the binary that the cross-process
//! tests in `tests/` start.

use std::process::Command;

#[test]
fn help_explains_the_options() {
    let out = Command::new(env!("CARGO_BIN_EXE_velofcn-ingest"))
        .arg("--help")
        .output()
        .unwrap();
    assert!(out.status.success());
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(text.contains("--config"), "{text}");
}

#[test]
fn missing_config_is_an_error_naming_the_file() {
    let out = Command::new(env!("CARGO_BIN_EXE_velofcn-ingest"))
        .args(["--config", "/nonexistent/velofcn.toml"])
        .output()
        .unwrap();
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("/nonexistent/velofcn.toml"), "{err}");
}
