//! A line-by-line port of the KITTI object devkit's evaluation (`cpp/evaluate_object.cpp`): `cleanData`,
//! `computeStatistics`, `getThresholds` and `eval_class`, for the class Car.
//!
//! The devkit's quirks are kept on purpose, because our numbers must equal its numbers on the same files:
//! - a detection's height is truncated to an integer before the minimum-height test (`int32_t height`,
//!   ignored when `< MIN_HEIGHT`), the ground truth's is not and it is ignored when `<= MIN_HEIGHT` (so a car
//!   exactly 40 px tall is not Easy; `cpp/evaluate_object.cpp` of the devkit as distributed, also what
//!   kitti-object-eval-python does);
//! - a detection below the minimum height is "ignored" whatever its class, and may still be matched (then it is
//!   neither a true nor a false positive);
//! - the recall thresholds come from the true positives' scores at the first pass, 41 recall samples,
//!   `current_recall += 1/40` in floating point;
//! - precision (and AOS) at sample `i` is the maximum over samples `i..40` (`max_element`, NaN semantics kept);
//! - overlaps must be strictly greater than the minimum overlap.

use crate::overlap::{Criterion, Metric, overlap};
use crate::{Kind, Object};
use serde::{Deserialize, Serialize};

/// Number of recall samples (`N_SAMPLE_PTS`).
pub const N_SAMPLE_PTS: usize = 41;

/// The devkit's sentinel for "nothing assigned" (`NO_DETECTION`).
const NO_DETECTION: f64 = -10_000_000.0;

/// KITTI's difficulty levels, with their ground-truth filters.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Difficulty {
    /// Box height > 40 px (the devkit ignores ground truth with `height <= 40`), fully visible, truncation <= 0.15.
    Easy,
    /// Box height > 25 px, at most partly occluded, truncation <= 0.30.
    Moderate,
    /// Box height > 25 px, at most largely occluded, truncation <= 0.50.
    Hard,
}

impl Difficulty {
    /// All three, in the devkit's order.
    pub const ALL: [Difficulty; 3] = [Difficulty::Easy, Difficulty::Moderate, Difficulty::Hard];

    /// Minimum 2D box height, pixels (`MIN_HEIGHT`).
    pub fn min_height(self) -> i32 {
        [40, 25, 25][self as usize]
    }

    /// Maximum occlusion level (`MAX_OCCLUSION`).
    pub fn max_occlusion(self) -> i32 {
        [0, 1, 2][self as usize]
    }

    /// Maximum truncation (`MAX_TRUNCATION`).
    pub fn max_truncation(self) -> f64 {
        [0.15, 0.3, 0.5][self as usize]
    }

    /// Lower-case name.
    pub fn name(self) -> &'static str {
        ["easy", "moderate", "hard"][self as usize]
    }
}

/// How a ground-truth object takes part (`ignored_gt`): 0 counted, 1 ignored (Van, or Car outside the
/// difficulty), -1 another class (skipped).
type GtFlag = i8;
/// How a detection takes part (`ignored_det`): 0 a valid Car, 1 below the minimum height, -1 another class.
type DetFlag = i8;

/// One frame after `cleanData`, with every overlap the statistics need computed once.
pub(crate) struct CleanFrame {
    pub(crate) ignored_gt: Vec<GtFlag>,
    pub(crate) ignored_det: Vec<DetFlag>,
    /// `iou[i * n_det + j]`: ground truth `i` against detection `j` (union criterion).
    pub(crate) iou: Vec<f64>,
    /// `dc_overlap[k * n_det + j]`: DontCare area `k` against detection `j` (detection criterion).
    pub(crate) dc_overlap: Vec<f64>,
    pub(crate) n_dc: usize,
    pub(crate) scores: Vec<f64>,
    gt_alpha: Vec<f64>,
    det_alpha: Vec<f64>,
}

