//! Ray drop (not in the paper): empties cells of the projected point map and perturbs the kept ranges, so that a
//! network trained on clean simulated scans meets the holes and the noise of real ones. Applied to the map after
//! the projection and before the targets, so a dropped cell carries no loss, as a real hole does.
//!
//! Per frame: each filled cell is dropped with a probability drawn in `[0, max_cell_drop]`; with probability
//! `real_fraction`, the empty cells of a real scan's point map (one of `real_masks`, shifted by a random number of
//! columns) are emptied too; every kept point moves along its ray by a normal range noise plus a per-row (per-laser)
//! bias.

use std::path::PathBuf;

use rand::Rng;
use rand_distr::StandardNormal;
use serde::{Deserialize, Serialize};
use velofcn_geom::{PLANES, Plane, Projector};

use crate::error::{Result, TrainError};

/// `[train.raydrop]`: off by default (the shipped model was trained without it).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RayDropConfig {
    /// Apply it.
    pub enabled: bool,
    /// Upper bound of the per-frame probability that a filled cell is emptied.
    pub max_cell_drop: f64,
    /// A folder of real scans (KITTI `.bin`, or a KITTI tree with `velodyne/`), unlabelled, whose empty cells are
    /// copied onto simulated maps; none: random drop only.
    pub real_masks: Option<PathBuf>,
    /// Probability that a frame takes a real scan's empty cells.
    pub real_fraction: f64,
    /// Standard deviation of the range noise along each ray, metres.
    pub range_noise_sd: f64,
    /// Standard deviation of a per-row (per-laser) range bias, metres.
    pub row_bias_sd: f64,
}

impl Default for RayDropConfig {
    fn default() -> Self {
        Self {
            enabled: false,
            max_cell_drop: 0.3,
            real_masks: None,
            real_fraction: 0.5,
            range_noise_sd: 0.02,
            row_bias_sd: 0.03,
        }
    }
}

impl RayDropConfig {
    /// Rejects probabilities outside `[0, 1]` and negative or non-finite spreads, naming the key.
    pub fn validate(&self) -> Result<()> {
        let bad = |field, reason: String| Err(TrainError::Config { field, reason });
        for (field, v) in [
            ("raydrop.max_cell_drop", self.max_cell_drop),
            ("raydrop.real_fraction", self.real_fraction),
        ] {
            if !(0.0..=1.0).contains(&v) {
                return bad(field, format!("must be in [0, 1], got {v}"));
            }
        }
        crate::error::check_non_negative(&[
            ("raydrop.range_noise_sd", self.range_noise_sd),
            ("raydrop.row_bias_sd", self.row_bias_sd),
        ])
    }
}

/// The ray drop of a run, with the real scans' empty-cell masks loaded once.
#[derive(Debug, Clone)]
pub struct RayDrop {
    cfg: RayDropConfig,
    rows: usize,
    cols: usize,
    /// Per real scan, `rows * cols` flags: the cell was empty.
    masks: Vec<Vec<bool>>,
}

impl RayDrop {
    /// Validates `cfg` and, when enabled with `real_masks`, projects every scan there with `projector`.
    pub fn new(cfg: RayDropConfig, projector: &Projector) -> Result<Self> {
        cfg.validate()?;
        let (rows, cols) = (projector.rows(), projector.cols());
        let mut masks = Vec::new();
        if let (true, Some(dir)) = (cfg.enabled, &cfg.real_masks) {
            let mut map = vec![0.0f32; PLANES * rows * cols];
            for p in velofcn_kitti::velodyne_scans(dir)? {
                projector.project_into(&velofcn_kitti::read_velodyne(&p)?, &mut map)?;
                let m = &map[Plane::Mask.index() * rows * cols..][..rows * cols];
                masks.push(m.iter().map(|&v| v == 0.0).collect());
            }
            if masks.is_empty() {
                return Err(TrainError::Config {
                    field: "raydrop.real_masks",
                    reason: format!("{}: no .bin scans", dir.display()),
                });
            }
        }
        Ok(Self {
            cfg,
            rows,
            cols,
            masks,
        })
    }

    /// Whether it does anything.
    pub fn enabled(&self) -> bool {
        self.cfg.enabled
    }

    /// Real masks loaded.
    pub fn real_masks(&self) -> usize {
        self.masks.len()
    }

    /// Applies one frame's draw to `map` (`PLANES x rows x cols`, see [`Plane`]) with `rng`; returns the cells
    /// emptied. Nothing is allocated.
    pub fn apply(&self, map: &mut [f32], rng: &mut impl Rng) -> usize {
        let (rows, cols) = (self.rows, self.cols);
        let n = rows * cols;
        if !self.cfg.enabled || map.len() != PLANES * n {
            return 0;
        }
        let p = rng.random::<f64>() * self.cfg.max_cell_drop;
        let real =
            (!self.masks.is_empty() && rng.random::<f64>() < self.cfg.real_fraction).then(|| {
                (
                    &self.masks[rng.random_range(0..self.masks.len())],
                    rng.random_range(0..cols),
                )
            });
        let mut dropped = 0;
        for r in 0..rows {
            let bias = self.cfg.row_bias_sd * rng.sample::<f64, _>(StandardNormal);
            for c in 0..cols {
                let k = r * cols + c;
                if map[Plane::Mask.index() * n + k] == 0.0 {
                    continue;
                }
                let hole = real.is_some_and(|(m, shift)| m[r * cols + (c + shift) % cols]);
                if hole || rng.random::<f64>() < p {
                    for plane in Plane::ALL {
                        map[plane.index() * n + k] = 0.0;
                    }
                    dropped += 1;
                    continue;
                }
                let (x, y, z) = (
                    map[Plane::X.index() * n + k] as f64,
                    map[Plane::Y.index() * n + k] as f64,
                    map[Plane::Z.index() * n + k] as f64,
                );
                let range = (x * x + y * y + z * z).sqrt();
                let shift = bias + self.cfg.range_noise_sd * rng.sample::<f64, _>(StandardNormal);
                let f = if range > 0.0 {
                    (range + shift).max(0.1) / range
                } else {
                    1.0
                };
                map[Plane::X.index() * n + k] = (x * f) as f32;
                map[Plane::Y.index() * n + k] = (y * f) as f32;
                map[Plane::Z.index() * n + k] = (z * f) as f32;
                map[Plane::D.index() * n + k] = ((x * f).hypot(y * f)) as f32;
            }
        }
        dropped
    }
}

#[cfg(test)]
mod tests;
