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
//! `(1, 0, 0)`. Detections are then ordered by score, and with `max_bev_iou < 1` a detection whose bird's-eye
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
}

impl Default for RankConfig {
    fn default() -> Self {
        Self {
            count_exp: 1.0,
            support_exp: 0.0,
            purity_exp: 0.0,
            max_bev_iou: 1.0,
            overlap_factor: 0.0,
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
        d.score = cfg.score(d.count, d.num_points, purity);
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
mod tests {
    use super::*;

    #[test]
    fn the_default_is_the_count() {
        let r = RankConfig::default();
        assert!(r.is_paper() && !r.needs_purity());
        assert_eq!(r.score(37, 5, 0.2), 37.0);
    }

    #[test]
    fn the_score_is_the_product_of_powers() {
        let r = RankConfig {
            count_exp: 0.5,
            support_exp: 0.5,
            purity_exp: 3.0,
            max_bev_iou: 0.0,
            overlap_factor: 0.0,
        };
        let want = (16.0f64 * 4.0).sqrt() * 0.5f64.powi(3);
        assert!((f64::from(r.score(16, 4, 0.5)) - want).abs() < 1e-6);
        // A pure box outranks a busier one on clutter.
        assert!(r.score(20, 20, 0.9) > r.score(40, 40, 0.4));
    }

    fn det(x: f64, count: u32, support: u32) -> Detection {
        Detection {
            bbox: velofcn_geom::Box3::new(nalgebra::Vector3::new(x, 0.0, -0.9), 4.0, 1.8, 1.5, 0.0),
            score: count as f32,
            count,
            objectness: 0.9,
            num_points: support,
            heading_confidence: 0.5,
            confidence: 0.5,
            class: crate::DetectionClass::Vehicle,
        }
    }

    /// A car at x = 10 m full of vehicle points, a box on clutter at x = 20 m with a higher count whose points are
    /// mostly background, and a duplicate of the car shifted 1 m: ranked by purity the car comes first, the
    /// clutter last, and the duplicate is dropped.
    #[test]
    fn purity_ranks_the_car_above_clutter_and_drops_the_overlap() {
        let mut fitter = PointFitter::default();
        for i in 0..100 {
            let (dx, dy) = ((i % 10) as f64 * 0.35 - 1.6, (i / 10) as f64 * 0.16 - 0.75);
            fitter.push(nalgebra::Vector3::new(10.0 + dx, dy, -0.6), false, 0.95);
            fitter.push(
                nalgebra::Vector3::new(20.0 + dx, dy, -0.6),
                false,
                if i < 20 { 0.9 } else { 0.1 },
            );
        }
        fitter.index();
        let cfg = RankConfig {
            count_exp: 0.5,
            support_exp: 0.5,
            purity_exp: 3.0,
            max_bev_iou: 0.0,
            overlap_factor: 0.0,
        };
        let fit = PointFitConfig::default();
        let (mut scratch, mut order) = (Vec::new(), Vec::new());
        let mut dets = vec![det(20.0, 60, 20), det(11.0, 35, 30), det(10.0, 40, 90)];
        let dropped = rank(&cfg, &fit, &fitter, &mut dets, &mut scratch, &mut order);
        assert_eq!(dropped, 1);
        let xs: Vec<f64> = dets.iter().map(|d| d.bbox.center.x).collect();
        assert_eq!(xs, [10.0, 20.0]);
        assert!(dets[0].score > dets[1].score);
        assert_eq!((dets[0].count, dets[1].count), (40, 60));
        // Keeping all: three boxes, the duplicate between the car and the clutter.
        let keep = RankConfig {
            max_bev_iou: 1.0,
            ..cfg
        };
        let mut dets = vec![det(20.0, 60, 20), det(11.0, 35, 30), det(10.0, 40, 90)];
        assert_eq!(
            rank(&keep, &fit, &fitter, &mut dets, &mut scratch, &mut order),
            0
        );
        let xs: Vec<f64> = dets.iter().map(|d| d.bbox.center.x).collect();
        assert_eq!(xs, [10.0, 11.0, 20.0]);
    }

    /// Soft suppression: with `overlap_factor` 0.3 the duplicate of the car stays, its score 0.3 of its own, and
    /// goes below the clutter it outscored; the scores of the others, and the order among equal ones, stay.
    #[test]
    fn an_overlap_lowers_the_score_with_a_factor() {
        let mut fitter = PointFitter::default();
        for i in 0..100 {
            let (dx, dy) = ((i % 10) as f64 * 0.35 - 1.6, (i / 10) as f64 * 0.16 - 0.75);
            fitter.push(nalgebra::Vector3::new(10.0 + dx, dy, -0.6), false, 0.95);
            fitter.push(nalgebra::Vector3::new(20.0 + dx, dy, -0.6), false, 0.5);
        }
        fitter.index();
        let hard = RankConfig {
            max_bev_iou: 0.0,
            ..Default::default()
        };
        let soft = RankConfig {
            overlap_factor: 0.3,
            ..hard
        };
        let fit = PointFitConfig::default();
        let (mut scratch, mut order) = (Vec::new(), Vec::new());
        let cars = || {
            vec![
                det(10.0, 40, 90),
                det(11.0, 35, 30),
                det(20.0, 20, 20),
                det(30.0, 20, 5),
            ]
        };
        let mut dets = cars();
        assert_eq!(
            rank(&hard, &fit, &fitter, &mut dets, &mut scratch, &mut order),
            1
        );
        let xs: Vec<f64> = dets.iter().map(|d| d.bbox.center.x).collect();
        assert_eq!(xs, [10.0, 20.0, 30.0]);
        let mut dets = cars();
        assert_eq!(
            rank(&soft, &fit, &fitter, &mut dets, &mut scratch, &mut order),
            1
        );
        let got: Vec<(f64, f32)> = dets.iter().map(|d| (d.bbox.center.x, d.score)).collect();
        assert_eq!(
            got,
            [(10.0, 40.0), (20.0, 20.0), (30.0, 20.0), (11.0, 35.0 * 0.3)]
        );
        let bad = RankConfig {
            overlap_factor: 1.5,
            ..hard
        };
        assert!(
            bad.validate()
                .unwrap_err()
                .to_string()
                .contains("rank.overlap_factor")
        );
    }

    #[test]
    fn out_of_range_settings_are_named() {
        let cases = [
            (
                RankConfig {
                    purity_exp: -1.0,
                    ..Default::default()
                },
                "rank.purity_exp",
            ),
            (
                RankConfig {
                    max_bev_iou: 1.5,
                    ..Default::default()
                },
                "rank.max_bev_iou",
            ),
        ];
        for (bad, field) in cases {
            assert!(bad.validate().unwrap_err().to_string().contains(field));
        }
    }
}
