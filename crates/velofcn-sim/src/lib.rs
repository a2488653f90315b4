//! # velofcn-sim: synthetic Velodyne HDL-64E scans with ground truth
//!
//! So that velofcn runs, trains and is tested without a dataset. A [`Simulator`] builds a street scene (a gently
//! sloped, undulating ground with a road; cars, vans, trucks, pedestrians and cyclists; poles, trees and bushes,
//! buildings and walls), then casts the 64 lasers of an HDL-64E at the 10 Hz azimuth step from 1.73 m above the
//! ground ([`raycast`]). Occlusion is the ray casting's own: each ray keeps its nearest hit. Returns get range
//! noise, random dropout and a signal model (reflectance, incidence and range) that loses dark, grazing or far
//! surfaces; foliage lets most pulses through, and a car's glass returns few, its seats some of the rest, and its
//! cabin loses the others (its windows are mostly holes, as in real scans).
//!
//! Ground truth is written the KITTI way ([`labels`]): only objects in the left camera's image get a line, with
//! truncation, occlusion (from the fraction of the object's rays that see it first) and the clipped 2D box;
//! tiny or far ones become DontCare. [`write_tree`] writes `training/{velodyne,label_2,calib}`.
//!
//! The same seed gives the same bytes: frame `i` of a [`Simulator`] depends only on `(seed, i)`.
//! [`Simulator::sequence`] gives 10 Hz sequences in which vehicles move with constant speed and turn rate, with
//! ground-truth track ids.
//!
//! ```
//! use velofcn_sim::{SimConfig, Simulator};
//! let mut sim = Simulator::new(SimConfig::default(), 7).unwrap();
//! let frame = sim.frame(0);
//! assert!(frame.points.len() > 50_000);
//! assert_eq!(frame, sim.frame(0));
//! ```
#![warn(missing_docs)]

mod bodies;
mod calibrations;
pub mod config;
mod error;
pub mod ground;
pub mod labels;
pub mod lasers;
pub mod objects;
pub mod raycast;
pub mod realism;
pub mod scene;
pub mod shape;
mod sim;
pub mod street;
mod tree;
pub mod world;

pub use config::{
    EgoBody, HDL64E_ELEVATIONS_DEG, LabelConfig, SceneConfig, SensorConfig, SimConfig,
};
pub use error::SimError;
pub use raycast::{Caster, RayStats};
pub use scene::{Scene, SimObject};
pub use sim::{FRAME_PERIOD_S, SequenceSim, SimFrame, Simulator};
pub use tree::{TRACKS_DIR, TREE_DIRS, tracks_text, write_frame, write_sequence_tree, write_tree};
