//! The crate's error type.

use std::path::PathBuf;

/// What can go wrong building a simulator or writing its output.
#[derive(Debug, thiserror::Error)]
pub enum SimError {
    /// A setting is out of range.
    #[error("invalid simulator config: field `{field}`: {reason}")]
    InvalidConfig {
        /// The offending field.
        field: &'static str,
        /// Why it was rejected.
        reason: String,
    },
    /// Creating an output directory or file failed.
    #[error("{path}: {source}")]
    Io {
        /// The path being created.
        path: PathBuf,
        /// The underlying error.
        source: std::io::Error,
    },
    /// Writing a KITTI file failed.
    #[error(transparent)]
    Kitti(#[from] velofcn_kitti::KittiError),
}
