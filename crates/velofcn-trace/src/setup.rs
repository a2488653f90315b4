//! tracing setup: a stderr log filtered by `RUST_LOG`, and an optional Chrome/Perfetto trace.

use std::path::{Path, PathBuf};

use tracing_subscriber::prelude::*;
use tracing_subscriber::{EnvFilter, fmt};

/// Keep alive until the process exits: dropping it flushes the Chrome trace file.
#[must_use = "dropping the guard ends the Chrome trace"]
pub struct TraceGuard {
    _chrome: Option<tracing_chrome::FlushGuard>,
    /// Where the Chrome trace is written, if any.
    pub chrome_path: Option<PathBuf>,
}

impl std::fmt::Debug for TraceGuard {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("TraceGuard")
            .field("chrome_path", &self.chrome_path)
            .finish()
    }
}

/// Errors of tracing setup.
#[derive(Debug, thiserror::Error)]
pub enum TraceError {
    /// The trace directory could not be created.
    #[error("cannot create trace directory {path}: {source}")]
    Dir {
        /// The directory.
        path: PathBuf,
        /// The OS error.
        source: std::io::Error,
    },
    /// A global subscriber was already installed.
    #[error("tracing already initialised: {0}")]
    AlreadySet(String),
}

/// Installs the global subscriber for process `service`: a compact stderr log whose filter
/// comes from `RUST_LOG` (default `info`), and, when `chrome_dir` is given, a Chrome trace
/// `<chrome_dir>/<service>-<pid>.json` with every span (open it in Perfetto or
/// chrome://tracing; the files of all processes share CLOCK_MONOTONIC-based timestamps only
/// within each file, so look at one process's path per file, correlated by the `seq` field).
pub fn init_tracing(service: &str, chrome_dir: Option<&Path>) -> Result<TraceGuard, TraceError> {
    let filter = EnvFilter::try_from_default_env().unwrap_or_else(|_| EnvFilter::new("info"));
    let log = fmt::layer()
        .with_writer(std::io::stderr)
        .with_target(false)
        .compact();
    let (chrome, guard, path) = match chrome_dir {
        Some(dir) => {
            std::fs::create_dir_all(dir).map_err(|source| TraceError::Dir {
                path: dir.to_path_buf(),
                source,
            })?;
            let path = dir.join(format!("{service}-{}.json", std::process::id()));
            let (layer, guard) = tracing_chrome::ChromeLayerBuilder::new()
                .file(&path)
                .include_args(true)
                .build();
            (Some(layer), Some(guard), Some(path))
        }
        None => (None, None, None),
    };
    tracing_subscriber::registry()
        .with(filter)
        .with(log)
        .with(chrome)
        .try_init()
        .map_err(|e| TraceError::AlreadySet(e.to_string()))?;
    Ok(TraceGuard {
        _chrome: guard,
        chrome_path: path,
    })
}