/// The devkit's `cleanData` for Car; returns the frame and adds its counted ground truth to `n_gt`.
pub(crate) fn clean_data(
    gt: &[Object],
    det: &[Object],
    difficulty: Difficulty,
    metric: Metric,
    n_gt: &mut usize,
) -> CleanFrame {
    let mut ignored_gt = Vec::with_capacity(gt.len());
    for g in gt {
        let height = g.bbox[3] - g.bbox[1];
        let valid_class: i8 = match g.kind {
            Kind::Car => 1,
            Kind::Van => 0,
            _ => -1,
        };
        let ignore = g.occluded > difficulty.max_occlusion()
            || g.truncated > difficulty.max_truncation()
            || height <= f64::from(difficulty.min_height());
        if valid_class == 1 && !ignore {
            ignored_gt.push(0);
            *n_gt += 1;
        } else if valid_class == 0 || (ignore && valid_class == 1) {
            ignored_gt.push(1);
        } else {
            ignored_gt.push(-1);
        }
    }
    let dc: Vec<&Object> = gt.iter().filter(|g| g.kind == Kind::DontCare).collect();
    let ignored_det = det
        .iter()
        .map(|d| {
            // The devkit stores the height in an int32_t: truncation toward zero.
            let height = (d.bbox[1] - d.bbox[3]).abs() as i32;
            if height < difficulty.min_height() {
                1
            } else if d.kind == Kind::Car {
                0
            } else {
                -1
            }
        })
        .collect();
    let mut iou = Vec::with_capacity(gt.len() * det.len());
    for g in gt {
        iou.extend(det.iter().map(|d| overlap(d, g, metric, Criterion::Union)));
    }
    let mut dc_overlap = Vec::with_capacity(dc.len() * det.len());
    for g in &dc {
        dc_overlap.extend(
            det.iter()
                .map(|d| overlap(d, g, metric, Criterion::Detection)),
        );
    }
    CleanFrame {
        ignored_gt,
        ignored_det,
        iou,
        dc_overlap,
        n_dc: dc.len(),
        scores: det.iter().map(|d| d.score).collect(),
        gt_alpha: gt.iter().map(|g| g.alpha).collect(),
        det_alpha: det.iter().map(|d| d.alpha).collect(),
    }
}

/// The devkit's `tPrData`.
#[derive(Debug, Clone, Default)]
pub(crate) struct PrData {
    pub v: Vec<f64>,
    pub similarity: f64,
    pub tp: usize,
    pub fp: usize,
    pub fn_: usize,
}

/// The devkit's `computeStatistics` on one cleaned frame.
pub(crate) fn compute_statistics(
    f: &CleanFrame,
    min_overlap: f64,
    compute_fp: bool,
    compute_aos: bool,
    thresh: f64,
) -> PrData {
    let n_det = f.scores.len();
    let mut stat = PrData::default();
    let mut delta = Vec::new();
    let mut assigned = vec![false; n_det];
    let mut below = vec![false; n_det];
    if compute_fp {
        for (b, &s) in below.iter_mut().zip(&f.scores) {
            *b = s < thresh;
        }
    }
    for (i, &ig_gt) in f.ignored_gt.iter().enumerate() {
        if ig_gt == -1 {
            continue;
        }
        let mut det_idx = usize::MAX;
        let mut valid_detection = NO_DETECTION;
        let mut max_overlap = 0.0;
        let mut assigned_ignored_det = false;
        for j in 0..n_det {
            let ig_det = f.ignored_det[j];
            if ig_det == -1 || assigned[j] || below[j] {
                continue;
            }
            let o = f.iou[i * n_det + j];
            if !compute_fp && o > min_overlap && f.scores[j] > valid_detection {
                det_idx = j;
                valid_detection = f.scores[j];
            } else if compute_fp
                && o > min_overlap
                && (o > max_overlap || assigned_ignored_det)
                && ig_det == 0
            {
                max_overlap = o;
                det_idx = j;
                valid_detection = 1.0;
                assigned_ignored_det = false;
            } else if compute_fp
                && o > min_overlap
                && valid_detection == NO_DETECTION
                && ig_det == 1
            {
                det_idx = j;
                valid_detection = 1.0;
                assigned_ignored_det = true;
            }
        }
        if valid_detection == NO_DETECTION && ig_gt == 0 {
            stat.fn_ += 1;
        } else if valid_detection != NO_DETECTION && (ig_gt == 1 || f.ignored_det[det_idx] == 1) {
            assigned[det_idx] = true;
        } else if valid_detection != NO_DETECTION {
            stat.tp += 1;
            stat.v.push(f.scores[det_idx]);
            if compute_aos {
                delta.push(f.gt_alpha[i] - f.det_alpha[det_idx]);
            }
            assigned[det_idx] = true;
        }
    }
    if compute_fp {
        stat.fp = (0..n_det)
            .filter(|&j| !(assigned[j] || f.ignored_det[j] != 0 || below[j]))
            .count();
        let mut nstuff = 0;
        for k in 0..f.n_dc {
            for j in 0..n_det {
                if assigned[j] || f.ignored_det[j] != 0 || below[j] {
                    continue;
                }
                if f.dc_overlap[k * n_det + j] > min_overlap {
                    assigned[j] = true;
                    nstuff += 1;
                }
            }
        }
        stat.fp -= nstuff;
        if compute_aos {
            if stat.tp > 0 || stat.fp > 0 {
                stat.similarity = delta.iter().fold(0.0, |acc, d| acc + (1.0 + d.cos()) / 2.0);
            } else {
                stat.similarity = -1.0;
            }
        }
    }
    stat
}

