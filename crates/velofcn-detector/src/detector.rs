//! The detector: candidates from the network's maps, then the paper's NMS.

use crate::error::{DetectError, Result};
use crate::fit::PointFitter;
use crate::grid::PointGrid;
use crate::heading::resolve_heading;
use crate::index::{CODE, NeighbourIndex};
use crate::inside::{InsideTest, extents_at_least};
use crate::score_order::order_by_score;
use crate::{Candidate, DetectConfig, DetectStats, Detection, DetectionClass, Refine};
use nalgebra::Vector3;
use velofcn_geom::{Box3, Plane, PointMapRef, decode_corners, wrap_angle};

/// Decodes candidates and runs the NMS of the paper's "Testing Phase", reusing its buffers between frames: after
/// the first frames of a given size [`Detector::detect`] allocates nothing.
#[derive(Debug, Clone)]
pub struct Detector {
    config: DetectConfig,
    candidates: Vec<Candidate>,
    vecs: Vec<[f64; CODE]>,
    counts: Vec<u32>,
    order: Vec<u32>,
    ranked: Vec<Detection>,
    hist: Vec<u32>,
    removed: Vec<bool>,
    /// Per NMS detection: whether its pick's fit failed the size gate (see `PointFitConfig::before_removal`).
    misfit: Vec<bool>,
    index: NeighbourIndex,
    grid: PointGrid,
    detections: Vec<Detection>,
    fitter: PointFitter,
    stats: DetectStats,
}

fn check(map: &'static str, planes: usize, rows: usize, cols: usize, got: usize) -> Result<()> {
    let expected = planes * rows * cols;
    if got != expected {
        return Err(DetectError::Shape {
            map,
            planes,
            rows,
            cols,
            expected,
            got,
        });
    }
    Ok(())
}

impl Detector {
    /// A detector with validated settings.
    pub fn new(config: DetectConfig) -> Result<Self> {
        config.validate()?;
        Ok(Self {
            config,
            candidates: Vec::new(),
            vecs: Vec::new(),
            counts: Vec::new(),
            order: Vec::new(),
            ranked: Vec::new(),
            hist: Vec::new(),
            removed: Vec::new(),
            misfit: Vec::new(),
            index: NeighbourIndex::new(),
            grid: PointGrid::default(),
            detections: Vec::new(),
            fitter: PointFitter::default(),
            stats: DetectStats::default(),
        })
    }

    /// The settings.
    pub fn config(&self) -> &DetectConfig {
        &self.config
    }

