//! # velofcn-geom: the paper's geometry
//!
//! Everything here is pure, allocation-free geometry in the lidar (Velodyne) frame: x forward, y left, z up,
//! metres and radians.
//!
//! - [`Box3`]: an oriented 3D box (centre, length/width/height, yaw) and its 8 corners in one documented order,
//!   with the conversion back from (possibly noisy) corners.
//! - [`bev_iou`] and [`iou_3d`]: exact IoU of rotated boxes by convex polygon clipping.
//! - [`Projector`]: the front-view projection of eq. (1) into a [`PointMap`] of rows (elevation) x columns
//!   (azimuth), keeping the nearest point per cell and the exact x, y, z, d of each point.
//! - [`fill_targets`]: per-cell training labels and box targets from ground-truth boxes.
//! - [`encode_corners`] / [`decode_corners`]: the box encoding of eqs. (3)-(4), `c' = R^T (c - p)` with
//!   `R = Rz(theta) Ry(phi)`, and its exact inverse.
//!
//! ```
//! use velofcn_geom::{Box3, encode_box, decode_corners};
//! use nalgebra::Vector3;
//! let car = Box3::new(Vector3::new(10.0, 2.0, -0.9), 4.2, 1.8, 1.5, 0.3);
//! let p = Vector3::new(8.0, 1.5, -0.5); // a lidar point on the car
//! let code = encode_box(&p, &car);
//! let corners = decode_corners(&p, &code);
//! assert!((Box3::from_corners(&corners).center - car.center).norm() < 1e-9);
//! ```
#![warn(missing_docs)]

mod boxes;
mod encoding;
mod iou;
mod projection;
mod targets;

pub use boxes::{Box3, CORNER_ORDER, wrap_angle};
pub use encoding::{
    ENCODING_LEN, decode_corners, encode_box, encode_corners, observation_rotation,
};
pub use iou::{bev_intersection_area, bev_iou, iou_3d};
pub use projection::{
    Outside, PLANES, Plane, PointMap, PointMapRef, ProjectionStats, Projector, ProjectorConfig,
};
pub use targets::{CellLabel, TargetStats, fill_targets};

/// Errors of the geometry crate.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum GeomError {
    /// A projector setting is out of range or inconsistent with another.
    #[error("invalid projector config: field `{field}`: {reason}")]
    InvalidConfig {
        /// The offending field.
        field: &'static str,
        /// Why it was rejected.
        reason: String,
    },
    /// An output buffer does not have the size the map needs.
    #[error(
        "point map buffer has {got} floats, expected {expected} ({PLANES} planes x rows x cols)"
    )]
    BufferSize {
        /// Floats needed.
        expected: usize,
        /// Floats given.
        got: usize,
    },
}