/// The devkit's `getThresholds`: the scores at which recall crosses each of the 41 samples.
///
/// Sorts `v` in descending order. At most [`N_SAMPLE_PTS`] thresholds are returned (the devkit would write past
/// its 41-entry arrays in the rare case of a 42nd).
pub fn get_thresholds(v: &mut [f64], n_groundtruth: f64) -> Vec<f64> {
    v.sort_by(|a, b| b.total_cmp(a));
    let mut t = Vec::new();
    let mut current_recall = 0.0;
    for i in 0..v.len() {
        let l_recall = (i + 1) as f64 / n_groundtruth;
        let r_recall = if i < v.len() - 1 {
            (i + 2) as f64 / n_groundtruth
        } else {
            l_recall
        };
        if (r_recall - current_recall) < (current_recall - l_recall) && i < v.len() - 1 {
            continue;
        }
        t.push(v[i]);
        current_recall += 1.0 / (N_SAMPLE_PTS as f64 - 1.0);
    }
    t.truncate(N_SAMPLE_PTS);
    t
}

/// C++ `*max_element(begin, end)`: the first element that no later element is `<`-greater than.
fn max_element(s: &[f64]) -> f64 {
    let mut best = s[0];
    for &x in &s[1..] {
        if best < x {
            best = x;
        }
    }
    best
}

/// The devkit's output of `eval_class` for one metric and difficulty.
#[derive(Debug, Clone, PartialEq)]
pub struct ClassCurve {
    /// Interpolated precision at the 41 recall samples.
    pub precision: [f64; N_SAMPLE_PTS],
    /// Interpolated orientation similarity at the 41 samples (`None` when AOS is not computed).
    pub aos: Option<[f64; N_SAMPLE_PTS]>,
    /// The score thresholds (one per reached recall sample).
    pub thresholds: Vec<f64>,
    /// The true recall at each threshold, `tp / (tp + fn)`.
    pub recall: Vec<f64>,
    /// Ground truth counted (the recall denominator).
    pub n_gt: usize,
    /// Detections that take part (Car, at least the minimum height).
    pub n_det: usize,
    /// True positives, false positives and misses at the lowest threshold (all detections).
    pub tp: usize,
    /// See `tp`.
    pub fp: usize,
    /// See `tp`.
    pub fn_: usize,
}

/// The devkit's `eval_class` for Car over `frames` of (ground truth, detections).
///
/// `compute_aos` follows the devkit: pass false when any detection has `alpha == -10`.
pub fn eval_class(
    frames: &[(Vec<Object>, Vec<Object>)],
    metric: Metric,
    difficulty: Difficulty,
    min_overlap: f64,
    compute_aos: bool,
) -> ClassCurve {
    let (clean, n_gt) = clean_frames(frames, metric, difficulty);
    eval_clean(&clean, n_gt, min_overlap, compute_aos)
}

