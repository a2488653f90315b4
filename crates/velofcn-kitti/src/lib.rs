//! # velofcn-kitti: KITTI object benchmark files
//!
//! Readers and writers for the three file kinds of a KITTI object `training/` tree, and the conversions between
//! KITTI's camera-frame labels and velofcn's lidar-frame [`velofcn_geom::Box3`]:
//!
//! - [`read_velodyne`] / [`write_velodyne`]: `velodyne/NNNNNN.bin`, float32 `(x, y, z, reflectance)` records;
//!   `points = bytes / 16`, any other size is a [`KittiError::TruncatedScan`].
//! - [`read_labels`] / [`write_labels`] / [`Label::to_line`]: `label_2` lines, 15 columns for ground truth, 16 (with
//!   the score) for result files that the official devkit reads.
//! - [`Calib`]: `calib/NNNNNN.txt` (P0-P3, R0_rect, Tr_velo_to_cam, Tr_imu_to_velo), with
//!   [`Calib::label_to_box`], [`Calib::box_to_label_fields`] and [`Calib::project_box_to_image`].
//! - [`Dataset`]: the listing of a tree, frame by frame.
//!
//! Every error names the file, and for text files the line and the field. Nothing here panics on file input.
//!
//! ```
//! use velofcn_kitti::{Calib, Label, ObjectType, parse_label_line, KITTI_IMAGE_SIZE};
//! use std::path::Path;
//! let line = "Car 0.00 0 1.74 741.18 168.83 792.25 208.43 1.70 1.63 4.08 7.24 1.55 33.20 1.95";
//! let label = parse_label_line(line, Path::new("label_2/000008.txt"), 5).unwrap();
//! assert_eq!(label.kind, ObjectType::Car);
//! assert_eq!(label.to_line(), line);
//! let calib = Calib::kitti_like();
//! let car = calib.label_to_box(&label); // lidar frame: about 33 m ahead, 7 m to the right
//! assert!((car.center.x - 33.5).abs() < 1.0 && (car.center.y + 7.2).abs() < 0.5);
//! let bbox = calib.project_box_to_image(&car, KITTI_IMAGE_SIZE).unwrap();
//! assert!((bbox[0] - 741.18).abs() < 10.0);
//! ```
#![warn(missing_docs)]

mod calib;
mod dataset;
mod error;
mod frames;
mod label;
mod velodyne;

pub use calib::Calib;
pub use dataset::{Dataset, Frame};
pub use error::{KittiError, Result};
pub use frames::NEAR_PLANE_M;
pub use label::{
    LABEL_FIELDS, Label, ObjectType, UnknownObjectType, parse_label_line, parse_labels,
    read_labels, write_labels,
};
pub use velodyne::{
    POINT_BYTES, parse_velodyne, read_velodyne, velodyne_bytes, velodyne_scans, write_velodyne,
};

/// The usual size of KITTI's left colour image, `(width, height)` pixels (frames vary by a few pixels).
pub const KITTI_IMAGE_SIZE: (u32, u32) = (1242, 375);
