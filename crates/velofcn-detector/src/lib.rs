//! # velofcn-detector: from the network's maps to boxes and tracks
//!
//! The paper's "Testing Phase", then a tracker for consumers:
//!
//! 1. **Candidates.** Every valid cell of the point map whose vehicle probability (objectness channel 1) beats
//!    the background gives a [`Candidate`]: its 24 box-map values are decoded with the cell's exact point by the
//!    inverse of eq. (3) ([`velofcn_geom::decode_corners`]) into 8 corners, the 24-d vector `b_p`.
//! 2. **NMS.** Each candidate is scored by the number of candidates within `delta` in that 24-d space, counted
//!    exactly with a spatial index ([`index`]); boxes are picked from high score to low; each pick removes the
//!    candidates of all points inside its box; candidates scoring below 5 are outliers. A pick's box is fitted
//!    to its corners by [`velofcn_geom::Box3::from_corners`] (mean centre, heading voted by the 8 edges, mean edge
//!    lengths).
//! 3. **Point fit** (not in the paper; `[detect.fit]`, off by default). Each detection's heading, size and
//!    sensor-facing faces are refitted to the scan's points inside it ([`PointFitConfig`]); with
//!    `before_removal` each NMS pick is fitted before it removes the candidates inside it.
//!    Then, optionally (`[detect.size_gate]`), boxes without a car's length and width are dropped ([`SizeGate`]);
//!    with `quarter_turn` a fit the gate would drop for its width is first tried again from its box turned by
//!    90 degrees.
//!    Then, optionally (`[detect.rank]`), detections are rescored by the purity of their box and overlapping
//!    ones dropped ([`RankConfig`]). Last, each score is mapped to a calibrated confidence in [0, 1]
//!    (`[detect.confidence]`, [`ConfidenceConfig`]). The front/rear head's vote picks each heading, helped by the
//!    shape of the car's near end (`[detect.profile]`, [`ProfileConfig`]). Optionally (`[detect.complete]`,
//!    [`CompleteConfig`]), a box shorter or narrower than a car on an axis the sensor sees end-on grows to a car's
//!    size at its hidden face.
//! 4. **Tracking.** [`Tracker`] follows AB3DMOT: a constant-velocity Kalman filter on
//!    `(x, y, z, yaw, l, w, h)` with velocities, Hungarian assignment (pathfinding's `kuhn_munkres`) on BEV IoU
//!    or centre distance with a gate, birth after `min_hits`, death after `max_age`, stable ids.
//!
//! ```
//! use velofcn_detector::{DetectConfig, Detector};
//! use velofcn_geom::PointMapRef;
//! let mut det = Detector::new(DetectConfig::default()).unwrap();
//! let (rows, cols) = (4, 8);
//! let n = rows * cols;
//! let data = vec![0.0f32; 6 * n]; // no points
//! let points = PointMapRef::new(rows, cols, &data).unwrap();
//! let objectness = vec![0.5f32; 2 * n];
//! let boxes = vec![0.0f32; 24 * n];
//! assert!(det.detect(points, &objectness, &boxes).unwrap().is_empty());
//! assert!(det.detect(points, &objectness[..n], &boxes).is_err());
//! ```
#![warn(missing_docs)]

mod complete;
mod confidence;
mod config;
mod detector;
mod error;
mod fit;
mod grid;
mod heading;
pub mod index;
mod inside;
mod rank;
mod score_order;
mod tracker;
mod types;

pub use complete::CompleteConfig;
pub use confidence::{ConfidenceConfig, F1Gate, MAX_KNOTS, TableError, f1_gate};
pub use config::{DetectConfig, Refine, SizeGate};
pub use detector::Detector;
pub use error::{DetectError, Result};
pub use fit::PointFitConfig;
pub use heading::ProfileConfig;
pub use rank::RankConfig;
pub use tracker::{Association, Track, Tracker, TrackerConfig, TrackerStats};
pub use types::{Candidate, DetectStats, Detection, DetectionClass};
