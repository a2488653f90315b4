//! Settings of the detection stage (the `[detect]` table of the pipeline TOML).

use crate::complete::CompleteConfig;
use crate::confidence::ConfidenceConfig;
use crate::error::{Result, invalid};
use crate::fit::PointFitConfig;
use crate::heading::ProfileConfig;
use crate::rank::RankConfig;
use serde::{Deserialize, Serialize};

/// How a picked box is made from its candidates.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
pub enum Refine {
    /// The paper's NMS: the box is fitted to the picked candidate's own 8 corners.
    #[default]
    #[serde(rename = "none")]
    None,
    /// **Not in the paper.** The picked candidate's 24-d corner vector is replaced by the mean of the corner
    /// vectors of its neighbours within `delta` (the candidates that gave its score, itself included), and the
    /// box is fitted to that mean. Averaging the noisy per-point predictions of one car tightens its box; the
    /// neighbours are those the count already found, so it costs one pass over the cells around each pick.
    #[serde(rename = "mean")]
    MeanOfNeighbours,
}

/// Settings of candidate selection and the paper's NMS ("Testing Phase").
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct DetectConfig {
    /// A cell is a candidate when its vehicle probability (objectness channel 1) beats its background probability
    /// (channel 0) **and** is above this threshold. With softmax planes and 0.5 this is exactly the paper's
    /// `o_p,1 > o_p,0`.
    pub objectness_threshold: f32,
    /// The paper's delta: two candidates are neighbours when the L2 distance of their 24-d corner vectors
    /// `b_p` is below this (metres).
    pub delta: f64,
    /// Candidates with fewer neighbours (the candidate itself included) are discarded as outliers (the paper's 5).
    pub min_score: u32,
    /// A point counts as inside a picked box when within this many metres of it (absorbs the f32 rounding of the
    /// maps and small box errors so surface points are removed with their box).
    pub inside_margin: f64,
    /// Candidates with a decoded corner coordinate beyond this magnitude (metres) are dropped as garbage and
    /// counted; the bound also keeps the neighbour index's rounding analysis valid.
    pub max_coordinate: f64,
    /// Candidates whose fitted box is thinner than this in length, width or height (metres) are dropped and
    /// counted. Not in the paper: a gate against degenerate boxes (a background cell's box values are
    /// untrained, near 0, and decode to a point). 0 disables it.
    pub min_extent: f64,
    /// How a pick's box is made: `"none"` (the paper, the default) or `"mean"` (the mean of its neighbours'
    /// corners; not in the paper). The refined box is the one output and the one whose points are removed.
    pub refine: Refine,
    /// Not in the paper; 0 (the default) disables it. When > 0, a pick also removes the candidates whose own box
    /// centre lies inside the picked box (within `inside_margin`), looking at candidates whose point is within
    /// at least this many metres of the box's bird's-eye extent (a point's distance to its own box centre, about half a
    /// car's diagonal, 3 m, is enough). A network whose boxes are too small to contain their car's points
    /// otherwise leaves one near-identical box per uncovered point.
    pub centre_reach: f64,
    /// Not in the paper; off by default. Refits each detection's heading, size and sensor-facing faces to the
    /// scan's points (the `[detect.fit]` table; see [`PointFitConfig`]).
    pub fit: PointFitConfig,
    /// Not in the paper; off by default. Drops detections whose (fitted) box has no car's size (the
    /// `[detect.size_gate]` table).
    pub size_gate: SizeGate,
    /// Not in the paper; the paper's count by default. How detections are scored, and whether overlapping ones
    /// are dropped (the `[detect.rank]` table; see [`RankConfig`]).
    pub rank: RankConfig,
    /// Not in the paper; none by default (the confidence is then the pick's vehicle probability). The calibration
    /// of the score into a confidence in [0, 1] (the `[detect.confidence]` table; see [`ConfidenceConfig`]).
    pub confidence: ConfidenceConfig,
    /// Not in the paper: the profile cue for the front/rear vote (`[detect.profile]`, off by default).
    pub profile: ProfileConfig,
    /// Not in the paper: boxes seen end-on completed to a car's size (`[detect.complete]`, off by default; see
    /// [`CompleteConfig`]).
    pub complete: CompleteConfig,
    /// Not in the paper; 0 (keep all) by default. Detections whose calibrated confidence
    /// ([`crate::Detection::confidence`]) is below this are dropped, and counted in `DetectStats::unconfident`.
    /// In [0, 1]. `velofcn calibrate` prints the value that maximises F1 on its simulated tuning frames.
    pub min_confidence: f32,
}

