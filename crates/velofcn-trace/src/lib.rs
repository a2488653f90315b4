//! `velofcn-trace`: stage stamps, tracing setup and latency reports.
//!
//! - [`monotonic_ns`]: the CLOCK_MONOTONIC nanoseconds every stage writes into its
//!   [`velofcn_msgs::StageStamp`]; [`process_cpu_ns`] for the per-process CPU counters.
//! - [`init_tracing`]: a stderr log under `RUST_LOG`, optionally a Chrome/Perfetto trace per
//!   process (tracing-chrome).
//! - [`LatencyRecorder`]: hdrhistogram p50/p90/p99/max per stage, per transport gap and end to
//!   end from the sensor stamp, frames seen and dropped, CPU per process; the
//!   [`LatencyReport`] prints as a table and serializes to JSON.
#![warn(missing_docs)]

mod clock;
mod latency;
pub mod process;
mod setup;

pub use clock::{cpu_ns_of_pid, monotonic_ns, process_cpu_ns, since_ns};
pub use latency::{CpuRow, LatencyRecorder, LatencyReport, LatencyRow, StageCounterRow};
pub use process::{ProcessError, pin_to_cpus, stop_flag};
pub use setup::{TraceError, TraceGuard, init_tracing};
