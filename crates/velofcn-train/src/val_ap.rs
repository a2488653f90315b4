//! The validation AP that long runs print: Car BEV AP_R40 at IoU 0.7 over the validation frames.
//!
//! A progress signal, not the devkit's figure: every ground-truth car of the frames counts (no Easy/Moderate/Hard
//! split, as the raw training frames carry no 2D boxes or occlusion), detections are matched greedily from the
//! highest score to the best unmatched car by BEV IoU, and a detection that matches no car but overlaps an ignored
//! (Van, Truck) box by at least the same IoU is neither a hit nor a false positive, as in the devkit. The AP is
//! the mean over recall 1/40, 2/40, ..., 1 of the interpolated precision (the highest precision at that recall or
//! above), in percent. `velofcn eval` gives the devkit's numbers.

use velofcn_detector::Detection;
use velofcn_geom::{Box3, bev_iou};

/// Recall samples of AP_R40.
const SAMPLES: usize = 40;

/// Scored hits of all frames seen so far, and the number of ground-truth cars.
#[derive(Debug, Clone, Default)]
pub struct ApAccumulator {
    /// `(score, hit)` of each counted detection.
    scored: Vec<(f32, bool)>,
    cars: usize,
    matched: Vec<bool>,
}

impl ApAccumulator {
    /// Adds one frame's detections against its ground truth at BEV IoU `min_overlap`.
    pub fn add_frame(
        &mut self,
        dets: &[Detection],
        cars: &[Box3],
        ignored: &[Box3],
        min_overlap: f64,
    ) {
        self.cars += cars.len();
        self.matched.clear();
        self.matched.resize(cars.len(), false);
        let mut order: Vec<usize> = (0..dets.len()).collect();
        order.sort_by(|&a, &b| dets[b].score.total_cmp(&dets[a].score).then(a.cmp(&b)));
        for i in order {
            let d = &dets[i];
            let best = (0..cars.len())
                .filter(|&j| !self.matched[j])
                .map(|j| (j, bev_iou(&d.bbox, &cars[j])))
                .filter(|&(_, iou)| iou >= min_overlap)
                .max_by(|a, b| a.1.total_cmp(&b.1));
            if let Some((j, _)) = best {
                self.matched[j] = true;
                self.scored.push((d.score, true));
            } else if !ignored.iter().any(|b| bev_iou(&d.bbox, b) >= min_overlap) {
                self.scored.push((d.score, false));
            }
        }
    }

    /// AP_R40 in percent (0 without ground truth).
    pub fn ap40(&self) -> f64 {
        if self.cars == 0 {
            return 0.0;
        }
        let mut s = self.scored.clone();
        s.sort_by(|a, b| b.0.total_cmp(&a.0));
        // (recall, precision) after each detection, from the highest score down.
        let (mut tp, mut fp) = (0usize, 0usize);
        let mut curve = Vec::with_capacity(s.len());
        for &(_, hit) in &s {
            if hit {
                tp += 1;
            } else {
                fp += 1;
            }
            curve.push((tp as f64 / self.cars as f64, tp as f64 / (tp + fp) as f64));
        }
        // Interpolated precision: the best precision at this recall or above, from the end backwards.
        let mut best = 0.0f64;
        for p in curve.iter_mut().rev() {
            best = best.max(p.1);
            p.1 = best;
        }
        let sum: f64 = (1..=SAMPLES)
            .map(|k| {
                let r = k as f64 / SAMPLES as f64;
                curve
                    .iter()
                    .find(|&&(rec, _)| rec >= r - 1e-12)
                    .map_or(0.0, |&(_, prec)| prec)
            })
            .sum();
        100.0 * sum / SAMPLES as f64
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Vector3;
    use velofcn_detector::DetectionClass;

    fn car(x: f64) -> Box3 {
        Box3::new(Vector3::new(x, 5.0, -0.8), 4.0, 1.7, 1.5, 0.1)
    }

    fn det(b: Box3, score: f32) -> Detection {
        Detection {
            bbox: b,
            score,
            count: score as u32,
            objectness: 0.9,
            num_points: 10,
            heading_confidence: 0.5,
            confidence: 0.5,
            class: DetectionClass::Vehicle,
        }
    }

    #[test]
    fn hand_computed_cases() {
        // Every car found once, nothing else: 100.
        let cars: Vec<Box3> = (0..4).map(|i| car(10.0 * i as f64)).collect();
        let mut acc = ApAccumulator::default();
        let dets: Vec<Detection> = cars.iter().map(|&c| det(c, 10.0)).collect();
        acc.add_frame(&dets, &cars, &[], 0.7);
        assert_eq!(acc.ap40(), 100.0);

        // Half the cars found, with precision 1: recall samples 1..=20 of 40 reach precision 1, the rest 0.
        let mut acc = ApAccumulator::default();
        acc.add_frame(&dets[..2], &cars, &[], 0.7);
        assert!((acc.ap40() - 50.0).abs() < 1e-9);

        // A false positive ranked above all 4 hits: precision 4/5 at every recall, so AP 80. A duplicate of a
        // found car is a false positive too, and a box shifted off its car (IoU < 0.7) is one.
        let mut acc = ApAccumulator::default();
        let mut d = dets.clone();
        d.push(det(car(100.0), 50.0));
        acc.add_frame(&d, &cars, &[], 0.7);
        assert!((acc.ap40() - 80.0).abs() < 1e-9);
        let mut acc = ApAccumulator::default();
        acc.add_frame(
            &[det(cars[0], 9.0), det(cars[0], 8.0)],
            &cars[..1],
            &[],
            0.7,
        );
        assert!(
            (acc.ap40() - 100.0).abs() < 1e-9,
            "the duplicate ranks below the hit"
        );
        let mut acc = ApAccumulator::default();
        acc.add_frame(&[det(car(1.5), 9.0)], &cars[..1], &[], 0.7);
        assert_eq!(acc.ap40(), 0.0);

        // A detection on an ignored box is neither: still 100. Without the ignore, the van's detection ranked
        // first makes precision 1/2 at recall 1.
        let van = car(-30.0);
        let mut acc = ApAccumulator::default();
        acc.add_frame(
            &[det(van, 99.0), det(cars[0], 5.0)],
            &cars[..1],
            &[van],
            0.7,
        );
        assert_eq!(acc.ap40(), 100.0);
        let mut acc = ApAccumulator::default();
        acc.add_frame(&[det(van, 99.0), det(cars[0], 5.0)], &cars[..1], &[], 0.7);
        assert!((acc.ap40() - 50.0).abs() < 1e-9);

        // Frames accumulate; no ground truth gives 0.
        let mut acc = ApAccumulator::default();
        acc.add_frame(&dets[..2], &cars[..2], &[], 0.7);
        acc.add_frame(&[], &cars[2..], &[], 0.7);
        assert!((acc.ap40() - 50.0).abs() < 1e-9);
        assert_eq!(ApAccumulator::default().ap40(), 0.0);
    }
}