    /// Detects vehicles in one frame.
    ///
    /// - `points`: the point map, the one layout every stage reads ([`PointMapRef`]: its shape sets rows and cols).
    /// - `objectness`: `2 x rows x cols` softmax planes, channel 1 = vehicle.
    /// - `boxes`: `24 x rows x cols`, the encoded corners of eq. (4) per cell; or `26 x rows x cols`, those and
    ///   the 2 front/rear planes (probabilities that the vehicle faces along the canonical heading of the cell's
    ///   box, [`Box3::canonical_for_view`], or opposite to it), as the network with that head and the box-map
    ///   topic give them.
    ///
    /// Every valid cell whose vehicle probability beats its background probability and
    /// `objectness_threshold` is a candidate; its 24 values are decoded with the cell's exact point by the inverse
    /// of eq. (3). Candidates beyond `max_coordinate` or thinner than `min_extent` are dropped and counted. Valid cells with a non-finite point or probability, and candidates with a non-finite box value,
    /// are skipped and counted in [`DetectStats::non_finite`]. Then the NMS: each candidate's score is its number
    /// of neighbours within `delta` in the 24-d corner space (see [`crate::index`]); candidates are picked from
    /// high score to low; a pick becomes a [`Detection`] with the box fitted to its corners and removes the
    /// candidates of all points inside that box (within `inside_margin`); candidates scoring below `min_score`
    /// are outliers. Ties in score go to the lower cell index, so the output is deterministic. With
    /// `fit.enabled` (not in the paper) each detection is then refitted to the map's valid points (see
    /// [`crate::PointFitConfig`]); the NMS's removals are the network boxes'. With `size_gate.enabled` (not in the
    /// paper) detections without a car's length and width are then dropped and counted. Unless `rank` is the
    /// paper's (see [`crate::RankConfig`]), the detections are then rescored, ordered by score and overlapping
    /// ones dropped and counted. With
    /// [`Refine::MeanOfNeighbours`] (not in the paper) a pick's box is fitted to the mean corner vector of its
    /// neighbours within `delta` instead of its own, and that box removes the points.
    ///
    /// With the front/rear planes (not in the paper), each detection's heading is then resolved last: the mean of
    /// its support's flip probabilities picks the canonical heading of the final box or its half-turn, and gives
    /// [`Detection::heading_confidence`]. Without them the heading is the corners' (up to a half-turn) and the
    /// confidence 0.5. With `complete` (not in the paper), boxes seen end-on are then completed to a car's size
    /// ([`crate::CompleteConfig`]). Last, each score is mapped to [`Detection::confidence`] by the `confidence`
    /// table.
    ///
    /// Returns an error only when the objectness or box buffer's length does not match the point map's shape.
    pub fn detect(
        &mut self,
        points: PointMapRef<'_>,
        objectness: &[f32],
        boxes: &[f32],
    ) -> Result<&[Detection]> {
        let (rows, cols) = (points.rows(), points.cols());
        let n = rows.checked_mul(cols).filter(|n| {
            n.checked_mul(velofcn_geom::PLANES * CODE).is_some() && *n <= u32::MAX as usize
        });
        let Some(n) = n else {
            return Err(DetectError::BadDimensions {
                rows,
                cols,
                reason: "rows x cols overflows",
            });
        };
        check("objectness", 2, rows, cols, objectness.len())?;
        let heading = boxes.len() == (CODE + 2) * n;
        if !heading {
            check("boxes", CODE, rows, cols, boxes.len())?;
        }
        self.stats = DetectStats {
            cells: n,
            ..Default::default()
        };
        self.collect_candidates(points, n, cols, objectness, boxes);
        if self.config.gathers_points() {
            self.fitter.index();
        }
        self.nms(self.config.fit.enabled && self.config.fit.before_removal);
        let before = self.detections.len();
        if self.config.fit.enabled {
            let (fitter, cfg, stats) = (&mut self.fitter, &self.config.fit, &mut self.stats);
            let gate = &self.config.size_gate;
            // A pick whose fit failed the size gate would refit from the same box to the same fit: dropped now.
            let mut misfit = self.misfit.iter();
            self.detections.retain_mut(|d| {
                if misfit.next() == Some(&true) {
                    return false;
                }
                match fitter.fit_gated(cfg, gate, &d.bbox) {
                    // A fit the size gate does not admit (Err) is dropped below.
                    Some(Ok(b) | Err(b)) => {
                        d.bbox = b;
                        stats.fitted += 1;
                        fitter.span() >= cfg.min_span
                    }
                    None => true,
                }
            });
        }
        let gate = self.config.size_gate;
        self.detections
            .retain(|d| gate.admits(d.bbox.length, d.bbox.width));
        self.stats.implausible = before - self.detections.len();
        if !self.config.rank.is_paper() {
            self.stats.overlapping = crate::rank::rank(
                &self.config.rank,
                &self.config.fit,
                &self.fitter,
                &mut self.detections,
                &mut self.ranked,
                &mut self.order,
            );
        }
        if heading {
            let (fitter, fit, profile) = (&self.fitter, &self.config.fit, &self.config.profile);
            for d in &mut self.detections {
                let front_near = if profile.enabled() {
                    fitter
                        .end_step(fit, profile, &d.bbox)
                        .map_or(0.0, |step| profile.evidence(step))
                } else {
                    0.0
                };
                resolve_heading(d, front_near);
            }
        } else {
            self.detections
                .iter_mut()
                .for_each(|d| d.heading_confidence = 0.5);
        }
        // Last among the box changes: it changes no score and no order.
        if self.config.complete.enabled() {
            let complete = &self.config.complete;
            self.detections
                .iter_mut()
                .for_each(|d| complete.complete(&mut d.bbox));
        }
        self.calibrate();
        let gate = self.config.min_confidence;
        if gate > 0.0 {
            let before = self.detections.len();
            self.detections.retain(|d| d.confidence >= gate);
            self.stats.unconfident = before - self.detections.len();
        }
        self.stats.detections = self.detections.len();
        Ok(&self.detections)
    }

