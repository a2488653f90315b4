//! What the tests that start the real pipeline share: the repository root, and the folder of the `velofcn`
//! binary with the three stage binaries built beside it.

use std::path::{Path, PathBuf};
use std::process::Command;

/// The repository root.
pub fn repo() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../..")
}

/// The folder of the `velofcn` binary, where `demo` and `launch` find the stages; builds them if missing.
pub fn bin_dir() -> PathBuf {
    let dir = Path::new(env!("CARGO_BIN_EXE_velofcn"))
        .parent()
        .unwrap()
        .to_path_buf();
    let stages = ["velofcn-ingest", "velofcn-infer", "velofcn-detect"];
    if !stages.iter().all(|s| dir.join(s).exists()) {
        let status = Command::new(env!("CARGO"))
            .current_dir(repo())
            .args([
                "build",
                "-p",
                "velofcn-svc-ingest",
                "-p",
                "velofcn-svc-infer",
            ])
            .args(["-p", "velofcn-svc-detect"])
            .status()
            .unwrap();
        assert!(status.success(), "building the stages failed");
    }
    dir
}
