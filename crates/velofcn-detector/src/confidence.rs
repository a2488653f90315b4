//! **Not in the paper.** A calibrated confidence in [0, 1] beside the unbounded rank score (the
//! `[detect.confidence]` table).

use crate::error::{Result, invalid};
use serde::{Deserialize, Serialize};

/// Most knots a table holds (it lives in the `Copy` [`crate::DetectConfig`]).
pub const MAX_KNOTS: usize = 16;

/// The calibration table (the `[detect.confidence]` table).
///
/// [`Detection::score`](crate::Detection::score) ranks detections but has no scale: the paper's count, or the
/// product of `[detect.rank]` (0.04-155 on simulated frames). A consumer that fuses or thresholds detections needs
/// a probability, as Autoware's `existence_probability`. [`Detection::confidence`](crate::Detection::confidence)
/// is that score mapped through a monotone table:
///
/// `confidence(s) = c_k + (c_{k+1} - c_k) (ln s - ln s_k) / (ln s_{k+1} - ln s_k)` for `s_k <= s <= s_{k+1}`,
///
/// `c_0` below the first knot (and for a score that is 0 or NaN), the last `c` above the last knot. Knot scores
/// `s_k` rise strictly and knot confidences `c_k` never fall, so the confidence orders detections as the score
/// does. **Meaning**: `c` is the probability that the detection is a true car, a box whose bird's-eye-view IoU with
/// a ground-truth car's box is at least `bev_iou` (0.7, KITTI's Car criterion), each car matching at most one
/// detection (the highest-scored one; duplicates are false).
///
/// The table is fitted by [`ConfidenceConfig::fit`] (histogram binning of the score, then isotonic regression by
/// pool-adjacent-violators, Zadrozny and Elkan 2002), on simulated tuning frames only: `velofcn calibrate`. It holds
/// for the `[detect]` settings and the model it was fitted with; refit after changing either. An empty table (the
/// default) leaves the confidence uncalibrated: the vehicle probability of the picked cell.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(try_from = "ConfidenceToml", into = "ConfidenceToml")]
pub struct ConfidenceConfig {
    bev_iou: f64,
    n_score: u8,
    n_confidence: u8,
    score: [f64; MAX_KNOTS],
    confidence: [f64; MAX_KNOTS],
}

/// The TOML form: two arrays of equal length.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct ConfidenceToml {
    /// The overlap the table's confidence refers to (BEV IoU with a ground-truth car).
    #[serde(default = "default_iou")]
    bev_iou: f64,
    /// Knot scores, strictly increasing, > 0.
    #[serde(default)]
    score: Vec<f64>,
    /// Knot confidences, non-decreasing, in [0, 1].
    #[serde(default)]
    confidence: Vec<f64>,
}

fn default_iou() -> f64 {
    0.7
}

impl TryFrom<ConfidenceToml> for ConfidenceConfig {
    type Error = String;

    fn try_from(t: ConfidenceToml) -> std::result::Result<Self, String> {
        if t.score.len() > MAX_KNOTS || t.confidence.len() > MAX_KNOTS {
            return Err(format!(
                "[detect.confidence]: at most {MAX_KNOTS} knots, got {} scores and {} confidences",
                t.score.len(),
                t.confidence.len()
            ));
        }
        let mut c = Self {
            bev_iou: t.bev_iou,
            n_score: t.score.len() as u8,
            n_confidence: t.confidence.len() as u8,
            ..Self::default()
        };
        c.score[..t.score.len()].copy_from_slice(&t.score);
        c.confidence[..t.confidence.len()].copy_from_slice(&t.confidence);
        Ok(c)
    }
}

impl From<ConfidenceConfig> for ConfidenceToml {
    fn from(c: ConfidenceConfig) -> Self {
        Self {
            bev_iou: c.bev_iou,
            score: c.scores().to_vec(),
            confidence: c.confidences().to_vec(),
        }
    }
}

