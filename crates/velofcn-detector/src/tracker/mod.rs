//! Multi-object tracking of detections, after AB3DMOT (Weng et al. 2020): predict every track with a
//! constant-velocity Kalman filter, match tracks to detections by Hungarian assignment on a gated similarity,
//! update the matched, start tentative tracks from the unmatched detections, confirm after `min_hits`
//! consecutive hits, delete after more than `max_age` frames without one.
//!
//! The heading (not in AB3DMOT): each track sums the log-odds of its detections' front/rear votes
//! ([`Detection::heading_confidence`], signed by whether the detection's yaw agrees with the track's) and turns
//! its heading by 180 degrees when the sum says it faces the other way. Detections without that head (confidence
//! 0.5) add nothing, and the heading is then AB3DMOT's: its first detection's, up to a half-turn.

mod assign;
mod kalman;

use crate::Detection;
use crate::error::{Result, invalid};
use assign::Similarity;
use kalman::{Kalman, Noise};
use nalgebra::Vector3;
use serde::{Deserialize, Serialize};
use velofcn_geom::{Box3, bev_iou};

/// How tracks and detections are compared.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Association {
    /// BEV IoU of the predicted track box and the detection, gated by `min_iou`.
    BevIou,
    /// Distance of the centres on the ground plane, gated by `max_distance`.
    CentreDistance,
}

/// Settings of the [`Tracker`] (the `[tracker]` table of the pipeline TOML).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct TrackerConfig {
    /// Consecutive matched frames before a track is confirmed, gets its id and is output.
    pub min_hits: u32,
    /// Frames a track survives without a match before it is deleted.
    pub max_age: u32,
    /// The similarity used for matching.
    pub association: Association,
    /// BEV IoU gate for [`Association::BevIou`].
    pub min_iou: f64,
    /// Centre distance gate for [`Association::CentreDistance`], metres.
    pub max_distance: f64,
    /// Also output confirmed tracks that were not matched this frame (their prediction).
    pub output_coasting: bool,
    /// Time steps longer than this (seconds) are clamped to it; a stamp that goes back counts as 0 s.
    pub max_dt: f64,
    /// Process noise: white acceleration, m/s^2.
    pub accel_noise: f64,
    /// Process noise: yaw rate, rad/sqrt(s).
    pub yaw_noise: f64,
    /// Measurement noise of the centre, m.
    pub position_std: f64,
    /// Measurement noise of the yaw, rad.
    pub yaw_std: f64,
    /// Measurement noise of the size, m.
    pub size_std: f64,
    /// Velocity prior of a new track, m/s.
    pub init_velocity_std: f64,
}

impl Default for TrackerConfig {
    fn default() -> Self {
        Self {
            min_hits: 3,
            max_age: 2,
            association: Association::CentreDistance,
            min_iou: 0.01,
            max_distance: 2.5,
            output_coasting: false,
            max_dt: 1.0,
            accel_noise: 3.0,
            yaw_noise: 0.3,
            position_std: 0.2,
            yaw_std: 0.1,
            size_std: 0.2,
            init_velocity_std: 15.0,
        }
    }
}

impl TrackerConfig {
    /// Checks every field's range.
    pub fn validate(&self) -> Result<()> {
        if self.min_hits == 0 {
            return Err(invalid("min_hits", "must be at least 1"));
        }
        if !(0.0..=1.0).contains(&self.min_iou) {
            return Err(invalid(
                "min_iou",
                format!("must be in [0, 1], got {}", self.min_iou),
            ));
        }
        for (field, v) in [
            ("max_distance", self.max_distance),
            ("max_dt", self.max_dt),
            ("position_std", self.position_std),
            ("yaw_std", self.yaw_std),
            ("size_std", self.size_std),
            ("init_velocity_std", self.init_velocity_std),
        ] {
            if !(v.is_finite() && v > 0.0) {
                return Err(invalid(field, format!("must be positive, got {v}")));
            }
        }
        for (field, v) in [
            ("accel_noise", self.accel_noise),
            ("yaw_noise", self.yaw_noise),
        ] {
            if !(v.is_finite() && v >= 0.0) {
                return Err(invalid(field, format!("must be >= 0, got {v}")));
            }
        }
        Ok(())
    }

