//! The crate's error type.

/// Errors of the detection stage.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum DetectError {
    /// A map handed to [`crate::Detector::detect`] does not have the size its shape implies.
    #[error(
        "{map} has {got} floats, expected {expected} ({planes} planes x {rows} rows x {cols} cols)"
    )]
    Shape {
        /// Which input: `point_map`, `objectness` or `boxes`.
        map: &'static str,
        /// Planes the map must have.
        planes: usize,
        /// Rows given.
        rows: usize,
        /// Columns given.
        cols: usize,
        /// Floats needed.
        expected: usize,
        /// Floats given.
        got: usize,
    },
    /// `rows x cols` is zero in one dimension only, or overflows.
    #[error("map shape {rows} x {cols} is not usable: {reason}")]
    BadDimensions {
        /// Rows given.
        rows: usize,
        /// Columns given.
        cols: usize,
        /// Why it was rejected.
        reason: &'static str,
    },
    /// A setting of [`crate::DetectConfig`] or [`crate::TrackerConfig`] is out of range.
    #[error("invalid config: field `{field}`: {reason}")]
    InvalidConfig {
        /// The offending field.
        field: &'static str,
        /// Why it was rejected.
        reason: String,
    },
}

/// The crate's result type.
pub type Result<T> = std::result::Result<T, DetectError>;

pub(crate) fn invalid(field: &'static str, reason: impl Into<String>) -> DetectError {
    DetectError::InvalidConfig {
        field,
        reason: reason.into(),
    }
}