impl Default for ConfidenceConfig {
    /// No table: the confidence is uncalibrated (the pick's vehicle probability).
    fn default() -> Self {
        Self {
            bev_iou: default_iou(),
            n_score: 0,
            n_confidence: 0,
            score: [0.0; MAX_KNOTS],
            confidence: [0.0; MAX_KNOTS],
        }
    }
}

/// Why a table could not be made.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum TableError {
    /// More knots than [`MAX_KNOTS`], or fewer than 2.
    #[error("a table needs 2 to {MAX_KNOTS} knots, got {0}")]
    Knots(usize),
    /// No sample with a finite positive score to fit on.
    #[error("no sample with a finite score > 0 to fit on")]
    NoSamples,
}

/// The shipped table (`config/pipeline.toml`'s `[detect.confidence]`, for [`crate::DetectConfig::pipeline`]): fitted
/// by `velofcn calibrate --seed 11 --frames 300` (the tuning frames; 4805 detections of the shipped model with its
/// int8 layers, 30% of them true cars at BEV IoU 0.7), for that `[detect]` and `models/velofcn-sim.safetensors`.
const PIPELINE_KNOTS: [(f64, f64); 12] = [
    (0.007649, 0.003731),
    (0.2071, 0.01368),
    (0.4602, 0.01783),
    (0.7012, 0.01783),
    (0.962, 0.01783),
    (1.3896, 0.04104),
    (2.3232, 0.0908),
    (4.4823, 0.2301),
    (9.4199, 0.4739),
    (23.0643, 0.7326),
    (56.994, 0.9291),
    (132.2362, 0.9911),
];

impl ConfidenceConfig {
    /// The shipped table, the pipeline's (see `config/pipeline.toml`).
    pub fn pipeline() -> Self {
        Self::from_knots(default_iou(), &PIPELINE_KNOTS)
    }

    /// A table from its knots, checked by [`ConfidenceConfig::validate`].
    pub fn new(bev_iou: f64, knots: &[(f64, f64)]) -> Result<Self> {
        if knots.len() > MAX_KNOTS {
            return Err(invalid(
                "confidence.score",
                format!("at most {MAX_KNOTS} knots, got {}", knots.len()),
            ));
        }
        let c = Self::from_knots(bev_iou, knots);
        c.validate()?;
        Ok(c)
    }

    /// The table of `knots` (at most [`MAX_KNOTS`]), unchecked.
    fn from_knots(bev_iou: f64, knots: &[(f64, f64)]) -> Self {
        let mut c = Self {
            bev_iou,
            n_score: knots.len() as u8,
            n_confidence: knots.len() as u8,
            ..Self::default()
        };
        for (k, &(s, p)) in knots.iter().enumerate() {
            c.score[k] = s;
            c.confidence[k] = p;
        }
        c
    }

    /// The BEV IoU with a ground-truth car that a true detection reaches (the table's meaning).
    pub fn bev_iou(&self) -> f64 {
        self.bev_iou
    }

    /// Knot scores.
    pub fn scores(&self) -> &[f64] {
        &self.score[..usize::from(self.n_score).min(MAX_KNOTS)]
    }

    /// Knot confidences.
    pub fn confidences(&self) -> &[f64] {
        &self.confidence[..usize::from(self.n_confidence).min(MAX_KNOTS)]
    }

    /// Whether a table is set (else the confidence is uncalibrated).
    pub fn is_calibrated(&self) -> bool {
        self.n_score > 0
    }

