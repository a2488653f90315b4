//! **Not in the paper.** How the detections are scored and ordered, and overlapping ones dropped (the
//! `[detect.rank]` table).
//!
//! The paper's confidence is a pick's count: the number of candidates within delta of it. A count says how many
//! cells agree on a box, not whether the box holds a car: a wall or a hedge where a few dozen cells fire gives a
//! count as high as a far car's. With the scan's points at hand a box's **purity** says more: the mean vehicle
//! probability of the points inside it (the points the point fit gathers: the box grown by `fit.margin` in length
//! and width, from its bottom plus `fit.clearance` to its top plus `fit.clearance`). A car's box is full of
//! vehicle points; a box on clutter holds mostly background points around the few that fired. The score is
//!
//! `score = count^count_exp * support^support_exp * purity^purity_exp`
//!
//! where `support` is the number of candidates the pick removed ([`crate::Detection::num_points`]). The paper is
//! `(1, 0, 0)`. With `length_sd > 0` (and likewise `width_sd`) the score is also multiplied by a **size prior**,
//! `exp(-((length - length_mean) / length_sd)^2 / 2)`, a Gaussian likelihood of the box's fitted length around a
//! true car's: of two boxes with the same evidence the one with a car's size is likelier to be a car at IoU 0.7
//! (an IoU that a box 0.7 m too long cannot reach on a 3.8 m car), and boxes stretched over two parked cars or a
//! hedge rank lower. Detections are then ordered by score, and with `max_bev_iou < 1` a detection whose bird's-eye
//! box overlaps a higher-scored kept one by more than that IoU is dropped: two vehicles never overlap. With
//! `overlap_factor > 0` it is kept instead, its score multiplied by that factor, and takes its place among the
//! others by the lowered score (soft NMS, Bodla et al. 2017, with a constant decay): a fitted box of a car parked
//! close to a neighbour, or beside a box that spans two cars, then ranks low rather than vanishing, while it no
//! longer suppresses anything itself.

use crate::Detection;
use crate::error::{Result, invalid};
use crate::fit::{PointFitConfig, PointFitter};
use serde::{Deserialize, Serialize};
use velofcn_geom::bev_iou;

/// Settings of the scoring (the `[detect.rank]` table); the default is the paper's count.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RankConfig {
    /// Exponent of the paper's count, in [0, 8].
    pub count_exp: f64,
    /// Exponent of the support (candidates the pick removed), in [0, 8].
    pub support_exp: f64,
    /// Exponent of the purity (the mean vehicle probability of the points in the box), in [0, 8].
    pub purity_exp: f64,
    /// A detection whose BEV IoU with a higher-scored kept one exceeds this is dropped (and counted in
    /// `DetectStats::overlapping`), in [0, 1]; 1 keeps all, 0 drops any overlap.
    pub max_bev_iou: f64,
    /// An overlapping detection (see `max_bev_iou`) is kept with its score multiplied by this, in [0, 1]; 0 drops
    /// it.
    pub overlap_factor: f64,
    /// The size prior's length of a car's fitted box, m, in [0, 20].
    pub length_mean: f64,
    /// The size prior's standard deviation of the length, m, in [0, 20]; 0 leaves the length out.
    pub length_sd: f64,
    /// The size prior's width of a car's fitted box, m, in [0, 20].
    pub width_mean: f64,
    /// The size prior's standard deviation of the width, m, in [0, 20]; 0 leaves the width out.
    pub width_sd: f64,
}

impl Default for RankConfig {
    fn default() -> Self {
        Self {
            count_exp: 1.0,
            support_exp: 0.0,
            purity_exp: 0.0,
            max_bev_iou: 1.0,
            overlap_factor: 0.0,
            length_mean: 0.0,
            length_sd: 0.0,
            width_mean: 0.0,
            width_sd: 0.0,
        }
    }
}

impl RankConfig {
    /// Whether this is the paper's ranking: the count as the score, no overlap test.
    pub fn is_paper(&self) -> bool {
        *self == Self::default()
    }

    /// Whether the score needs the purity (and so the scan's points).
    pub fn needs_purity(&self) -> bool {
        self.purity_exp != 0.0
    }

    /// The score of a detection (see the module docs); a count of 1 and exponent 1 give exactly 1.
    pub fn score(&self, count: u32, support: u32, purity: f64) -> f32 {
        let pow = |v: f64, e: f64| if e == 0.0 { 1.0 } else { v.max(0.0).powf(e) };
        (pow(f64::from(count), self.count_exp)
            * pow(f64::from(support), self.support_exp)
            * pow(purity, self.purity_exp)) as f32
    }