    fn noise(&self) -> Noise {
        Noise {
            accel: self.accel_noise,
            yaw_rate: self.yaw_noise,
            size_rate: 0.01,
            pos: self.position_std,
            yaw: self.yaw_std,
            size: self.size_std,
            init_velocity: self.init_velocity_std,
        }
    }
}

/// A confirmed track as output.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Track {
    /// Stable id, assigned at confirmation, increasing from 1, never reused.
    pub id: u64,
    /// The filtered box (sensor frame, like [`Detection::bbox`]).
    pub bbox: Box3,
    /// Estimated velocity, m/s, sensor frame.
    pub velocity: Vector3<f64>,
    /// Frames since the track was started.
    pub age: u32,
    /// Frames in which it was matched.
    pub hits: u32,
    /// Frames since its last match (0 when matched this frame).
    pub misses: u32,
    /// Probability that the vehicle faces along `bbox.yaw`, from its detections' front/rear votes; 0.5 when none
    /// had any.
    pub heading_confidence: f32,
    /// The [`Detection::confidence`] of the last detection matched to it (a coasting track keeps it).
    pub confidence: f32,
}

/// Bound on one detection's front/rear log-odds, and on a track's sum of them.
const VOTE_MAX: f64 = 3.0;
const FACING_MAX: f64 = 12.0;

/// A detection's front/rear vote as log-odds that it faces along its yaw.
fn vote(heading_confidence: f32) -> f64 {
    let c = f64::from(heading_confidence).clamp(1e-6, 1.0 - 1e-6);
    if !c.is_finite() {
        return 0.0;
    }
    (c / (1.0 - c)).ln().clamp(-VOTE_MAX, VOTE_MAX)
}

#[derive(Debug, Clone)]
struct State {
    id: Option<u64>,
    kf: Kalman,
    age: u32,
    hits: u32,
    streak: u32,
    misses: u32,
    /// Log-odds that the vehicle faces along the state's heading.
    facing: f64,
    /// The confidence of the last matched detection.
    confidence: f32,
}

/// Counts of the tracker's inputs.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct TrackerStats {
    /// Frames processed.
    pub frames: u64,
    /// Stamps that were not finite or went back in time (handled as a 0 s step).
    pub bad_stamps: u64,
    /// Detections with a non-finite box (ignored).
    pub bad_detections: u64,
}

/// The tracker. [`Tracker::update`] is called once per frame, with an empty slice when nothing was detected.
#[derive(Debug, Clone)]
pub struct Tracker {
    config: TrackerConfig,
    noise: Noise,
    tracks: Vec<State>,
    next_id: u64,
    last_stamp: Option<f64>,
    sim: Similarity,
    matches: Vec<Option<usize>>,
    used: Vec<bool>,
    out: Vec<Track>,
    stats: TrackerStats,
}

impl Tracker {
    /// A tracker with validated settings.
    pub fn new(config: TrackerConfig) -> Result<Self> {
        config.validate()?;
        Ok(Self {
            config,
            noise: config.noise(),
            tracks: Vec::new(),
            next_id: 1,
            last_stamp: None,
            sim: Similarity::default(),
            matches: Vec::new(),
            used: Vec::new(),
            out: Vec::new(),
            stats: TrackerStats::default(),
        })
    }

