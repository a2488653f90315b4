//! The training config file (`config/train.toml`): the run, the data, and the command's own settings.

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use crate::error::{Result, TrainError};
use crate::sim::SimDataConfig;
use crate::trainer::TrainConfig;

/// A KITTI `training/` tree with a train/val split by frame-id lists.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct KittiData {
    /// The `training/` directory (with `velodyne/`, `label_2/`, `calib/`).
    pub dir: PathBuf,
    /// Ids to train on (one per line); all frames when absent.
    pub train_ids: Option<PathBuf>,
    /// Ids to validate on; no validation when absent.
    pub val_ids: Option<PathBuf>,
}

/// Self-training: a KITTI tree of real scans whose labels the model itself wrote (`velofcn detect
/// --pseudo-labels`), mixed among the simulated training frames.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PseudoData {
    /// The `training/` tree (`velodyne/`, `calib/`, `label_2/`).
    pub dir: PathBuf,
    /// Share of the training frames drawn from it, in (0, 1); its few scans are repeated to make it up.
    pub fraction: f64,
}

/// How the command runs: where checkpoints go, how often, for how long.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RunConfig {
    /// Checkpoint stem: writes `<out>.safetensors`, `<out>.json`, `<out>.optim.safetensors`.
    pub out: PathBuf,
    /// Stop (with a final checkpoint) after this many minutes of training (0 = no limit).
    pub max_minutes: f64,
    /// Write a checkpoint every this many minutes.
    pub checkpoint_minutes: f64,
    /// Validation frames (taken from the validation set's start).
    pub val_frames: usize,
    /// Render simulated training frames into memory before training instead of on demand.
    pub pregenerate: bool,
    /// Threads for the network's matrix products (0 = all cores).
    pub threads: usize,
}

impl Default for RunConfig {
    fn default() -> Self {
        Self {
            out: PathBuf::from("models/velofcn-sim"),
            max_minutes: 0.0,
            checkpoint_minutes: 5.0,
            val_frames: 20,
            pregenerate: true,
            threads: 0,
        }
    }
}

/// The whole file. `kitti` set means training on KITTI; otherwise on the simulator (`sim_train`, `sim_val`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct TrainFile {
    /// The run: model, loss, augmentation, optimizer, steps, seed.
    pub train: TrainConfig,
    /// Command settings.
    pub run: RunConfig,
    /// Simulated training frames.
    pub sim_train: SimDataConfig,
    /// Simulated validation frames (a disjoint index range).
    pub sim_val: SimDataConfig,
    /// A KITTI tree instead of the simulator.
    pub kitti: Option<KittiData>,
    /// Pseudo-labelled real scans mixed among the simulated frames (not with `kitti`).
    pub pseudo: Option<PseudoData>,
}

impl Default for TrainFile {
    fn default() -> Self {
        Self {
            train: TrainConfig::default(),
            run: RunConfig::default(),
            sim_train: SimDataConfig::default(),
            sim_val: SimDataConfig {
                first: 1 << 32,
                count: 100,
                ..SimDataConfig::default()
            },
            kitti: None,
            pseudo: None,
        }
    }
}

impl TrainFile {
    /// Parses TOML text; unknown keys are errors naming the key.
    pub fn parse(text: &str, path: &Path) -> Result<Self> {
        let f: TrainFile = toml::from_str(text).map_err(|e| TrainError::Checkpoint {
            path: path.to_path_buf(),
            reason: e.to_string(),
        })?;
        f.validate()?;
        Ok(f)
    }

    /// Reads and parses a file.
    pub fn read(path: &Path) -> Result<Self> {
        let text = std::fs::read_to_string(path).map_err(|source| TrainError::Io {
            path: path.to_path_buf(),
            source,
        })?;
        Self::parse(&text, path)
    }

    /// Checks the parts, and that simulated validation frames do not overlap the training frames.
    pub fn validate(&self) -> Result<()> {
        self.train.validate()?;
        let (t, v) = (&self.sim_train, &self.sim_val);
        let overlap = t.seed == v.seed
            && t.first < v.first + v.count as u64
            && v.first < t.first + t.count as u64;
        if self.kitti.is_none() && overlap && v.count > 0 {
            return Err(TrainError::Config {
                field: "sim_val",
                reason: "validation frames overlap the training frames".into(),
            });
        }
        if let Some(p) = &self.pseudo {
            if self.kitti.is_some() {
                return Err(TrainError::Config {
                    field: "pseudo",
                    reason: "mixes into simulated frames; not with [kitti]".into(),
                });
            }
            if !(p.fraction > 0.0 && p.fraction < 1.0) {
                return Err(TrainError::Config {
                    field: "pseudo.fraction",
                    reason: format!("{} is not in (0, 1)", p.fraction),
                });
            }
        }
        if !(self.run.max_minutes.is_finite() && self.run.max_minutes >= 0.0) {
            return Err(TrainError::Config {
                field: "run.max_minutes",
                reason: "must be >= 0".into(),
            });
        }
        if !(self.run.checkpoint_minutes.is_finite() && self.run.checkpoint_minutes > 0.0) {
            return Err(TrainError::Config {
                field: "run.checkpoint_minutes",
                reason: "must be > 0".into(),
            });
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_shipped_config_parses_and_unknown_keys_fail() {
        let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../config/train.toml");
        let f = TrainFile::read(&path).unwrap();
        assert!(f.kitti.is_none());
        let bad = TrainFile::parse("[train]\nsede = 3\n", Path::new("x.toml"));
        assert!(bad.unwrap_err().to_string().contains("sede"));
        let overlap = "[sim_val]\nfirst = 10\n";
        assert!(TrainFile::parse(overlap, Path::new("x.toml")).is_err());
        let pseudo = "[pseudo]\ndir = \"p\"\nfraction = 0.2\n";
        let f = TrainFile::parse(pseudo, Path::new("x.toml")).unwrap();
        assert_eq!(f.pseudo.map(|p| p.fraction), Some(0.2));
        let over = "[pseudo]\ndir = \"p\"\nfraction = 1.0\n";
        let e = TrainFile::parse(over, Path::new("x.toml")).unwrap_err();
        assert!(e.to_string().contains("pseudo.fraction"), "{e}");
        let both = "[pseudo]\ndir = \"p\"\nfraction = 0.2\n[kitti]\ndir = \"k\"\n";
        assert!(TrainFile::parse(both, Path::new("x.toml")).is_err());
    }
}
