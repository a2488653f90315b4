//! The crate's error type.

use std::path::PathBuf;

/// Errors of training: bad configs, data that cannot be read, checkpoints that do not match.
#[derive(Debug, thiserror::Error)]
pub enum TrainError {
    /// A config value is out of range or inconsistent.
    #[error("invalid training config: field `{field}`: {reason}")]
    Config {
        /// The offending field.
        field: &'static str,
        /// Why it was rejected.
        reason: String,
    },
    /// A geometry call failed (buffer sizes, projector config).
    #[error(transparent)]
    Geom(#[from] velofcn_geom::GeomError),
    /// The network engine failed (shapes, configs, weight files).
    #[error(transparent)]
    Fcn(#[from] velofcn_fcn::Error),
    /// Reading the KITTI dataset failed.
    #[error(transparent)]
    Kitti(#[from] velofcn_kitti::KittiError),
    /// The detector of the validation AP.
    #[error(transparent)]
    Detect(#[from] velofcn_detector::DetectError),
    /// A buffer given to the loss has the wrong length.
    #[error("loss buffer `{what}` has {got} values, expected {expected}")]
    Shape {
        /// Which buffer.
        what: &'static str,
        /// Values expected.
        expected: usize,
        /// Values given.
        got: usize,
    },
    /// A file could not be read or written.
    #[error("{path}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// The OS error.
        source: std::io::Error,
    },
    /// A checkpoint's JSON or optimizer state is malformed or does not match the model.
    #[error("checkpoint {path}: {reason}")]
    Checkpoint {
        /// The file.
        path: PathBuf,
        /// What is wrong.
        reason: String,
    },
    /// The data source holds no frame to train or validate on.
    #[error("no frames: {0}")]
    NoData(String),
}

/// Result with [`TrainError`].
pub type Result<T, E = TrainError> = std::result::Result<T, E>;

/// The first of `fields` that is negative or not finite, as a config error naming its key.
pub(crate) fn check_non_negative(fields: &[(&'static str, f64)]) -> Result<()> {
    for &(field, v) in fields {
        if !(v.is_finite() && v >= 0.0) {
            return Err(TrainError::Config {
                field,
                reason: format!("must be >= 0, got {v}"),
            });
        }
    }
    Ok(())
}
