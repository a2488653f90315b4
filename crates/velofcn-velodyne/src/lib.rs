//! Velodyne input for velofcn: packet decoding for the HDL-64E S2/S3 (the paper's sensor), HDL-32E, VLP-16 and
//! VLP-32C; calibrations from ros-drivers YAML and db.xml; one scan per turn; pcap replay and live UDP sources;
//! an HDL-64E packet encoder and pcap writer for simulated scans ([`ideal`] turns an ideal sensor's points into
//! firings; `examples/sim_pcap.rs` writes a simulated capture).
//!
//! Points are in the sensor frame used by KITTI: x forward, y left, z up, metres. Bad input (truncated,
//! foreign, wrong headers, VLS-128) is skipped and counted in [`Stats`], never a panic.
//!
//! ```no_run
//! use velofcn_velodyne::{Calibration, Pace, PcapSource, ScanSource};
//! let calib = Calibration::load("VLP16db.yaml")?;
//! let mut source = PcapSource::open("capture.pcap", &calib, Pace::Max)?;
//! while let Some(scan) = source.next_scan()? {
//!     println!("scan {}: {} points at {} ns (full turn: {})", scan.seq, scan.points.len(), scan.stamp_ns, scan.full);
//!     source.recycle(scan);
//! }
//! println!("{:?}", source.stats());
//! # Ok::<(), velofcn_velodyne::Error>(())
//! ```
//!
//! A live sensor: `UdpSource::bind("0.0.0.0:2368", &calib)`, then the same loop.
//!
//! Each scan's [`Scan::fired_at`] is when its last point was fired on the host's monotonic clock: the packets'
//! own timestamps (microseconds past the hour) unwrapped across the hour and mapped onto the host clock by
//! [`clock::SensorClock`] (a pcap replay maps them onto its replay clock).
#![warn(missing_docs)]

pub mod calib;
pub mod clock;
mod dbxml;
pub mod decode;
pub mod encode;
mod error;
pub mod ideal;
pub mod net;
pub mod packet;
pub mod scan;
pub mod source;

pub use calib::{Calibration, LaserCorrection};
pub use clock::{ClockConfig, ClockStats, SensorClock};
pub use decode::{Decoder, DecoderConfig, Interpolation};
pub use error::{Error, Result};
pub use packet::{Model, PacketError, PacketInfo, PositionPacket, ReturnMode};
pub use scan::{Point, Scan, ScanAssembler, returns};
pub use source::{
    DATA_PORT, MISMATCH_LIMIT, Pace, PcapSource, ScanBuilder, ScanSource, Stats, UdpSource,
    sensor_time_ns,
};
