//! `velofcn-service`: the body of the `velofcn-ingest`, `velofcn-infer` and `velofcn-detect`
//! processes (each binary's `main` is one call into here), and the pipeline config they share
//! with the `velofcn` launcher.
//!
//! Each stage: receives its input in place from shared memory (or reads a scan), stamps
//! `start_ns`, works, writes its output in place into a loaned sample, copies the frame
//! header it received with its own [`velofcn_msgs::StageStamp`] and
//! [`velofcn_msgs::StageStats`] added, stamps `end_ns`, and publishes.
#![warn(missing_docs)]

pub mod config;
pub mod detect;
pub mod infer;
pub mod ingest;
pub mod runtime;

pub use config::{PipelineConfig, RestartPolicy, SourceKind};
