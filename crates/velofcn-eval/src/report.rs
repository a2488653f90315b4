//! The whole Car evaluation: every metric, difficulty and overlap threshold, as `metrics.json` and a table.

use crate::allpoints::{AllPoints, all_points_clean};
use crate::devkit::{
    ClassCurve, Difficulty, N_SAMPLE_PTS, average_precision, clean_frames, eval_clean,
};
use crate::overlap::Metric;
use crate::{EvalError, Object};
use serde::{Deserialize, Serialize};
use std::path::Path;

/// The minimum overlaps evaluated: KITTI's Car setting (0.7) and the common second setting (0.5).
pub const MIN_OVERLAPS: [f64; 2] = [0.7, 0.5];

/// One metric at one difficulty and minimum overlap.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct DifficultyResult {
    /// Difficulty level.
    pub difficulty: Difficulty,
    /// 11-point AP (samples 0, 4, ..., 40), percent, as the devkit prints it.
    pub ap11: f64,
    /// 40-point AP_R40 (samples 1..=40), percent.
    pub ap40: f64,
    /// 11-point AOS, percent (`None` when a detection has no orientation, alpha = -10).
    pub aos11: Option<f64>,
    /// 40-point AOS, percent.
    pub aos40: Option<f64>,
    /// Ground truth counted in this difficulty (the recall denominator; it caps what AP can resolve).
    pub gt_count: usize,
    /// Car detections that take part (at least the minimum height).
    pub detection_count: usize,
    /// True positives with every detection kept (the lowest threshold).
    pub tp: usize,
    /// False positives with every detection kept (after DontCare areas).
    pub fp: usize,
    /// Missed ground truth with every detection kept.
    pub fn_: usize,
    /// Recall with every detection kept, `tp / gt_count`.
    pub max_recall: f64,
    /// Interpolated precision at the 41 recall samples `i / 40`.
    pub precision: Vec<f64>,
    /// Interpolated orientation similarity at the 41 samples.
    pub orientation: Option<Vec<f64>>,
    /// Score thresholds, one per recall sample reached.
    pub thresholds: Vec<f64>,
    /// True recall at each threshold.
    pub recall: Vec<f64>,
    /// The all-points AP with its recall, true and false positives (every detection, greedy matching by
    /// score; not capped on small sets; see [`crate::allpoints`]).
    #[serde(default)]
    pub all_points: AllPoints,
}

impl DifficultyResult {
    fn from_curve(difficulty: Difficulty, c: &ClassCurve, all_points: AllPoints) -> Self {
        let (ap11, ap40) = average_precision(&c.precision);
        let aos = c.aos.as_ref().map(average_precision);
        Self {
            difficulty,
            ap11,
            ap40,
            aos11: aos.map(|a| a.0),
            aos40: aos.map(|a| a.1),
            gt_count: c.n_gt,
            detection_count: c.n_det,
            tp: c.tp,
            fp: c.fp,
            fn_: c.fn_,
            max_recall: if c.n_gt == 0 {
                0.0
            } else {
                c.tp as f64 / c.n_gt as f64
            },
            precision: c.precision.to_vec(),
            orientation: c.aos.map(|a| a.to_vec()),
            thresholds: c.thresholds.clone(),
            recall: c.recall.clone(),
            all_points,
        }
    }
}

/// One metric at one minimum overlap, all three difficulties.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct MetricResult {
    /// The overlap measure.
    pub metric: Metric,
    /// The minimum overlap (strictly exceeded for a match).
    pub min_overlap: f64,
    /// Easy, Moderate, Hard.
    pub difficulties: Vec<DifficultyResult>,
}

/// Recall of Moderate cars with every detection kept, at the two minimum overlaps.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ModerateRecall {
    /// The overlap measure.
    pub metric: Metric,
    /// Recall at overlap > 0.5.
    pub recall_05: f64,
    /// Recall at overlap > 0.7.
    pub recall_07: f64,
}

