//! The crate's error type.

use std::path::PathBuf;

/// Errors from opening files and sockets, and from calibration files. Bad packets are not errors: they are
/// skipped and counted in [`crate::Stats`]; but a stream whose packets are of another model than the calibration
/// is ([`Error::CalibrationMismatch`]).
#[derive(Debug, thiserror::Error)]
pub enum Error {
    /// A file could not be read.
    #[error("{path}: {source}")]
    Io {
        /// the file
        path: PathBuf,
        /// the cause
        source: std::io::Error,
    },
    /// A calibration file is not valid YAML/XML, or not of the expected shape.
    #[error("{path}: calibration syntax: {message}")]
    CalibrationSyntax {
        /// the file
        path: PathBuf,
        /// the parser's message, with its line and column
        message: String,
    },
    /// A calibration field has an invalid value.
    #[error("{path}: calibration field `{field}`: {message}")]
    CalibrationField {
        /// the file
        path: PathBuf,
        /// the field
        field: String,
        /// what is wrong
        message: String,
    },
    /// A db.xml element has an invalid value.
    #[error("{path}:{line}: <{field}>: {message}")]
    CalibrationXml {
        /// the file
        path: PathBuf,
        /// 1-based line of the element
        line: u32,
        /// the element
        field: String,
        /// what is wrong
        message: String,
    },
    /// A pcap file could not be opened or read.
    #[error("{path}: pcap: {message}")]
    Pcap {
        /// the file
        path: PathBuf,
        /// the reader's message
        message: String,
    },
    /// [`crate::source::MISMATCH_LIMIT`] data packets in a row were of a model whose laser count is not the
    /// calibration's: the calibration is for another sensor.
    #[error(
        "the packets are from a {model} ({} lasers) but the calibration has {calibration_lasers} lasers: give the \
         {model}'s calibration",
        model.lasers()
    )]
    CalibrationMismatch {
        /// The packets' model (from their factory bytes).
        model: crate::packet::Model,
        /// Lasers in the calibration.
        calibration_lasers: usize,
    },
    /// A UDP socket could not be bound or read.
    #[error("udp {addr}: {source}")]
    Udp {
        /// the address
        addr: String,
        /// the cause
        source: std::io::Error,
    },
}

/// The crate's result type.
pub type Result<T, E = Error> = std::result::Result<T, E>;
