//! Training targets from ground truth: the per-cell objectness label and the 24-d box target of eq. (4).
//!
//! This is the one label maker of the project: training uses it for its loss, and the detection tests use it as a
//! "perfect network" (its output fed to the decoder and NMS must give back the ground truth).

use crate::{Box3, ENCODING_LEN, GeomError, Plane, PointMapRef, encode_box};

/// The objectness label of one map cell (paper, "Training Phase").
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
#[repr(u8)]
pub enum CellLabel {
    /// No point in the cell: no loss.
    #[default]
    Empty = 0,
    /// A point outside every vehicle box: label 0.
    Background = 1,
    /// A point inside a positive (Car) box: label 1, with a box target.
    Vehicle = 2,
    /// A point inside an ignored (Van, Truck) box: no loss.
    Ignore = 3,
}

/// Counts of one target map.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct TargetStats {
    /// Cells labelled [`CellLabel::Vehicle`].
    pub vehicle: usize,
    /// Cells labelled [`CellLabel::Background`].
    pub background: usize,
    /// Cells labelled [`CellLabel::Ignore`].
    pub ignored: usize,
}

/// Fills the targets of one point map.
///
/// - `labels[k]` gets the [`CellLabel`] of cell `k` (`rows x cols`).
/// - `boxes` is `24 x rows x cols` (plane-major, like the network's box map): for a vehicle cell, the encoding of
///   its box relative to the cell's point (eqs. 3-4), with the box's heading taken as
///   [`Box3::canonical_for_view`] gives it (front and rear are one target); 0 elsewhere.
/// - `owner[k]` gets the index into `positives` of the box a vehicle cell belongs to, or `u32::MAX`.
///
/// A point inside several positive boxes belongs to the first. Ignored boxes win over positives, as the paper
/// keeps confusing classes out of the loss. Allocates nothing.
pub fn fill_targets(
    map: PointMapRef<'_>,
    positives: &[Box3],
    ignored: &[Box3],
    labels: &mut [CellLabel],
    boxes: &mut [f32],
    owner: &mut [u32],
) -> Result<TargetStats, GeomError> {
    let n = map.rows() * map.cols();
    for (len, expected) in [
        (labels.len(), n),
        (boxes.len(), ENCODING_LEN * n),
        (owner.len(), n),
    ] {
        if len != expected {
            return Err(GeomError::BufferSize { expected, got: len });
        }
    }
    boxes.fill(0.0);
    let mask = map.plane(Plane::Mask);
    let mut st = TargetStats::default();
    for k in 0..n {
        owner[k] = u32::MAX;
        if mask[k] == 0.0 {
            labels[k] = CellLabel::Empty;
            continue;
        }
        let p = map.point(k);
        if ignored.iter().any(|b| b.contains(&p, 0.0)) {
            labels[k] = CellLabel::Ignore;
            st.ignored += 1;
        } else if let Some(i) = positives.iter().position(|b| b.contains(&p, 0.0)) {
            labels[k] = CellLabel::Vehicle;
            owner[k] = i as u32;
            st.vehicle += 1;
            for (j, v) in encode_box(&p, &positives[i].canonical_for_view())
                .iter()
                .enumerate()
            {
                boxes[j * n + k] = *v as f32;
            }
        } else {
            labels[k] = CellLabel::Background;
            st.background += 1;
        }
    }
    Ok(st)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::{Projector, ProjectorConfig, decode_corners};
    use nalgebra::Vector3;

    #[test]
    fn labels_follow_the_boxes() {
        let proj = Projector::new(ProjectorConfig::default()).unwrap();
        let car = Box3::new(Vector3::new(15.0, 0.0, -0.9), 4.0, 1.8, 1.5, 0.2);
        let van = Box3::new(Vector3::new(15.0, 8.0, -0.7), 5.0, 2.0, 2.0, 0.0);
        // A grid of points on the boxes' near faces and on the ground.
        let mut pts = Vec::new();
        for i in 0..40 {
            for j in 0..10 {
                let y = -1.0 + i as f32 * 0.25;
                let z = -1.6 + j as f32 * 0.12;
                pts.push([13.05, y, z, 0.3]);
            }
        }
        let (map, _) = proj.project(&pts);
        let n = 64 * 512;
        let mut labels = vec![CellLabel::Empty; n];
        let mut boxes = vec![0.0; 24 * n];
        let mut owner = vec![0; n];
        let st = fill_targets(
            map.view(),
            &[car],
            &[van],
            &mut labels,
            &mut boxes,
            &mut owner,
        )
        .unwrap();
        assert!(
            st.vehicle > 0 && st.background > 0 && st.ignored > 0,
            "{st:?}"
        );
        let v = map.view();
        for k in 0..n {
            let p = v.point(k);
            match labels[k] {
                CellLabel::Empty => assert!(!v.is_valid(k)),
                CellLabel::Vehicle => {
                    assert!(car.contains(&p, 0.0));
                    assert_eq!(owner[k], 0);
                    let code: [f64; 24] = std::array::from_fn(|j| boxes[j * n + k] as f64);
                    let fit = Box3::from_corners(&decode_corners(&p, &code));
                    assert!((fit.center - car.center).norm() < 1e-4);
                }
                CellLabel::Ignore => assert!(van.contains(&p, 0.0)),
                CellLabel::Background => assert!(!car.contains(&p, 0.0) && !van.contains(&p, 0.0)),
            }
        }
    }

    #[test]
    fn wrong_sizes_are_errors() {
        let map = crate::PointMap::zeros(2, 3);
        let mut labels = vec![CellLabel::Empty; 5];
        let r = fill_targets(
            map.view(),
            &[],
            &[],
            &mut labels,
            &mut [0.0; 144],
            &mut [0; 6],
        );
        assert!(matches!(
            r,
            Err(GeomError::BufferSize {
                expected: 6,
                got: 5
            })
        ));
    }
}