    /// The size prior of a box `length` by `width` m (see the module docs): 1 with both standard deviations 0.
    pub fn size_factor(&self, length: f64, width: f64) -> f32 {
        let term = |v: f64, mean: f64, sd: f64| {
            if sd > 0.0 {
                let z = (v - mean) / sd;
                -0.5 * z * z
            } else {
                0.0
            }
        };
        let log = term(length, self.length_mean, self.length_sd)
            + term(width, self.width_mean, self.width_sd);
        log.exp() as f32
    }

    /// Checks every field's range.
    pub fn validate(&self) -> Result<()> {
        for (field, v) in [
            ("rank.count_exp", self.count_exp),
            ("rank.support_exp", self.support_exp),
            ("rank.purity_exp", self.purity_exp),
        ] {
            if !(v.is_finite() && (0.0..=8.0).contains(&v)) {
                return Err(invalid(field, format!("must be in [0, 8], got {v}")));
            }
        }
        for (field, v) in [
            ("rank.length_mean", self.length_mean),
            ("rank.length_sd", self.length_sd),
            ("rank.width_mean", self.width_mean),
            ("rank.width_sd", self.width_sd),
        ] {
            if !(v.is_finite() && (0.0..=20.0).contains(&v)) {
                return Err(invalid(field, format!("must be in [0, 20] m, got {v}")));
            }
        }
        if !(self.max_bev_iou.is_finite() && (0.0..=1.0).contains(&self.max_bev_iou)) {
            return Err(invalid(
                "rank.max_bev_iou",
                format!("must be in [0, 1], got {}", self.max_bev_iou),
            ));
        }
        if !(self.overlap_factor.is_finite() && (0.0..=1.0).contains(&self.overlap_factor)) {
            return Err(invalid(
                "rank.overlap_factor",
                format!("must be in [0, 1], got {}", self.overlap_factor),
            ));
        }
        Ok(())
    }
}

/// Scores `detections` (see the module docs; a box with no points in it takes its pick's vehicle probability as
/// its purity), orders them by score from high to low (by their former order among equal scores) and drops the
/// overlapping ones, or with `overlap_factor` lowers their scores and reorders. `scratch` and `order` are reused
/// buffers. Returns how many overlapped (dropped or lowered).
pub(crate) fn rank(
    cfg: &RankConfig,
    fit: &PointFitConfig,
    fitter: &PointFitter,
    detections: &mut Vec<Detection>,
    scratch: &mut Vec<Detection>,
    order: &mut Vec<u32>,
) -> usize {
    for d in detections.iter_mut() {
        let purity = if cfg.needs_purity() {
            fitter
                .purity(fit, &d.bbox)
                .unwrap_or(f64::from(d.objectness))
        } else {
            1.0
        };
        d.score =
            cfg.score(d.count, d.num_points, purity) * cfg.size_factor(d.bbox.length, d.bbox.width);
    }
    by_score(detections, order, scratch);
    detections.clear();
    let (mut overlapping, mut lowered) = (0, 0);
    for i in 0..scratch.len() {
        let d = scratch[i];
        let overlaps = cfg.max_bev_iou < 1.0
            && detections
                .iter()
                .any(|k| bev_iou(&k.bbox, &d.bbox) > cfg.max_bev_iou);
        if !overlaps {
            detections.push(d);
            continue;
        }
        overlapping += 1;
        if cfg.overlap_factor > 0.0 {
            // Set aside at the front of `scratch` (lowered <= i: already read).
            scratch[lowered] = Detection {
                score: d.score * cfg.overlap_factor as f32,
                ..d
            };
            lowered += 1;
        }
    }
    if lowered > 0 {
        detections.extend_from_slice(&scratch[..lowered]);
        by_score(detections, order, scratch);
        std::mem::swap(detections, scratch);
    }
    overlapping
}

/// `from` ordered by score, high to low (by position among equal scores), into `into`; `order` is scratch.
fn by_score(from: &[Detection], order: &mut Vec<u32>, into: &mut Vec<Detection>) {
    order.clear();
    order.extend(0..from.len() as u32);
    order.sort_unstable_by(|&a, &b| {
        let (sa, sb) = (from[a as usize].score, from[b as usize].score);
        sb.total_cmp(&sa).then(a.cmp(&b))
    });
    into.clear();
    into.extend(order.iter().map(|&i| from[i as usize]));
}

#[cfg(test)]
mod tests;
