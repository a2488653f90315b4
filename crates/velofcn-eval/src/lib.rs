//! # velofcn-eval: KITTI-style evaluation of Car detections, and the pictures of Fig. 1
//!
//! - [`evaluate`]: AP and AOS for Car in image space (2D box IoU), bird's-eye view (rotated IoU on the ground
//!   plane) and 3D, at Easy / Moderate / Hard, 11-point AP and 40-point AP_R40, at minimum overlaps 0.7 and 0.5.
//!   The rules are a port of the official KITTI object devkit (`cpp/evaluate_object.cpp`), quirks included (see
//!   [`devkit`]), so our numbers equal the devkit's on the same files. The [`Report`] carries the ground-truth
//!   and detection counts beside each AP: on a small set AP can only move in steps of the ground-truth count.
//! - [`all_points`]: an all-points AP for small sets, beside the devkit's in every [`DifficultyResult`]: the
//!   devkit's ignore rules, greedy matching by score and R40 interpolation of the whole precision-recall curve,
//!   with no sampled score thresholds (the devkit's AP_R40 on N < 40 cars cannot exceed (N - 1) / 40).
//! - [`Object`]: one label line as the devkit reads it; [`read_objects`] parses label and result files the way
//!   the devkit's `fscanf` loop does.
//! - [`RunNames`]: the file names of a run (metrics, result files, PR curves, Fig. 1 panels), carrying the data
//!   set, its frame count and the detection stage.
//! - [`plot`]: the precision-recall curve and the four panels of Fig. 1 as PNG, with titles and legends.
//!
//! ```
//! use velofcn_eval::{evaluate, Difficulty, Kind, Metric, Object};
//! let car = Object {
//!     kind: Kind::Car, truncated: 0.0, occluded: 0, alpha: 0.1, bbox: [100.0, 150.0, 200.0, 230.0],
//!     dimensions: [1.5, 1.7, 4.0], location: [1.0, 1.7, 15.0], rotation_y: 0.2, score: 0.9,
//! };
//! // 50 frames, one car each, found perfectly: 100.
//! let frames: Vec<_> = (0..50).map(|_| (vec![car], vec![car])).collect();
//! let easy = evaluate(&frames).get(Metric::Bev, 0.7, Difficulty::Easy).unwrap().clone();
//! assert_eq!((easy.ap11, easy.ap40, easy.gt_count), (100.0, 100.0, 50));
//! // One frame: the devkit can only reach recall sample 0, so AP11 = 1/11 and AP40 = 0 (the cap).
//! let one = evaluate(&frames[..1]).get(Metric::Bev, 0.7, Difficulty::Easy).unwrap().clone();
//! assert_eq!((one.ap11, one.ap40, one.gt_count), (9.090909, 0.0, 1));
//! ```
#![warn(missing_docs)]

pub mod allpoints;
pub mod devkit;
mod kitti;
mod names;
mod object;
mod overlap;
pub mod plot;
mod read;
pub mod realism;
mod report;

pub use allpoints::{AllPoints, all_points, interpolated_precision};
pub use devkit::{Difficulty, N_SAMPLE_PTS, average_precision, get_thresholds};
pub use kitti::result_label;
pub use names::{RunNames, file_safe};
pub use object::{Kind, Object};
pub use overlap::{Criterion, Metric, image_overlap, overlap};
pub use read::{parse_object_line, read_objects};
pub use realism::{RealismError, RealismReport, measure_tree};
pub use report::{
    DifficultyResult, MIN_OVERLAPS, MetricResult, ModerateRecall, Report, evaluate, recall_samples,
};

use std::path::{Path, PathBuf};

/// Errors of the evaluator.
#[derive(Debug, thiserror::Error)]
pub enum EvalError {
    /// A file could not be read or written.
    #[error("{path}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// The cause.
        source: std::io::Error,
    },
    /// A label or result line has a field that is not a number.
    #[error("{path}:{line}: field `{field}`: cannot parse {text:?}")]
    Parse {
        /// The file.
        path: PathBuf,
        /// 1-based line number.
        line: usize,
        /// The field's name.
        field: &'static str,
        /// The text found.
        text: String,
    },
    /// The report could not be serialized.
    #[error("{path}: {source}")]
    Json {
        /// The file.
        path: PathBuf,
        /// The cause.
        source: serde_json::Error,
    },
    /// A PNG could not be encoded.
    #[error("{path}: {source}")]
    Png {
        /// The file.
        path: PathBuf,
        /// The cause.
        source: png::EncodingError,
    },
    /// A picture's inputs have inconsistent sizes.
    #[error("picture input `{what}`: expected {expected} values, got {got}")]
    Size {
        /// Which input.
        what: &'static str,
        /// Values needed.
        expected: usize,
        /// Values given.
        got: usize,
    },
}

impl EvalError {
    pub(crate) fn io(path: &Path, source: std::io::Error) -> Self {
        EvalError::Io {
            path: path.to_path_buf(),
            source,
        }
    }
}
