//! **Not in the paper.** A detection's heading from the network's front/rear head: the box targets take each
//! car's heading up to a half-turn ([`velofcn_geom::Box3::canonical_for_view`]), and the head's two planes say which of the two
//! the car faces.

use crate::Detection;
use velofcn_geom::wrap_angle;

/// Turns a detection whose `heading_confidence` holds its support's mean flip probability `f` to the canonical
/// heading of its box ([`velofcn_geom::Box3::canonical_for_view`]) or its half-turn, whichever the vote favours (ties keep the
/// canonical one), and sets the confidence to `max(f, 1 - f)`.
pub(crate) fn resolve_heading(d: &mut Detection) {
    let f = f64::from(d.heading_confidence);
    let canonical = d.bbox.canonical_for_view().yaw;
    let (yaw, confidence) = if f > 0.5 {
        (wrap_angle(canonical + std::f64::consts::PI), f)
    } else {
        (canonical, 1.0 - f)
    };
    d.bbox.yaw = yaw;
    d.heading_confidence = confidence as f32;
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::DetectionClass;
    use nalgebra::Vector3;
    use velofcn_geom::Box3;

    fn det(yaw: f64, flip: f32) -> Detection {
        Detection {
            bbox: Box3::new(Vector3::new(10.0, 2.0, -0.9), 4.0, 1.8, 1.5, yaw),
            score: 1.0,
            count: 1,
            objectness: 1.0,
            num_points: 1,
            heading_confidence: flip,
            confidence: 0.5,
            class: DetectionClass::Vehicle,
        }
    }

    #[test]
    fn the_vote_picks_the_canonical_heading_or_its_half_turn() {
        let pi = std::f64::consts::PI;
        // A car seen ahead, its length along the view (relative heading 0 or pi): canonical is the one within
        // [-pi/4, 3pi/4) of the view direction, whichever way the box came in.
        let view = 2.0f64.atan2(10.0);
        for yaw_in in [view, view + pi, view - pi] {
            let mut keep = det(yaw_in, 0.2);
            resolve_heading(&mut keep);
            assert!(
                wrap_angle(keep.bbox.yaw - view).abs() < 1e-9,
                "{}",
                keep.bbox.yaw
            );
            assert!((keep.heading_confidence - 0.8).abs() < 1e-6);
            let mut turn = det(yaw_in, 0.9);
            resolve_heading(&mut turn);
            assert!(wrap_angle(turn.bbox.yaw - view - pi).abs() < 1e-9);
            assert!((turn.heading_confidence - 0.9).abs() < 1e-6);
        }
        // A tie keeps the canonical heading at confidence 0.5; the box itself is unchanged.
        let mut tie = det(view + pi, 0.5);
        resolve_heading(&mut tie);
        assert!(wrap_angle(tie.bbox.yaw - view).abs() < 1e-9);
        assert_eq!(tie.heading_confidence, 0.5);
        assert_eq!(
            (tie.bbox.length, tie.bbox.center),
            (4.0, Vector3::new(10.0, 2.0, -0.9))
        );
    }
}