    /// Runs only the NMS on given candidates (for benchmarks, tests and callers with their own decoding); their
    /// `score` fields are overwritten, and the headings are left as the corners give them. Candidates with a non-finite or out-of-range corner or point are skipped
    /// and counted.
    pub fn run_nms(&mut self, candidates: &[Candidate]) -> &[Detection] {
        self.stats = DetectStats::default();
        self.candidates.clear();
        self.vecs.clear();
        for c in candidates {
            if !(c.corners.iter().all(|v| v.is_finite()) && c.point.iter().all(|v| v.is_finite())) {
                self.stats.non_finite += 1;
            } else {
                self.admit(c);
            }
        }
        self.stats.candidates = self.candidates.len();
        self.nms(false);
        // The heading stays the corners' (the candidates' flip votes are the caller's to use).
        self.detections
            .iter_mut()
            .for_each(|d| d.heading_confidence = 0.5);
        self.calibrate();
        &self.detections
    }

    /// Each detection's confidence from its final score (`[detect.confidence]`; the pick's vehicle probability
    /// without a table).
    fn calibrate(&mut self) {
        let table = &self.config.confidence;
        for d in &mut self.detections {
            d.confidence = table.confidence(d.score, d.objectness);
        }
    }

    fn collect_candidates(
        &mut self,
        pm: PointMapRef<'_>,
        n: usize,
        cols: usize,
        obj: &[f32],
        boxes: &[f32],
    ) {
        self.candidates.clear();
        self.vecs.clear();
        self.fitter.clear();
        let (xs, ys, zs, mask) = (
            pm.plane(Plane::X),
            pm.plane(Plane::Y),
            pm.plane(Plane::Z),
            pm.plane(Plane::Mask),
        );
        let (bg, fg) = obj.split_at(n);
        let thr = self.config.objectness_threshold;
        let gather = self.config.gathers_points();
        for k in 0..n {
            if mask[k] == 0.0 {
                continue;
            }
            self.stats.valid += 1;
            let (x, y, z) = (xs[k], ys[k], zs[k]);
            if !(mask[k].is_finite()
                && x.is_finite()
                && y.is_finite()
                && z.is_finite()
                && bg[k].is_finite()
                && fg[k].is_finite())
            {
                self.stats.non_finite += 1;
                continue;
            }
            let point = Vector3::new(x as f64, y as f64, z as f64);
            if gather {
                let col = k % cols;
                self.fitter.push(point, col == 0 || col + 1 == cols, fg[k]);
            }
            if !(fg[k] > bg[k] && fg[k] > thr) {
                continue;
            }
            let mut code = [0.0f64; CODE];
            let mut finite = true;
            for (j, c) in code.iter_mut().enumerate() {
                let v = boxes[j * n + k];
                finite &= v.is_finite();
                *c = v as f64;
            }
            if !finite {
                self.stats.non_finite += 1;
                continue;
            }
            let flip = if boxes.len() > CODE * n {
                boxes[(CODE + 1) * n + k]
            } else {
                0.5
            };
            let corners = decode_corners(&point, &code);
            let mut flat = [0.0f64; CODE];
            for (i, c) in corners.iter().enumerate() {
                flat[3 * i..3 * i + 3].copy_from_slice(c.as_slice());
            }
            let c = Candidate {
                cell: k as u32,
                point,
                objectness: fg[k],
                flip: if flip.is_finite() { flip } else { 0.5 },
                corners: flat,
                score: 0,
            };
            self.admit(&c);
        }
        self.stats.candidates = self.candidates.len();
    }

    /// Keeps a finite candidate unless it is out of range or degenerate (counted).
    fn admit(&mut self, c: &Candidate) {
        if c.corners
            .iter()
            .any(|v| v.abs() > self.config.max_coordinate)
        {
            self.stats.out_of_range += 1;
            return;
        }
        // The fitted box's extents, decided without trigonometry where that is certain.
        if !extents_at_least(&c.corners, self.config.min_extent) {
            self.stats.degenerate += 1;
            return;
        }
        self.vecs.push(c.corners);
        self.candidates.push(*c);
    }

