//! The crate's error type.

use std::path::{Path, PathBuf};

/// Everything that can go wrong reading or writing KITTI files. Every variant names the file; parse errors also
/// name the line (1-based) and the field.
#[derive(Debug, thiserror::Error)]
pub enum KittiError {
    /// The file or directory does not exist.
    #[error("{path}: no such file or directory")]
    Missing {
        /// The missing path.
        path: PathBuf,
    },
    /// Any other I/O failure.
    #[error("{path}: {source}")]
    Io {
        /// The file being read or written.
        path: PathBuf,
        /// The underlying error.
        source: std::io::Error,
    },
    /// A velodyne scan whose size is not a whole number of 16-byte `(x, y, z, reflectance)` records.
    #[error("{path}: {len} bytes is not a multiple of 16 (truncated or corrupt velodyne scan)")]
    TruncatedScan {
        /// The scan file.
        path: PathBuf,
        /// Its size in bytes.
        len: u64,
    },
    /// A malformed field in a label, calib or id-list file.
    #[error("{path}:{line}: field `{field}`: {reason}")]
    Parse {
        /// The text file.
        path: PathBuf,
        /// 1-based line number.
        line: usize,
        /// The field's name (`"truncated"`, `"P2[5]"`, ...).
        field: String,
        /// What is wrong with it.
        reason: String,
    },
    /// A calib file without one of the required matrices.
    #[error("{path}: missing calibration matrix `{key}`")]
    MissingKey {
        /// The calib file.
        path: PathBuf,
        /// The missing key (`"P2"`, `"R0_rect"`, ...).
        key: &'static str,
    },
    /// A directory that is not laid out as a KITTI `training/` (or `testing/`) tree.
    #[error("{path}: not a KITTI tree: {reason}")]
    NotADataset {
        /// The directory.
        path: PathBuf,
        /// What is missing.
        reason: String,
    },
    /// A frame id that the dataset does not have.
    #[error("{path}: no frame with id `{id}`")]
    UnknownFrame {
        /// The dataset's root.
        path: PathBuf,
        /// The id asked for.
        id: String,
    },
}

/// The crate's result type.
pub type Result<T> = std::result::Result<T, KittiError>;

impl KittiError {
    /// Wraps an I/O error, turning "not found" into [`KittiError::Missing`].
    pub fn io(path: &Path, source: std::io::Error) -> Self {
        if source.kind() == std::io::ErrorKind::NotFound {
            Self::Missing {
                path: path.to_path_buf(),
            }
        } else {
            Self::Io {
                path: path.to_path_buf(),
                source,
            }
        }
    }

    /// A parse error at `path:line` in `field`.
    pub fn parse(
        path: &Path,
        line: usize,
        field: impl Into<String>,
        reason: impl Into<String>,
    ) -> Self {
        Self::Parse {
            path: path.to_path_buf(),
            line,
            field: field.into(),
            reason: reason.into(),
        }
    }

    /// The file or directory the error is about.
    pub fn path(&self) -> &Path {
        match self {
            Self::Missing { path }
            | Self::Io { path, .. }
            | Self::TruncatedScan { path, .. }
            | Self::Parse { path, .. }
            | Self::MissingKey { path, .. }
            | Self::NotADataset { path, .. }
            | Self::UnknownFrame { path, .. } => path,
        }
    }
}

/// Reads a whole text file.
pub(crate) fn read_text(path: &Path) -> Result<String> {
    std::fs::read_to_string(path).map_err(|e| KittiError::io(path, e))
}

/// Writes a whole file.
pub(crate) fn write_file(path: &Path, bytes: &[u8]) -> Result<()> {
    std::fs::write(path, bytes).map_err(|e| KittiError::io(path, e))
}