    /// The confidence of a detection of rank score `score` (see [`ConfidenceConfig`]), or `fallback` clamped to
    /// [0, 1] without a table. Always in [0, 1]; allocation-free.
    pub fn confidence(&self, score: f32, fallback: f32) -> f32 {
        let (s, c) = (self.scores(), self.confidences());
        if s.is_empty() || s.len() != c.len() {
            return if fallback.is_finite() {
                fallback.clamp(0.0, 1.0)
            } else {
                0.0
            };
        }
        let v = f64::from(score);
        // NaN and scores at or below the first knot take the first confidence.
        if v.is_nan() || v <= s[0] {
            return c[0] as f32;
        }
        let k = s.partition_point(|&x| x < v);
        if k >= s.len() {
            return c[c.len() - 1] as f32;
        }
        let t = (v.ln() - s[k - 1].ln()) / (s[k].ln() - s[k - 1].ln());
        (c[k - 1] + (c[k] - c[k - 1]) * t).clamp(0.0, 1.0) as f32
    }

    /// Checks the table: `bev_iou` in (0, 1]; no knot, or 2 to [`MAX_KNOTS`] of them, as many scores as
    /// confidences; scores finite, > 0 and strictly increasing; confidences in [0, 1] and non-decreasing.
    pub fn validate(&self) -> Result<()> {
        if !(self.bev_iou.is_finite() && self.bev_iou > 0.0 && self.bev_iou <= 1.0) {
            return Err(invalid(
                "confidence.bev_iou",
                format!("must be in (0, 1], got {}", self.bev_iou),
            ));
        }
        let (s, c) = (self.scores(), self.confidences());
        if s.len() != c.len() {
            return Err(invalid(
                "confidence.confidence",
                format!(
                    "needs one confidence per score: {} scores, {} confidences",
                    s.len(),
                    c.len()
                ),
            ));
        }
        if s.len() == 1 {
            return Err(invalid(
                "confidence.score",
                "needs no knot (uncalibrated) or at least 2",
            ));
        }
        if let Some(k) = s.iter().position(|v| !(v.is_finite() && *v > 0.0)) {
            return Err(invalid(
                "confidence.score",
                format!("knot {k}: must be finite and > 0, got {}", s[k]),
            ));
        }
        if let Some(k) = s.windows(2).position(|w| w[1] <= w[0]) {
            return Err(invalid(
                "confidence.score",
                format!(
                    "must be strictly increasing: knot {} = {} after {}",
                    k + 1,
                    s[k + 1],
                    s[k]
                ),
            ));
        }
        if let Some(k) = c.iter().position(|v| !(0.0..=1.0).contains(v)) {
            return Err(invalid(
                "confidence.confidence",
                format!("knot {k}: must be in [0, 1], got {}", c[k]),
            ));
        }
        if let Some(k) = c.windows(2).position(|w| w[1] < w[0]) {
            return Err(invalid(
                "confidence.confidence",
                format!(
                    "must be non-decreasing (the calibration is monotone): knot {} = {} after {}",
                    k + 1,
                    c[k + 1],
                    c[k]
                ),
            ));
        }
        Ok(())
    }