    /// The paper's NMS over the admitted candidates; with `fit_picks` each pick is first fitted to the indexed
    /// points (`PointFitConfig::before_removal`).
    fn nms(&mut self, fit_picks: bool) {
        let Self {
            config,
            candidates,
            vecs,
            counts,
            order,
            hist,
            removed,
            misfit,
            index,
            grid,
            detections,
            stats,
            fitter,
            ..
        } = self;
        detections.clear();
        misfit.clear();
        index.count(vecs, config.delta, counts);
        for (c, &s) in candidates.iter_mut().zip(counts.iter()) {
            c.score = s;
        }
        order_by_score(counts, config.min_score, hist, order);
        removed.clear();
        removed.resize(candidates.len(), false);
        grid.build(candidates.iter().map(|c| (c.point.x, c.point.y)));
        let margin = config.inside_margin;
        for &i in order.iter() {
            let i = i as usize;
            if removed[i] {
                continue;
            }
            let mut bbox = match config.refine {
                Refine::None => candidates[i].bbox(),
                Refine::MeanOfNeighbours => {
                    let mut sum = [0.0; CODE];
                    // `found` is the pick's score (>= 1: the pick itself); 0 only if the index were stale.
                    match index.neighbour_sum(vecs, i, &mut sum) {
                        0 => candidates[i].bbox(),
                        found => {
                            let mean = sum.map(|v| v / f64::from(found));
                            Box3::from_corners(&std::array::from_fn(|k| {
                                Vector3::new(mean[3 * k], mean[3 * k + 1], mean[3 * k + 2])
                            }))
                        }
                    }
                }
            };
            bbox.yaw = wrap_angle(bbox.yaw);
            // A fit without a car's size (often one stretched over two parked cars) would remove a neighbour's
            // candidates: the pick keeps its network box, for the removal and as the detection.
            let mut unfit = false;
            if fit_picks {
                match fitter.fit_gated(&config.fit, &config.size_gate, &bbox) {
                    Some(Ok(b)) => bbox = b,
                    Some(Err(_)) => unfit = true,
                    None => {}
                }
            }
            removed[i] = true;
            let mut support = 1u32;
            let mut flips = f64::from(candidates[i].flip);
            let bev = bbox.bev_corners();
            let (mut x0, mut x1, mut y0, mut y1) = (f64::MAX, f64::MIN, f64::MAX, f64::MIN);
            for [x, y] in bev {
                (x0, x1, y0, y1) = (x0.min(x), x1.max(x), y0.min(y), y1.max(y));
            }
            let m = margin.max(0.0);
            let inside = InsideTest::new(&bbox, margin);
            grid.for_each_near(x0 - m, x1 + m, y0 - m, y1 + m, |j| {
                if !removed[j] && inside.contains(&candidates[j].point) {
                    removed[j] = true;
                    support += 1;
                    flips += f64::from(candidates[j].flip);
                }
            });
            let reach = config.centre_reach;
            if reach > 0.0 {
                let r = m + reach;
                grid.for_each_near(x0 - r, x1 + r, y0 - r, y1 + r, |j| {
                    if !removed[j] && inside.contains(&box_centre(&vecs[j])) {
                        removed[j] = true;
                    }
                });
            }
            misfit.push(unfit);
            detections.push(Detection {
                bbox,
                score: counts[i] as f32,
                count: counts[i],
                objectness: candidates[i].objectness,
                num_points: support,
                // Until `resolve_heading`: the support's mean flip probability.
                heading_confidence: (flips / f64::from(support)) as f32,
                confidence: candidates[i].objectness,
                class: DetectionClass::Vehicle,
            });
        }
        stats.outliers = (0..candidates.len())
            .filter(|&i| !removed[i] && counts[i] < config.min_score)
            .count();
        stats.detections = detections.len();
    }

    /// The candidates of the last frame (Fig. 1c), with their NMS scores.
    pub fn candidates(&self) -> &[Candidate] {
        &self.candidates
    }

    /// The detections of the last frame (Fig. 1d).
    pub fn detections(&self) -> &[Detection] {
        &self.detections
    }

    /// The counts of the last frame.
    pub fn stats(&self) -> &DetectStats {
        &self.stats
    }
}

/// The centre of the box whose flat corners (x, y, z per corner) are `v`: [`crate::index::centre`].
fn box_centre(v: &[f64; CODE]) -> Vector3<f64> {
    let [x, y, z] = crate::index::centre(v);
    Vector3::new(x, y, z)
}

#[cfg(test)]
mod tests;