    /// Advances to `stamp_s` (seconds) with this frame's detections and returns the confirmed tracks, sorted by
    /// id. The step is the stamp difference, clamped to `[0, max_dt]`.
    pub fn update(&mut self, detections: &[Detection], stamp_s: f64) -> &[Track] {
        let cfg = self.config;
        self.stats.frames += 1;
        let dt = match (self.last_stamp, stamp_s.is_finite()) {
            (_, false) => {
                self.stats.bad_stamps += 1;
                0.0
            }
            (None, true) => 0.0,
            (Some(t0), true) => {
                if stamp_s < t0 {
                    self.stats.bad_stamps += 1;
                }
                (stamp_s - t0).clamp(0.0, cfg.max_dt)
            }
        };
        if stamp_s.is_finite() {
            self.last_stamp = Some(self.last_stamp.map_or(stamp_s, |t| t.max(stamp_s)));
        }
        for t in &mut self.tracks {
            t.kf.predict(dt, &self.noise);
            t.age += 1;
        }
        // Gated similarities, scaled to integers.
        self.sim.reset(self.tracks.len(), detections.len());
        for (i, t) in self.tracks.iter().enumerate() {
            let tb = t.kf.bbox();
            for (j, d) in detections.iter().enumerate() {
                if !finite_box(&d.bbox) {
                    continue;
                }
                let s = match cfg.association {
                    Association::BevIou => {
                        let iou = bev_iou(&tb, &d.bbox);
                        if iou >= cfg.min_iou && iou > 0.0 {
                            iou
                        } else {
                            0.0
                        }
                    }
                    Association::CentreDistance => {
                        let dist = (tb.center - d.bbox.center).xy().norm();
                        if dist < cfg.max_distance {
                            1.0 - dist / cfg.max_distance
                        } else {
                            0.0
                        }
                    }
                };
                if s > 0.0 {
                    self.sim.set(i, j, 1 + (s * 1.0e6) as i64);
                }
            }
        }
        self.sim.solve(&mut self.matches);
        self.used.clear();
        self.used.resize(detections.len(), false);
        for (t, m) in self.tracks.iter_mut().zip(&self.matches) {
            match m {
                Some(j) => {
                    self.used[*j] = true;
                    let d = &detections[*j];
                    let turned = t.kf.update(&d.bbox, &self.noise);
                    let v = vote(d.heading_confidence);
                    t.facing =
                        (t.facing + if turned { -v } else { v }).clamp(-FACING_MAX, FACING_MAX);
                    if t.facing < 0.0 {
                        t.kf.turn();
                        t.facing = -t.facing;
                    }
                    t.confidence = d.confidence;
                    t.hits += 1;
                    t.streak += 1;
                    t.misses = 0;
                }
                None => {
                    t.misses += 1;
                    t.streak = 0;
                }
            }
        }
        for (d, used) in detections.iter().zip(&self.used) {
            if *used {
                continue;
            }
            if !finite_box(&d.bbox) {
                self.stats.bad_detections += 1;
                continue;
            }
            let mut kf = Kalman::new(&d.bbox, &self.noise);
            let v = vote(d.heading_confidence);
            if v < 0.0 {
                kf.turn();
            }
            self.tracks.push(State {
                id: None,
                kf,
                age: 0,
                hits: 1,
                streak: 1,
                misses: 0,
                facing: v.abs(),
                confidence: d.confidence,
            });
        }
        self.tracks.retain(|t| t.misses <= cfg.max_age);
        for t in &mut self.tracks {
            if t.id.is_none() && t.streak >= cfg.min_hits {
                t.id = Some(self.next_id);
                self.next_id += 1;
            }
        }
        self.out.clear();
        for t in &self.tracks {
            if let Some(id) = t.id
                && (t.misses == 0 || cfg.output_coasting)
            {
                self.out.push(Track {
                    id,
                    bbox: t.kf.bbox(),
                    velocity: t.kf.velocity(),
                    age: t.age,
                    hits: t.hits,
                    misses: t.misses,
                    heading_confidence: (1.0 / (1.0 + (-t.facing).exp())) as f32,
                    confidence: t.confidence,
                });
            }
        }
        self.out.sort_unstable_by_key(|t| t.id);
        &self.out
    }

    /// The tracks output by the last [`Tracker::update`].
    pub fn tracks(&self) -> &[Track] {
        &self.out
    }

    /// Live tracks, tentative ones included.
    pub fn live(&self) -> usize {
        self.tracks.len()
    }

    /// Input counts.
    pub fn stats(&self) -> &TrackerStats {
        &self.stats
    }

    /// The settings.
    pub fn config(&self) -> &TrackerConfig {
        &self.config
    }
}

fn finite_box(b: &Box3) -> bool {
    b.center.iter().all(|v| v.is_finite())
        && [b.length, b.width, b.height, b.yaw]
            .iter()
            .all(|v| v.is_finite())
}

#[cfg(test)]
mod tests;