/// The report written as `metrics.json`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Report {
    /// Evaluated class (always "Car").
    pub class: String,
    /// Number of frames evaluated.
    pub frames: usize,
    /// Whether AOS was computed (no detection had alpha = -10).
    pub aos_computed: bool,
    /// Every metric at every minimum overlap.
    pub results: Vec<MetricResult>,
    /// Moderate recall per metric at 0.5 and 0.7.
    pub moderate_recall: Vec<ModerateRecall>,
}

/// Evaluates Car detections against ground truth, frame by frame, for every [`Metric`], [`Difficulty`] and
/// overlap in [`MIN_OVERLAPS`], with the devkit's AP and the all-points AP ([`crate::allpoints`]) side by side.
///
/// `frames[k] = (ground truth, detections)` of one image. AOS is computed unless some detection (of any class)
/// has `alpha == -10`, as in the devkit; unlike the devkit it is reported for BEV and 3D as well (the devkit
/// reports AOS in image space only; its image-space AOS is the one to compare). Where the devkit would skip a
/// metric because no Car detection qualifies for it (`eval_image` / `eval_ground` / `eval_3d` false), this
/// reports AP 0 with the counts.
pub fn evaluate(frames: &[(Vec<Object>, Vec<Object>)]) -> Report {
    let compute_aos = !frames.iter().flat_map(|f| &f.1).any(|d| d.alpha == -10.0);
    let mut results: Vec<MetricResult> = MIN_OVERLAPS
        .iter()
        .flat_map(|&min_overlap| {
            Metric::ALL.map(|metric| MetricResult {
                metric,
                min_overlap,
                difficulties: Vec::with_capacity(Difficulty::ALL.len()),
            })
        })
        .collect();
    // The overlaps do not depend on the minimum overlap: clean each metric and difficulty once.
    for metric in Metric::ALL {
        for d in Difficulty::ALL {
            let (clean, n_gt) = clean_frames(frames, metric, d);
            for m in results.iter_mut().filter(|m| m.metric == metric) {
                let curve = eval_clean(&clean, n_gt, m.min_overlap, compute_aos);
                let all = all_points_clean(&clean, n_gt, m.min_overlap);
                m.difficulties
                    .push(DifficultyResult::from_curve(d, &curve, all));
            }
        }
    }
    let moderate_recall = Metric::ALL
        .iter()
        .map(|&metric| {
            let r = |o: f64| {
                results
                    .iter()
                    .find(|m| m.metric == metric && m.min_overlap == o)
                    .map_or(0.0, |m| {
                        m.difficulties[Difficulty::Moderate as usize].max_recall
                    })
            };
            ModerateRecall {
                metric,
                recall_05: r(0.5),
                recall_07: r(0.7),
            }
        })
        .collect();
    Report {
        class: "Car".into(),
        frames: frames.len(),
        aos_computed: compute_aos,
        results,
        moderate_recall,
    }
}

impl Report {
    /// The result of `metric` at `min_overlap` and `difficulty`, if evaluated.
    pub fn get(
        &self,
        metric: Metric,
        min_overlap: f64,
        difficulty: Difficulty,
    ) -> Option<&DifficultyResult> {
        self.results
            .iter()
            .find(|m| m.metric == metric && m.min_overlap == min_overlap)
            .map(|m| &m.difficulties[difficulty as usize])
    }

    /// Writes the report as pretty JSON.
    pub fn write_json(&self, path: &Path) -> Result<(), EvalError> {
        let text = serde_json::to_string_pretty(self).map_err(|e| EvalError::Json {
            path: path.to_path_buf(),
            source: e,
        })?;
        std::fs::write(path, text).map_err(|e| EvalError::io(path, e))
    }

