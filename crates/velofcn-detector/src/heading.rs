//! **Not in the paper.** A detection's heading from the network's front/rear head: the box targets take each
//! car's heading up to a half-turn ([`velofcn_geom::Box3::canonical_for_view`]), and the head's two planes say which of the two
//! the car faces. Optionally the scan's points add their say (the profile cue, [`ProfileConfig`]).

use crate::Detection;
use crate::error::{Result, invalid};
use serde::{Deserialize, Serialize};
use velofcn_geom::wrap_angle;

/// The profile cue (the `[detect.profile]` table; off by default): which end of a car faces the sensor, from
/// the shape of that end.
///
/// A car's cabin sits behind its middle: a bonnet runs 1 m or more in front of the windscreen, while the rear
/// window of a hatchback, an estate or an SUV rises 0.2-0.5 m from the rear bumper (a saloon's boot lies
/// between). So along the box's axis, towards the sensor, the distance from the nearest point of the car to its
/// nearest point higher than `high` times its height (the near-end step, `PointFitter::end_step`) tells a
/// front (a long step) from a rear (a short one). The step adds the log-odds
/// `weight * clamp((step - step_m) / scale_m, -1, 1)` that the near end is the front to the front/rear head's
/// vote; `weight = 0` (the default) leaves the head alone. Fitted on simulated tuning frames only.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ProfileConfig {
    /// The largest log-odds the cue adds, in [0, 20]; 0 turns it off.
    pub weight: f64,
    /// The step, metres, at which the cue says nothing: shorter is a rear, longer a front.
    pub step_m: f64,
    /// Metres beyond `step_m` at which the cue reaches `weight`, > 0.
    pub scale_m: f64,
    /// High points lie above this fraction of the box's height over its bottom, in (0, 1).
    pub high: f64,
    /// Fewer high points than this (>= 1): no cue.
    pub min_high_points: usize,
    /// Metres by which the box grows in length and width to gather the points (the fit's own `margin` reaches
    /// into neighbours).
    pub margin: f64,
}

impl Default for ProfileConfig {
    fn default() -> Self {
        Self {
            weight: 0.0,
            step_m: 0.75,
            scale_m: 0.4,
            high: 0.72,
            min_high_points: 3,
            margin: 0.25,
        }
    }
}

impl ProfileConfig {
    /// Whether the cue is on.
    pub fn enabled(&self) -> bool {
        self.weight > 0.0
    }

    /// Log-odds that the near end is the front, from the near-end step (metres).
    pub fn evidence(&self, step: f64) -> f64 {
        self.weight * ((step - self.step_m) / self.scale_m).clamp(-1.0, 1.0)
    }

    /// Checks every field's range.
    pub fn validate(&self) -> Result<()> {
        if !(self.weight.is_finite() && (0.0..=20.0).contains(&self.weight)) {
            return Err(invalid("profile.weight", "must be in [0, 20]"));
        }
        if !(self.step_m.is_finite() && (0.0..=5.0).contains(&self.step_m)) {
            return Err(invalid("profile.step_m", "must be in [0, 5] m"));
        }
        if !(self.scale_m.is_finite() && self.scale_m > 0.0 && self.scale_m <= 5.0) {
            return Err(invalid("profile.scale_m", "must be in (0, 5] m"));
        }
        if !(self.high > 0.0 && self.high < 1.0) {
            return Err(invalid("profile.high", "must be in (0, 1)"));
        }
        if self.min_high_points == 0 {
            return Err(invalid("profile.min_high_points", "must be >= 1"));
        }
        if !(self.margin.is_finite() && (0.0..=2.0).contains(&self.margin)) {
            return Err(invalid("profile.margin", "must be in [0, 2] m"));
        }
        Ok(())
    }
}