/// A bound on the size of a vehicle box. Not in the paper: after the point fit, a box on a wall or a hedge takes
/// the clutter's extent, and no car is 3 m wide.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SizeGate {
    /// Whether detections outside the bounds are dropped (and counted in `DetectStats::implausible`).
    pub enabled: bool,
    /// Length bounds, metres.
    pub min_length: f64,
    /// See `min_length`.
    pub max_length: f64,
    /// Width bounds, metres.
    pub min_width: f64,
    /// See `min_width`.
    pub max_width: f64,
}

impl Default for SizeGate {
    fn default() -> Self {
        Self {
            enabled: false,
            min_length: 2.4,
            max_length: 6.5,
            min_width: 1.3,
            max_width: 2.2,
        }
    }
}

impl SizeGate {
    /// Whether a box of this length and width passes (always, when disabled).
    pub fn admits(&self, length: f64, width: f64) -> bool {
        !self.enabled
            || ((self.min_length..=self.max_length).contains(&length)
                && (self.min_width..=self.max_width).contains(&width))
    }

    fn validate(&self) -> Result<()> {
        let ok = |lo: f64, hi: f64| lo.is_finite() && hi.is_finite() && 0.0 <= lo && lo <= hi;
        if !ok(self.min_length, self.max_length) {
            return Err(invalid(
                "size_gate.min_length",
                "length bounds must be finite with 0 <= min_length <= max_length",
            ));
        }
        if !ok(self.min_width, self.max_width) {
            return Err(invalid(
                "size_gate.min_width",
                "width bounds must be finite with 0 <= min_width <= max_width",
            ));
        }
        Ok(())
    }
}

impl Default for DetectConfig {
    fn default() -> Self {
        Self {
            objectness_threshold: 0.5,
            delta: 1.0,
            min_score: 5,
            inside_margin: 0.1,
            max_coordinate: 1.0e4,
            min_extent: 0.5,
            refine: Refine::None,
            centre_reach: 0.0,
            fit: PointFitConfig::default(),
            size_gate: SizeGate::default(),
            rank: RankConfig::default(),
            confidence: ConfidenceConfig::default(),
            profile: ProfileConfig::default(),
            complete: CompleteConfig::default(),
            min_confidence: 0.0,
        }
    }
}

impl DetectConfig {
    /// The pipeline's detection stage, as `config/pipeline.toml`'s `[detect]` sets it (a test checks the two
    /// agree): the paper's NMS with delta 4 m and mean-of-neighbours boxes plus the centre suppression (3 m), the
    /// point fit with `min_span` 0.6, `trim` 0.01 and up to 4 passes (each pick fitted before its removal too, and
    /// a fit too wide for the size gate tried again a quarter-turn round), the size gate and the purity ranking with
    /// overlaps scored down to 0.3, the shipped confidence table ([`ConfidenceConfig::pipeline`]) and its F1-best
    /// gate (`min_confidence`), the profile cue at weight 2 ([`ProfileConfig`]), and boxes seen end-on completed
    /// to 3.8 x 1.58 m ([`CompleteConfig`]). Not in the paper; training's validation runs it.
    pub fn pipeline() -> Self {
        Self {
            delta: 4.0,
            refine: Refine::MeanOfNeighbours,
            centre_reach: 3.0,
            fit: PointFitConfig {
                enabled: true,
                min_span: 0.6,
                passes: 4,
                trim: 0.01,
                before_removal: true,
                quarter_turn: true,
                ..PointFitConfig::default()
            },
            size_gate: SizeGate {
                enabled: true,
                ..SizeGate::default()
            },
            rank: RankConfig {
                count_exp: 0.5,
                support_exp: 0.5,
                purity_exp: 3.0,
                max_bev_iou: 0.0,
                overlap_factor: 0.3,
                length_mean: 3.8,
                length_sd: 0.8,
                width_mean: 1.58,
                width_sd: 0.3,
            },
            confidence: ConfidenceConfig::pipeline(),
            profile: ProfileConfig {
                weight: 2.0,
                ..ProfileConfig::default()
            },
            complete: CompleteConfig {
                length: 3.8,
                width: 1.58,
            },
            min_confidence: 0.2197,
            ..Self::default()
        }
    }

