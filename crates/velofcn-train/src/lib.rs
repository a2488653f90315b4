//! # velofcn-train: training the paper's network
//!
//! - [`sample`]: a frame's point map and targets, from [`velofcn_geom::fill_targets`] (Car positive, Van and
//!   Truck ignored, every other point background, eq. (4) box targets).
//! - [`augment`]: the random rigid transform near identity applied before projection (paper, "Data
//!   Augmentation").
//! - [`loss`]: the weighted softmax objectness loss with `w1` (k = 4) and `w2 = n_bar / n(p)`, plus the weighted
//!   L2 box loss, and their gradients w.r.t. the network outputs.
//! - [`optim`]: Adam and SGD with momentum with a saveable state, warm-up + cosine learning-rate schedule.
//! - [`trainer`]: the step-by-step training state with a deterministic frame order and augmentation per seed.
//! - [`checkpoint`]: safetensors weights + JSON of config and metrics + optimizer state; resumable.
//! - [`kitti`]: frames from a KITTI `training/` tree with an id list.
//! - [`sim`]: frames from the simulator, on demand or pregenerated.
//! - [`config`]: the `config/train.toml` file.
//! - [`source`]: the [`FrameSource`] trait and in-memory frames.
#![warn(missing_docs)]

pub mod augment;
pub mod checkpoint;
pub mod config;
pub mod error;
pub mod heading;
pub mod kitti;
pub mod loss;
pub mod optim;
pub mod raydrop;
pub mod sample;
pub mod sim;
pub mod source;
#[cfg(test)]
mod testutil;
pub mod trainer;
pub mod val_ap;

pub use augment::{AugmentConfig, RigidTransform};
pub use checkpoint::CheckpointMeta;
pub use config::{KittiData, PseudoData, RunConfig, TrainFile};
pub use error::{Result, TrainError};
pub use kitti::{KittiSource, truth_from_labels};
pub use loss::{Loss, LossConfig, LossParts, cell_weights};
pub use optim::{OptimConfig, OptimKind, Optimizer};
pub use raydrop::{RayDrop, RayDropConfig};
pub use sample::{GroundTruth, LabelledView, Sample, TrainFrame};
pub use sim::{SimDataConfig, SimSource, truth_from_sim};
pub use source::{FrameSource, MemorySource, MixedSource, crop_to_front};
pub use trainer::{DatasetStats, StepReport, TrainConfig, Trainer, ValReport, dataset_stats};
pub use val_ap::ApAccumulator;
