//! **Not in the paper.** Completes boxes smaller than a car along an axis that the sensor sees end-on.
//!
//! A far car seen from behind shows its rear face and little else: the network's length for it is a guess from a
//! few cells, typically a metre short, and the point fit cannot lengthen it (the points do not reach the hidden
//! end). At BEV IoU 0.7 a 4 m car boxed 3 m long is a miss. Along each of the box's axes on which the sensor lies
//! beyond one of the two faces (the faces across that axis), that face is the one the lidar saw. When the box is
//! shorter than the typical car's size on that axis, it grows to it at the other face, away from the sensor: the
//! seen face stays on the points. On an axis where the sensor lies between the two faces (a car seen broadside
//! shows both ends), both faces are in view and the size is left alone.
//!
//! It runs last, after the ranking and the heading, so it changes no score and no order: only the boxes.

use crate::error::{Result, invalid};
use serde::{Deserialize, Serialize};
use velofcn_geom::Box3;

/// The typical car's size that boxes seen end-on are completed to (the `[detect.complete]` table); 0 = off,
/// the default on both axes.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct CompleteConfig {
    /// A box shorter than this (metres), with the sensor beyond its front or rear face, grows to it at the face
    /// away from the sensor.
    pub length: f64,
    /// A box narrower than this (metres), with the sensor beyond one of its sides, grows to it at the side away
    /// from the sensor.
    pub width: f64,
}

impl CompleteConfig {
    /// Whether either axis is completed.
    pub fn enabled(&self) -> bool {
        self.length > 0.0 || self.width > 0.0
    }

    /// Checks both sizes: finite, in [0, 10] m.
    pub fn validate(&self) -> Result<()> {
        for (field, v) in [
            ("complete.length", self.length),
            ("complete.width", self.width),
        ] {
            if !(v.is_finite() && (0.0..=10.0).contains(&v)) {
                return Err(invalid(field, format!("must be in [0, 10] m, got {v}")));
            }
        }
        Ok(())
    }

    /// Completes `b` (sensor at the origin): see the module docs. The height, the vertical centre and the heading
    /// are unchanged.
    pub fn complete(&self, b: &mut Box3) {
        let (s, c) = b.yaw.sin_cos();
        // The sensor's coordinates in the box's frame: along the heading, and across it.
        let along = -(c * b.center.x + s * b.center.y);
        let across = s * b.center.x - c * b.center.y;
        let da = grow(&mut b.length, self.length, along);
        let db = grow(&mut b.width, self.width, across);
        b.center.x += c * da - s * db;
        b.center.y += s * da + c * db;
    }
}

/// Grows `size` to `to` when smaller and the sensor (at `sensor` on the axis, the box centred at 0) lies beyond
/// one face; returns the centre's move along the axis, which keeps the sensor's face in place.
fn grow(size: &mut f64, to: f64, sensor: f64) -> f64 {
    let half = *size / 2.0;
    if *size >= to || sensor.abs() <= half {
        return 0.0;
    }
    let by = to - *size;
    *size = to;
    -sensor.signum() * by / 2.0
}

#[cfg(test)]
mod tests;
