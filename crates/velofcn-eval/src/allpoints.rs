//! An all-points AP for small sets: the devkit's ignore rules, greedy matching by score, and R40 interpolation
//! of the whole precision-recall curve, without the devkit's 41 sampled score thresholds.
//!
//! **Why.** The devkit ([`crate::devkit`]) evaluates precision only at the score thresholds where recall
//! crosses `1/40, 2/40, ...` ([`crate::get_thresholds`]). With N < 40 counted cars it finds at most N such
//! thresholds, fills samples `0..N-1` and leaves the others at 0, so its AP_R40 cannot exceed `(N - 1) / 40`
//! (and AP11 `ceil(N / 4) / 11`), however good the detections: 3 cars found perfectly score AP_R40 5.0, 20 cars
//! 47.5. On the 13 labelled real frames (20 Moderate cars) its figures measure the set's size more than the
//! detector.
//!
//! **Definition.** For one metric (image, BEV, 3D), difficulty and minimum overlap:
//! 1. Ground truth and detections are cleaned by the devkit's own `cleanData` ([`crate::devkit`]): counted
//!    cars, ignored ground truth (Van, or a Car outside the difficulty), other classes skipped; detections below
//!    the minimum height ignored, DontCare areas, and the overlaps (strictly greater than the minimum).
//! 2. In each frame, the detections are taken by score, highest first (equal scores in file order). Each takes
//!    the unmatched ground truth it overlaps best above the minimum overlap, a counted car before an ignored
//!    one (as COCO does; the devkit's ground-truth-driven loop has no such order). Matched to a counted car it
//!    is a true positive; matched to ignored ground truth, or matching nothing but lying in a DontCare area
//!    (the devkit's detection-criterion overlap), or below the minimum height, it is neither; otherwise it is a
//!    false positive. Frames do not interact, so this is the same as one greedy pass over all frames by score.
//! 3. Over all frames, the true and false positives are sorted by score; after each group of equal scores (so
//!    the order of ties does not matter) the curve gets a point `(recall, precision) = (TP / N, TP / (TP + FP))`,
//!    N the counted cars.
//! 4. The envelope `p(r)` is the highest precision of any point with recall `>= r` (0 when none), compared in
//!    integers (`40 TP >= i N`), so that recall `i / 40` is reached exactly.
//! 5. **AP = the mean of `p(i / 40)` over `i = 1..=40`, in percent** (KITTI's R40 points, read from the whole
//!    curve).
//!
//! The mean at the 40 recall points is chosen over the exact area under the envelope because it is the
//! devkit's own R40 sampling: on a large set, where the thresholds do not bind, the two figures agree up to the
//! matching rule, so a gap between them on a small set is the devkit's cap. The envelope is non-increasing, so
//! `mean <= area <= mean + (p(0) - p(1)) / 40` (at most 2.5 points below the area), with equality whenever
//! every recall step `k / N` lies on a multiple of 1/40 (N divides 40; 20 cars, say). No threshold is sampled:
//! with N cars, N perfect detections give 100.
//!
//! ```
//! use velofcn_eval::interpolated_precision;
//! // 3 cars; detections by score: hit, miss, hit. Points (1/3, 1), (1/3, 1/2), (2/3, 2/3).
//! let mut outcomes = vec![(0.9, true), (0.8, false), (0.7, true)];
//! let (ap, envelope) = interpolated_precision(&mut outcomes, 3);
//! // p = 1 up to recall 1/3 (i = 1..=13), 2/3 up to 2/3 (i = 14..=26), then 0.
//! assert!((ap - (13.0 + 13.0 * 2.0 / 3.0) / 40.0 * 100.0).abs() < 1e-9);
//! assert_eq!((envelope[13], envelope[27]), (1.0, 0.0));
//! ```

use crate::devkit::{CleanFrame, Difficulty, N_SAMPLE_PTS, clean_frames};
use crate::{Metric, Object};
use serde::{Deserialize, Serialize};

/// The all-points figures of one metric, difficulty and minimum overlap (see the [module](self) for the
/// definition).
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct AllPoints {
    /// All-points AP, percent: the mean of the interpolated precision at recall `1/40, 2/40, ..., 1`.
    pub ap: f64,
    /// Recall with every detection kept, `tp / gt_count` (0 without counted ground truth).
    pub max_recall: f64,
    /// True positives with every detection kept.
    pub tp: usize,
    /// False positives with every detection kept.
    pub fp: usize,
    /// Detections that are neither (on ignored ground truth, in a DontCare area, below the minimum height).
    pub ignored: usize,
    /// False positives per evaluated frame.
    pub fp_per_frame: f64,
    /// The interpolated precision at recall `i / 40`, `i = 0..=40` (the AP averages `1..=40`).
    pub precision: Vec<f64>,
}

