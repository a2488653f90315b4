//! The Python environment of the consumer tests: a venv with the PyPI packages of the consumers in
//! `crates/velofcn-msgs/examples/python/`, pinned to the versions the Rust side links.
//!
//! The venv is `target/consumer-venv` (or `$VELOFCN_CONSUMER_VENV`), created and filled on first use and
//! reused after; a file lock beside it keeps concurrent test binaries from installing at once. When it
//! cannot be had (no `python3`, no network to PyPI), [`consumer_python`] says why: a test then skips,
//! unless `CI=true`, where it must fail.

use std::fs::File;
use std::path::PathBuf;
use std::process::Command;

use anyhow::{Context, Result, bail};

use crate::root;

/// The consumers' PyPI packages, each pinned to the version of its Rust crate in `Cargo.lock`
/// (iceoryx2 0.10.0, zenoh 1.10.2).
pub const CONSUMER_PACKAGES: &[&str] = &["iceoryx2==0.10.0", "eclipse-zenoh==1.10.2"];

/// The modules that must import for the venv to be ready.
const IMPORTS: &str = "import iceoryx2, zenoh";

/// Whether a test that cannot run must fail (`CI=true`) rather than skip.
pub fn required() -> bool {
    std::env::var("CI").is_ok_and(|v| v == "true" || v == "1")
}

/// The venv's `python`, with [`CONSUMER_PACKAGES`] installed; `Ok(None)` when it cannot be had outside
/// CI (the reason is printed, and the caller skips); an error naming the failed step under `CI=true`.
pub fn consumer_python() -> Result<Option<PathBuf>> {
    match prepare() {
        Ok(py) => Ok(Some(py)),
        Err(e) if !required() => {
            eprintln!(
                "consumer venv unavailable, test skipped (CI=true makes this a failure): {e:#}"
            );
            Ok(None)
        }
        Err(e) => Err(e),
    }
}

fn prepare() -> Result<PathBuf> {
    let venv = std::env::var_os("VELOFCN_CONSUMER_VENV")
        .map(PathBuf::from)
        .unwrap_or_else(|| root().join("target/consumer-venv"));
    let py = venv.join("bin/python");
    if imports_ok(&py) {
        return Ok(py);
    }
    if let Some(parent) = venv.parent() {
        std::fs::create_dir_all(parent)
            .with_context(|| format!("creating {}", parent.display()))?;
    }
    let lock_path = venv.with_extension("lock");
    let lock =
        File::create(&lock_path).with_context(|| format!("creating {}", lock_path.display()))?;
    lock.lock()
        .with_context(|| format!("locking {}", lock_path.display()))?;
    // Another test binary may have finished the venv while this one waited.
    if imports_ok(&py) {
        return Ok(py);
    }
    if !py.is_file() {
        run(Command::new("python3").args(["-m", "venv"]).arg(&venv))
            .with_context(|| format!("python3 -m venv {}", venv.display()))?;
    }
    run(Command::new(&py)
        .args(["-m", "pip", "install", "-q", "--disable-pip-version-check"])
        .args(CONSUMER_PACKAGES))
    .with_context(|| format!("pip install {}", CONSUMER_PACKAGES.join(" ")))?;
    if !imports_ok(&py) {
        bail!("{} cannot `{IMPORTS}` after installing", py.display());
    }
    Ok(py)
}

fn imports_ok(py: &std::path::Path) -> bool {
    py.is_file()
        && Command::new(py)
            .args(["-c", IMPORTS])
            .output()
            .is_ok_and(|o| o.status.success())
}

fn run(cmd: &mut Command) -> Result<()> {
    let out = cmd.output().context("could not start it")?;
    if !out.status.success() {
        bail!(
            "{}: {}",
            out.status,
            String::from_utf8_lossy(&out.stderr).trim()
        );
    }
    Ok(())
}
