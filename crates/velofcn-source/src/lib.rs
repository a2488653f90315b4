//! `velofcn-source`: where ingest's scans come from. One [`Source`] per run, opened from the
//! `[source]` table of the pipeline config ([`SourceConfig`]): the simulator as a 10 Hz
//! sequence, a KITTI tree replayed in order, a Velodyne pcap capture, or a live Velodyne sensor
//! on a UDP socket. Each gives one whole scan at a time as `[x, y, z, intensity]` points in the
//! lidar frame (metres, intensity in 0..1), in a buffer reused from scan to scan.
//!
//! ```
//! use velofcn_source::{Next, Source, SourceConfig};
//! let mut source = Source::open(&SourceConfig::default()).unwrap(); // the simulator
//! let Next::Scan(points) = source.next(0).unwrap() else { unreachable!() };
//! assert!(points.len() > 10_000);
//! ```
#![warn(missing_docs)]

mod config;
mod source;

pub use config::{PcapPace, SourceConfig, SourceKind};
pub use source::{Next, Source};

/// Why a source could not be opened or read.
#[derive(Debug, thiserror::Error)]
pub enum SourceError {
    /// The config lacks a setting this kind of source needs.
    #[error("[source] kind = {kind}: {needs}")]
    Missing {
        /// The source kind.
        kind: &'static str,
        /// What is missing, naming the key and the flag.
        needs: &'static str,
    },
    /// A KITTI tree holds no scan.
    #[error("{0}: no velodyne scans")]
    Empty(std::path::PathBuf),
    /// The simulator refused its config.
    #[error(transparent)]
    Sim(#[from] velofcn_sim::SimError),
    /// A KITTI file could not be read.
    #[error(transparent)]
    Kitti(#[from] velofcn_kitti::KittiError),
    /// A Velodyne capture, socket or calibration failed.
    #[error(transparent)]
    Velodyne(#[from] velofcn_velodyne::Error),
}