/// Turns a detection whose `heading_confidence` holds its support's mean flip probability `f` to the canonical
/// heading of its box ([`velofcn_geom::Box3::canonical_for_view`]) or its half-turn, whichever the vote favours (ties keep the
/// canonical one), and sets the confidence to `max(f, 1 - f)`. `front_near` (log-odds that the end of the car
/// nearer the sensor along its axis is its front, from [`ProfileConfig::evidence`]; 0 says nothing) is added to
/// the vote's log-odds first.
pub(crate) fn resolve_heading(d: &mut Detection, front_near: f64) {
    let mut f = f64::from(d.heading_confidence);
    let canonical = d.bbox.canonical_for_view().yaw;
    if front_near != 0.0 {
        // Flipped, the car faces the sensor exactly when the canonical heading points away from it.
        let (s, c) = canonical.sin_cos();
        let away = c * d.bbox.center.x + s * d.bbox.center.y > 0.0;
        let p = f.clamp(1e-6, 1.0 - 1e-6);
        let logit = (p / (1.0 - p)).ln() + if away { front_near } else { -front_near };
        f = 1.0 / (1.0 + (-logit).exp());
    }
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
            resolve_heading(&mut keep, 0.0);
            assert!(
                wrap_angle(keep.bbox.yaw - view).abs() < 1e-9,
                "{}",
                keep.bbox.yaw
            );
            assert!((keep.heading_confidence - 0.8).abs() < 1e-6);
            let mut turn = det(yaw_in, 0.9);
            resolve_heading(&mut turn, 0.0);
            assert!(wrap_angle(turn.bbox.yaw - view - pi).abs() < 1e-9);
            assert!((turn.heading_confidence - 0.9).abs() < 1e-6);
        }
        // A tie keeps the canonical heading at confidence 0.5; the box itself is unchanged.
        let mut tie = det(view + pi, 0.5);
        resolve_heading(&mut tie, 0.0);
        assert!(wrap_angle(tie.bbox.yaw - view).abs() < 1e-9);
        assert_eq!(tie.heading_confidence, 0.5);
        assert_eq!(
            (tie.bbox.length, tie.bbox.center),
            (4.0, Vector3::new(10.0, 2.0, -0.9))
        );
    }

    #[test]
    fn the_profile_cue_turns_the_vote() {
        let pi = std::f64::consts::PI;
        let view = 2.0f64.atan2(10.0);
        // Canonical points away from the sensor: a near front (positive log-odds) means the car faces it.
        let mut d = det(view, 0.3);
        resolve_heading(&mut d, 2.0);
        let want = 1.0 / (1.0 + (-((0.3f64 / 0.7).ln() + 2.0)).exp());
        assert!(wrap_angle(d.bbox.yaw - view - pi).abs() < 1e-9);
        assert!((f64::from(d.heading_confidence) - want).abs() < 1e-6);
        // A near rear agrees with the canonical heading and makes it surer.
        let mut d = det(view, 0.3);
        resolve_heading(&mut d, -2.0);
        assert!(wrap_angle(d.bbox.yaw - view).abs() < 1e-9);
        assert!(d.heading_confidence > 0.7);
        // A box across the view whose canonical heading points towards the sensor: the sign turns.
        let across = view + 0.6 * pi; // relative heading 108 degrees: canonical, and its front nearer the sensor
        let mut d = det(across, 0.3);
        resolve_heading(&mut d, 2.0);
        assert!(wrap_angle(d.bbox.yaw - across).abs() < 1e-9);
        assert!(d.heading_confidence > 0.7);
    }

    #[test]
    fn the_evidence_is_clamped_and_the_table_checked() {
        let p = ProfileConfig {
            weight: 2.0,
            ..ProfileConfig::default()
        };
        assert!(p.enabled() && !ProfileConfig::default().enabled());
        assert_eq!(p.evidence(p.step_m), 0.0);
        assert_eq!(p.evidence(5.0), 2.0);
        assert_eq!(p.evidence(0.0), -2.0);
        assert!((p.evidence(p.step_m + p.scale_m / 2.0) - 1.0).abs() < 1e-12);
        assert!(p.validate().is_ok());
        for bad in [
            ProfileConfig { weight: -1.0, ..p },
            ProfileConfig { scale_m: 0.0, ..p },
            ProfileConfig { high: 1.0, ..p },
            ProfileConfig {
                min_high_points: 0,
                ..p
            },
            ProfileConfig {
                step_m: f64::NAN,
                ..p
            },
        ] {
            let e = bad.validate().unwrap_err().to_string();
            assert!(e.contains("profile."), "{e}");
        }
    }
}