    /// Fits a table to `(score, true car)` samples: the samples with a finite score > 0 are sorted by score and
    /// cut into `knots` bins of equal count (samples of one score stay in one bin); each bin's rate of true cars,
    /// smoothed as `(hits + 1/2) / (n + 1)`, is made non-decreasing by pool-adjacent-violators weighted by the
    /// bins' counts; the knots are the bins' geometric-mean scores with those rates. `samples` is reordered.
    pub fn fit(
        samples: &mut [(f32, bool)],
        knots: usize,
        bev_iou: f64,
    ) -> std::result::Result<Self, TableError> {
        if !(2..=MAX_KNOTS).contains(&knots) {
            return Err(TableError::Knots(knots));
        }
        let mut n = 0;
        for i in 0..samples.len() {
            let s = samples[i].0;
            if s.is_finite() && s > 0.0 {
                samples.swap(n, i);
                n += 1;
            }
        }
        let samples = &mut samples[..n];
        if samples.is_empty() {
            return Err(TableError::NoSamples);
        }
        samples.sort_by(|a, b| a.0.total_cmp(&b.0));
        // Equal-count bins: (sum of ln score, count, hits).
        let mut bins: Vec<(f64, f64, f64)> = Vec::with_capacity(knots);
        let per = samples.len().div_ceil(knots);
        let mut i = 0;
        while i < samples.len() {
            let mut j = (i + per).min(samples.len());
            while j < samples.len() && samples[j].0 == samples[j - 1].0 {
                j += 1;
            }
            let bin = &samples[i..j];
            let ln: f64 = bin.iter().map(|s| f64::from(s.0).ln()).sum();
            let hits = bin.iter().filter(|s| s.1).count() as f64;
            bins.push((ln, bin.len() as f64, hits));
            i = j;
        }
        // Pool adjacent violators on the smoothed rates; blocks of (weight, rate, bins pooled).
        let mut blocks: Vec<(f64, f64, usize)> = Vec::with_capacity(bins.len());
        for &(_, n, hits) in &bins {
            blocks.push((n, (hits + 0.5) / (n + 1.0), 1));
            while let [.., a, b] = blocks.as_slice()
                && a.1 > b.1
            {
                let ((w1, r1, k1), (w2, r2, k2)) = (*a, *b);
                blocks.pop();
                let last = blocks.len() - 1;
                blocks[last] = (w1 + w2, (w1 * r1 + w2 * r2) / (w1 + w2), k1 + k2);
            }
        }
        let mut table = Vec::with_capacity(bins.len());
        let mut bin = bins.iter();
        for &(_, rate, pooled) in &blocks {
            for (ln, n, _) in bin.by_ref().take(pooled) {
                table.push(((ln / n).exp(), rate));
            }
        }
        // One bin (every sample one score) still needs two knots.
        if table.len() == 1 {
            let (s, p) = table[0];
            table.push((s * 2.0, p));
        }
        table.dedup_by(|next, prev| next.0 <= prev.0);
        Self::new(bev_iou, &table).map_err(|_| TableError::Knots(table.len()))
    }
}

/// The confidence gate that maximises F1 on matched detections ([`f1_gate`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct F1Gate {
    /// Keep detections whose confidence is at least this (`[detect] min_confidence`).
    pub min_confidence: f32,
    /// Detections kept.
    pub kept: usize,
    /// True ones among them.
    pub true_kept: usize,
    /// `true_kept / kept`.
    pub precision: f64,
    /// `true_kept / cars`.
    pub recall: f64,
    /// `2 precision recall / (precision + recall)`.
    pub f1: f64,
}

/// The gate on confidence that maximises `F1 = 2 TP / (kept + cars)` over `(confidence, true)` samples, with
/// `cars` ground-truth cars in all. Keeping every detection at or above a threshold, it tries each sample's
/// confidence as the threshold (ties go together) and returns the best, the lowest threshold on a tie; `None`
/// without a true sample. Sorts `samples`, highest confidence first.
pub fn f1_gate(samples: &mut [(f32, bool)], cars: usize) -> Option<F1Gate> {
    samples.sort_by(|a, b| b.0.total_cmp(&a.0));
    let mut best: Option<F1Gate> = None;
    let mut tp = 0usize;
    for (k, &(c, hit)) in samples.iter().enumerate() {
        tp += usize::from(hit);
        // A threshold keeps every sample tied with it: score the end of each run of equal confidences.
        if samples.get(k + 1).is_some_and(|n| n.0 == c) {
            continue;
        }
        let kept = k + 1;
        let f1 = 2.0 * tp as f64 / (kept + cars.max(tp)) as f64;
        if tp > 0 && best.is_none_or(|b| f1 >= b.f1) {
            best = Some(F1Gate {
                min_confidence: c,
                kept,
                true_kept: tp,
                precision: tp as f64 / kept as f64,
                recall: tp as f64 / cars.max(tp) as f64,
                f1,
            });
        }
    }
    best
}

#[cfg(test)]
mod tests;