/// `cleanData` on every frame for one metric and difficulty; returns the frames and the counted ground truth.
/// The result serves every minimum overlap, and both the devkit's AP and [`crate::all_points`].
pub(crate) fn clean_frames(
    frames: &[(Vec<Object>, Vec<Object>)],
    metric: Metric,
    difficulty: Difficulty,
) -> (Vec<CleanFrame>, usize) {
    let mut n_gt = 0;
    let clean = frames
        .iter()
        .map(|(gt, det)| clean_data(gt, det, difficulty, metric, &mut n_gt))
        .collect();
    (clean, n_gt)
}

/// [`eval_class`] on frames already cleaned by [`clean_frames`].
pub(crate) fn eval_clean(
    clean: &[CleanFrame],
    n_gt: usize,
    min_overlap: f64,
    compute_aos: bool,
) -> ClassCurve {
    let mut v = Vec::new();
    let mut n_det = 0;
    for f in clean {
        n_det += f.ignored_det.iter().filter(|&&x| x == 0).count();
        v.extend(compute_statistics(f, min_overlap, false, false, 0.0).v);
    }
    let thresholds = get_thresholds(&mut v, n_gt as f64);
    let mut pr = vec![PrData::default(); thresholds.len()];
    for f in clean {
        for (p, &t) in pr.iter_mut().zip(&thresholds) {
            let tmp = compute_statistics(f, min_overlap, true, compute_aos, t);
            p.tp += tmp.tp;
            p.fp += tmp.fp;
            p.fn_ += tmp.fn_;
            if tmp.similarity != -1.0 {
                p.similarity += tmp.similarity;
            }
        }
    }
    let mut precision = [0.0; N_SAMPLE_PTS];
    let mut aos = [0.0; N_SAMPLE_PTS];
    let mut recall = Vec::with_capacity(thresholds.len());
    for (i, p) in pr.iter().enumerate() {
        recall.push(p.tp as f64 / (p.tp + p.fn_) as f64);
        precision[i] = p.tp as f64 / (p.tp + p.fp) as f64;
        aos[i] = p.similarity / (p.tp + p.fp) as f64;
    }
    for i in 0..thresholds.len() {
        precision[i] = max_element(&precision[i..]);
        aos[i] = max_element(&aos[i..]);
    }
    let last = pr.last().cloned().unwrap_or_default();
    let (tp, fp, fn_) = if pr.is_empty() {
        // No true positive at all: every counted ground truth is missed, every valid detection is false.
        let mut tot = PrData::default();
        for f in clean {
            let s = compute_statistics(f, min_overlap, true, false, f64::NEG_INFINITY);
            tot.fp += s.fp;
            tot.fn_ += s.fn_;
        }
        (0, tot.fp, tot.fn_)
    } else {
        (last.tp, last.fp, last.fn_)
    };
    ClassCurve {
        precision,
        aos: compute_aos.then_some(aos),
        thresholds,
        recall,
        n_gt,
        n_det,
        tp,
        fp,
        fn_,
    }
}

/// AP from the 41 interpolated precisions. The devkit's `cpp/evaluate_object.cpp` writes those 41 values
/// (`stats_car_detection*.txt`); its offline variant (`evaluate_object_3d_offline.cpp`) prints the AP from them
/// with a `float` accumulation and `sum / N * 100` in `float`, formatted `%f`, which is followed here (it
/// differs from a double-precision mean by at most a few 1e-6 percentage points). Returns (11-point AP over samples 0, 4, ..., 40; 40-point AP over samples 1..=40), in percent,
/// rounded to the 6 decimals the devkit prints.
pub fn average_precision(curve: &[f64; N_SAMPLE_PTS]) -> (f64, f64) {
    let mut s11 = 0.0f32;
    for v in curve.iter().step_by(4) {
        s11 = (f64::from(s11) + v) as f32;
    }
    let mut s40 = 0.0f32;
    for v in &curve[1..] {
        s40 = (f64::from(s40) + v) as f32;
    }
    let print = |x: f32| {
        let x = f64::from(x);
        (x * 1e6).round() / 1e6
    };
    (print(s11 / 11.0 * 100.0), print(s40 / 40.0 * 100.0))
}

#[cfg(test)]
pub(crate) mod tests;
