//! The crate's error type.

/// Every failure of this crate: configuration, shapes, weights files.
#[derive(Debug, thiserror::Error)]
pub enum Error {
    /// The configuration is inconsistent (a zero width, a stride of 0, a layer whose output size does not
    /// match the skip connection it is concatenated with, ...).
    #[error("invalid config: {0}")]
    Config(String),
    /// A buffer handed to the engine has the wrong length for the shape the context was built for.
    #[error("shape mismatch for {what}: expected {expected} values, got {got}")]
    Shape {
        /// Which buffer (`input`, `grad_obj_logits`, ...).
        what: &'static str,
        /// Expected number of f32 values.
        expected: usize,
        /// Number of f32 values received.
        got: usize,
    },
    /// A model and a context (or gradients) were built for different configs.
    #[error("config mismatch: {0}")]
    ConfigMismatch(&'static str),
    /// A tensor expected by the config is absent from the weights file.
    #[error("weights: tensor `{0}` is missing")]
    MissingTensor(String),
    /// A tensor in the weights file is not part of the config.
    #[error("weights: unexpected tensor `{0}`")]
    UnexpectedTensor(String),
    /// A tensor has the wrong shape or dtype.
    #[error("weights: tensor `{name}` has shape {got:?} ({dtype}), expected {expected:?} (F32)")]
    TensorShape {
        /// Tensor name, e.g. `conv2.weight`.
        name: String,
        /// Shape the config implies.
        expected: Vec<usize>,
        /// Shape found in the file.
        got: Vec<usize>,
        /// Dtype found in the file.
        dtype: String,
    },
    /// The safetensors header or data is truncated or corrupt.
    #[error("weights: corrupt safetensors data: {0}")]
    Safetensors(#[from] safetensors::SafeTensorError),
    /// The safetensors metadata has no `config` entry or it is not a valid [`crate::FcnConfig`].
    #[error("weights: bad config metadata: {0}")]
    Metadata(String),
    /// Reading or writing a weights file failed.
    #[error("weights file {path}: {source}")]
    Io {
        /// The file.
        path: std::path::PathBuf,
        /// The OS error.
        source: std::io::Error,
    },
}

/// Result with this crate's [`Error`].
pub type Result<T, E = Error> = std::result::Result<T, E>;

/// [`Error::Shape`] for the first `(what, expected, got)` whose lengths differ.
pub(crate) fn check_lens(lens: &[(&'static str, usize, usize)]) -> Result<()> {
    match lens.iter().find(|(_, expected, got)| got != expected) {
        Some(&(what, expected, got)) => Err(Error::Shape {
            what,
            expected,
            got,
        }),
        None => Ok(()),
    }
}