    /// Writes one precision-recall PNG (the devkit's curve) per metric and minimum overlap,
    /// `{prefix}pr_{metric}_{overlap}{suffix}.png` (for example `kitti13-pr_bev_0.7-pipeline.png`), Easy /
    /// Moderate / Hard in the colours of [`crate::plot`], each legend with the devkit's and the all-points AP;
    /// returns the paths.
    pub fn write_pr_curves(
        &self,
        dir: &Path,
        prefix: &str,
        suffix: &str,
    ) -> Result<Vec<std::path::PathBuf>, EvalError> {
        use crate::plot::{EASY, HARD, MODERATE, PrCurve, pr_curve_png};
        let mut out = Vec::new();
        for m in &self.results {
            let path = dir.join(format!(
                "{prefix}pr_{}_{:.1}{suffix}.png",
                m.metric.name(),
                m.min_overlap
            ));
            let title = format!(
                "{} {} AP, IoU {:.1}, {} frames",
                self.class,
                m.metric.name().to_uppercase(),
                m.min_overlap,
                self.frames
            );
            let labels: Vec<String> = m
                .difficulties
                .iter()
                .map(|d| {
                    let name = d.difficulty.name();
                    let name = format!("{}{}", name[..1].to_uppercase(), &name[1..]);
                    format!(
                        "{name:<9} AP11 {:5.1}  AP40 {:5.1}  all points {:5.1}  {} cars",
                        d.ap11, d.ap40, d.all_points.ap, d.gt_count
                    )
                })
                .collect();
            let curves: Vec<PrCurve<'_>> = m
                .difficulties
                .iter()
                .zip([EASY, MODERATE, HARD])
                .zip(&labels)
                .map(|((d, color), label)| PrCurve {
                    precision: d.precision.as_slice(),
                    color,
                    label,
                })
                .collect();
            pr_curve_png(&path, &title, &curves)?;
            out.push(path);
        }
        Ok(out)
    }

    /// A plain-text table: one line per metric, overlap and difficulty: the devkit's AP11 / AP40 (and AOS)
    /// with the ground-truth and detection counts, then the all-points AP with its recall, true and false
    /// positives and false positives a frame; then the Moderate recalls.
    pub fn table(&self) -> String {
        let mut s = format!(
            "Car, {} frames{}\n{:<6} {:>4}  {:<9} {:>7} {:>7} {:>7} {:>7} {:>5} {:>5} | {:>7} {:>6} {:>5} {:>5} {:>6}\n",
            self.frames,
            if self.aos_computed {
                ""
            } else {
                " (AOS not computed: alpha = -10 in results)"
            },
            "metric",
            "IoU",
            "level",
            "AP11",
            "AP40",
            "AOS11",
            "AOS40",
            "gt",
            "det",
            "all AP",
            "recall",
            "TP",
            "FP",
            "FP/fr"
        );
        for m in &self.results {
            for d in &m.difficulties {
                let aos = |x: Option<f64>| x.map_or("-".to_string(), |v| format!("{v:.2}"));
                let a = &d.all_points;
                s += &format!(
                    "{:<6} {:>4.2}  {:<9} {:>7.2} {:>7.2} {:>7} {:>7} {:>5} {:>5} | {:>7.2} {:>6.3} {:>5} {:>5} {:>6.2}\n",
                    m.metric.name(),
                    m.min_overlap,
                    d.difficulty.name(),
                    d.ap11,
                    d.ap40,
                    aos(d.aos11),
                    aos(d.aos40),
                    d.gt_count,
                    d.detection_count,
                    a.ap,
                    a.max_recall,
                    a.tp,
                    a.fp,
                    a.fp_per_frame
                );
            }
        }
        s += "AP11, AP40, AOS: the KITTI devkit (41 sampled score thresholds; on N < 40 cars AP40 <= (N - 1) / 40).\n\
              all AP: all-points AP_R40 from every detection, matched greedily by score, not capped; recall, TP, FP\n\
              and FP a frame with every detection kept.\n";
        for r in &self.moderate_recall {
            s += &format!(
                "moderate recall ({}): {:.3} at IoU 0.5, {:.3} at IoU 0.7\n",
                r.metric.name(),
                r.recall_05,
                r.recall_07
            );
        }
        s
    }
}

/// The 41 nominal recall samples `i / 40` at which precision is reported.
pub fn recall_samples() -> [f64; N_SAMPLE_PTS] {
    std::array::from_fn(|i| i as f64 / (N_SAMPLE_PTS as f64 - 1.0))
}
