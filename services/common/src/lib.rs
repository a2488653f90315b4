//! `velofcn-service`: the body of the `velofcn-ingest`, `velofcn-infer` and `velofcn-detect`
//! processes (each binary's `main` is one call into here).
//!
//! Each stage is a [`Task`] with the life cycle `new(config)` / `process(input, output)` /
//! `stop`. `process` works on borrowed views (a point map, a box map, detections), not on
//! iceoryx2 types, so it is unit-tested without shared memory. One loop, [`stage::run`], runs
//! every task: it waits for the input ([`stage::Input`]), loans the outputs
//! ([`stage::Output`]), calls `process`, copies the frame header it received with its own
//! [`velofcn_msgs::StageStamp`] and [`velofcn_msgs::StageStats`] added, publishes, counts what it
//! drops and why, and cleans up after dead nodes.
//!
//! | task | input | output |
//! |---|---|---|
//! | [`ingest::Ingest`] | a scan from a [`velofcn_source::Source`], paced | `velofcn/point_map` |
//! | [`infer::Infer`] | the newest `velofcn/point_map` | `velofcn/box_map` |
//! | [`detect::Detect`] | `velofcn/box_map` joined with its point map by sequence number | `velofcn/detections`, `velofcn/tracks` |
#![warn(missing_docs)]

pub mod credit;
pub mod detect;
pub mod infer;
pub mod ingest;
pub mod ports;
pub mod prewarm;
pub mod runtime;
pub mod stage;

pub use stage::{Task, Verdict};