    /// Whether the stage needs the scan's points after the NMS: for the point fit or the purity ranking.
    pub(crate) fn gathers_points(&self) -> bool {
        self.fit.enabled || self.rank.needs_purity() || self.profile.enabled()
    }

    /// Checks every field's range.
    pub fn validate(&self) -> Result<()> {
        if !self.objectness_threshold.is_finite() {
            return Err(invalid("objectness_threshold", "must be finite"));
        }
        if !(0.0..=1.0).contains(&self.min_confidence) {
            return Err(invalid(
                "min_confidence",
                format!("must be in [0, 1], got {}", self.min_confidence),
            ));
        }
        if !(self.delta.is_finite() && (1.0e-3..=1.0e3).contains(&self.delta)) {
            return Err(invalid(
                "delta",
                format!("must be in [1e-3, 1e3] m, got {}", self.delta),
            ));
        }
        if !(self.inside_margin.is_finite() && self.inside_margin > -0.5) {
            return Err(invalid(
                "inside_margin",
                format!("must be finite and > -0.5, got {}", self.inside_margin),
            ));
        }
        if !(self.max_coordinate.is_finite()
            && self.max_coordinate > 0.0
            && self.max_coordinate <= 1.0e6)
        {
            return Err(invalid(
                "max_coordinate",
                format!("must be in (0, 1e6] m, got {}", self.max_coordinate),
            ));
        }
        if !(self.centre_reach.is_finite() && (0.0..=100.0).contains(&self.centre_reach)) {
            return Err(invalid(
                "centre_reach",
                format!("must be in [0, 100] m, got {}", self.centre_reach),
            ));
        }
        if !(self.min_extent.is_finite() && self.min_extent >= 0.0) {
            return Err(invalid(
                "min_extent",
                format!("must be >= 0 m, got {}", self.min_extent),
            ));
        }
        self.size_gate.validate()?;
        self.confidence.validate()?;
        self.rank.validate()?;
        self.profile.validate()?;
        self.complete.validate()?;
        self.fit.validate()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn defaults_are_valid_and_bad_values_are_named() {
        assert!(DetectConfig::default().validate().is_ok());
        let bad = DetectConfig {
            delta: 0.0,
            ..Default::default()
        };
        assert!(matches!(
            bad.validate(),
            Err(crate::DetectError::InvalidConfig { field: "delta", .. })
        ));
        let bad = DetectConfig {
            max_coordinate: f64::NAN,
            ..Default::default()
        };
        assert!(bad.validate().is_err());
    }

    #[test]
    fn size_gate_bounds_length_and_width_only_when_enabled() {
        let mut g = SizeGate::default();
        assert!(g.admits(9.0, 3.0));
        g.enabled = true;
        assert!(g.admits(4.2, 1.8));
        assert!(g.admits(2.4, 1.3) && g.admits(6.5, 2.2));
        assert!(
            !g.admits(4.2, 2.5)
                && !g.admits(4.2, 1.1)
                && !g.admits(2.0, 1.8)
                && !g.admits(7.0, 1.8)
        );
        let bad = DetectConfig {
            size_gate: SizeGate {
                min_width: 3.0,
                ..g
            },
            ..Default::default()
        };
        assert!(bad.validate().is_err());
        let c: DetectConfig =
            toml::from_str("[size_gate]\nenabled = true\nmax_width = 2.5\n").unwrap();
        assert!(
            c.size_gate.enabled && c.size_gate.max_width == 2.5 && c.size_gate.min_width == 1.3
        );
    }

    #[test]
    fn toml_without_refine_still_reads_and_refine_round_trips() {
        let old: DetectConfig = toml::from_str("delta = 1.5\nmin_score = 4\n").unwrap();
        assert_eq!(old.refine, Refine::None);
        assert_eq!(old.delta, 1.5);
        let new: DetectConfig = toml::from_str("refine = \"mean\"\n").unwrap();
        assert_eq!(new.refine, Refine::MeanOfNeighbours);
        let none: DetectConfig = toml::from_str("refine = \"none\"\n").unwrap();
        assert_eq!(none, DetectConfig::default());
        let text = toml::to_string(&new).unwrap();
        assert_eq!(toml::from_str::<DetectConfig>(&text).unwrap(), new);
        assert!(toml::from_str::<DetectConfig>("refine = \"median\"\n").is_err());
    }
}