/// The all-points AP of Car detections over `frames` of (ground truth, detections), for one metric,
/// difficulty and minimum overlap (strictly exceeded for a match).
pub fn all_points(
    frames: &[(Vec<Object>, Vec<Object>)],
    metric: Metric,
    difficulty: Difficulty,
    min_overlap: f64,
) -> AllPoints {
    let (clean, n_gt) = clean_frames(frames, metric, difficulty);
    all_points_clean(&clean, n_gt, min_overlap)
}

/// [`all_points`] on frames already cleaned by the devkit's `cleanData`, with `n_gt` counted cars.
pub(crate) fn all_points_clean(clean: &[CleanFrame], n_gt: usize, min_overlap: f64) -> AllPoints {
    let mut outcomes = Vec::new();
    let mut ignored = 0;
    for f in clean {
        ignored += match_frame(f, min_overlap, &mut outcomes);
    }
    let tp = outcomes.iter().filter(|o| o.1).count();
    let fp = outcomes.len() - tp;
    let (ap, precision) = interpolated_precision(&mut outcomes, n_gt);
    AllPoints {
        ap,
        max_recall: if n_gt == 0 {
            0.0
        } else {
            tp as f64 / n_gt as f64
        },
        tp,
        fp,
        ignored,
        fp_per_frame: if clean.is_empty() {
            0.0
        } else {
            fp as f64 / clean.len() as f64
        },
        precision: precision.to_vec(),
    }
}

/// Greedy matching by score in one cleaned frame: pushes `(score, true positive)` for every true and false
/// positive and returns how many detections are neither.
fn match_frame(f: &CleanFrame, min_overlap: f64, out: &mut Vec<(f64, bool)>) -> usize {
    let n_det = f.scores.len();
    let mut order: Vec<usize> = (0..n_det).filter(|&j| f.ignored_det[j] != -1).collect();
    order.sort_by(|&a, &b| f.scores[b].total_cmp(&f.scores[a]));
    let mut taken = vec![false; f.ignored_gt.len()];
    let mut ignored = 0;
    for j in order {
        if f.ignored_det[j] == 1 {
            ignored += 1;
            continue;
        }
        // (ground truth, counted, overlap) of the best match: a counted car first, then the larger overlap.
        let mut best: Option<(usize, bool, f64)> = None;
        for (i, &flag) in f.ignored_gt.iter().enumerate() {
            let o = f.iou[i * n_det + j];
            let counted = flag == 0;
            if flag != -1
                && !taken[i]
                && o > min_overlap
                && best.is_none_or(|(_, c, bo)| (counted, o) > (c, bo))
            {
                best = Some((i, counted, o));
            }
        }
        match best {
            Some((i, counted, _)) => {
                taken[i] = true;
                if counted {
                    out.push((f.scores[j], true));
                } else {
                    ignored += 1;
                }
            }
            None if (0..f.n_dc).any(|k| f.dc_overlap[k * n_det + j] > min_overlap) => ignored += 1,
            None => out.push((f.scores[j], false)),
        }
    }
    ignored
}

/// The R40 interpolation of a whole precision-recall curve: `outcomes` are `(score, true positive)` of every
/// true and false positive (sorted here, by score descending), `n_gt` the counted ground truth. Returns the AP
/// in percent (the mean of the envelope at recall `1/40 ..= 1`) and the envelope at recall `i / 40`,
/// `i = 0..=40`. Equal scores form one point of the curve, so their order does not matter.
pub fn interpolated_precision(
    outcomes: &mut [(f64, bool)],
    n_gt: usize,
) -> (f64, [f64; N_SAMPLE_PTS]) {
    outcomes.sort_by(|a, b| b.0.total_cmp(&a.0));
    // (true positives, precision) at the end of each group of equal scores.
    let mut points: Vec<(usize, f64)> = Vec::new();
    let (mut tp, mut fp) = (0usize, 0usize);
    for (k, &(score, hit)) in outcomes.iter().enumerate() {
        if hit {
            tp += 1;
        } else {
            fp += 1;
        }
        let last = outcomes
            .get(k + 1)
            .is_none_or(|next| next.0.total_cmp(&score).is_ne());
        if last {
            points.push((tp, tp as f64 / (tp + fp) as f64));
        }
    }
    // Suffix maxima: the best precision at this recall or beyond.
    for k in (0..points.len().saturating_sub(1)).rev() {
        points[k].1 = points[k].1.max(points[k + 1].1);
    }
    let steps = N_SAMPLE_PTS - 1;
    let mut envelope = [0.0; N_SAMPLE_PTS];
    let mut k = 0;
    for (i, e) in envelope.iter_mut().enumerate() {
        // Recall tp / n_gt >= i / 40, in integers.
        while k < points.len() && points[k].0 * steps < i * n_gt {
            k += 1;
        }
        *e = points.get(k).map_or(0.0, |p| p.1);
    }
    let ap = envelope[1..].iter().sum::<f64>() / steps as f64 * 100.0;
    (ap, envelope)
}

#[cfg(test)]
mod tests;
