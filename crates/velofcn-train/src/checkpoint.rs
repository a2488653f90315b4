//! Checkpoints: `<stem>.safetensors` (the model, loadable by `velofcn_fcn::Fcn::load`), `<stem>.json` (the run's
//! config, step, `n_bar` and metrics) and `<stem>.optim.safetensors` (the optimizer's moments), so that a run
//! resumes exactly where it stopped. Each file is written to a temporary name and renamed, so a reader never sees
//! a half-written checkpoint.

use std::collections::HashMap;
use std::path::{Path, PathBuf};

use safetensors::{Dtype, SafeTensors, tensor::TensorView};
use serde::{Deserialize, Serialize};
use velofcn_fcn::{Fcn, Gradients, LAYERS};

use crate::error::{Result, TrainError};
use crate::optim::Optimizer;
use crate::trainer::{StepReport, TrainConfig, ValReport};

/// The JSON beside the weights.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CheckpointMeta {
    /// Format tag.
    pub format: String,
    /// Updates done.
    pub step: u64,
    /// The `n_bar` of `w2`.
    pub n_bar: f64,
    /// Wall-clock seconds trained so far (over all resumes).
    pub elapsed_s: f64,
    /// The run's config.
    pub train: TrainConfig,
    /// The data source's config and description, as the caller gave it.
    pub data: serde_json::Value,
    /// The last step's report.
    pub last_step: Option<StepReport>,
    /// Validation reports, with the step they were taken at.
    pub validation: Vec<(u64, ValReport)>,
    /// Free-form notes (e.g. the command line).
    pub notes: Vec<String>,
}

/// The format tag of [`CheckpointMeta::format`].
pub const FORMAT: &str = "velofcn-train-checkpoint/1";

/// The three paths of a checkpoint stem: (model, json, optimizer).
pub fn paths(stem: &Path) -> (PathBuf, PathBuf, PathBuf) {
    let s = stem.as_os_str().to_string_lossy();
    let s = s.strip_suffix(".safetensors").unwrap_or(&s).to_string();
    (
        PathBuf::from(format!("{s}.safetensors")),
        PathBuf::from(format!("{s}.json")),
        PathBuf::from(format!("{s}.optim.safetensors")),
    )
}

fn io(path: &Path) -> impl FnOnce(std::io::Error) -> TrainError + '_ {
    move |source| TrainError::Io {
        path: path.to_path_buf(),
        source,
    }
}

fn write_atomic(path: &Path, bytes: &[u8]) -> Result<()> {
    if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir).map_err(io(dir))?;
    }
    let tmp = PathBuf::from(format!("{}.tmp", path.display()));
    std::fs::write(&tmp, bytes).map_err(io(&tmp))?;
    std::fs::rename(&tmp, path).map_err(io(path))
}

fn bad(path: &Path, reason: impl Into<String>) -> TrainError {
    TrainError::Checkpoint {
        path: path.to_path_buf(),
        reason: reason.into(),
    }
}

fn optim_bytes(opt: &Optimizer) -> Result<Vec<u8>> {
    let mut tensors: Vec<(String, Vec<u8>)> = Vec::new();
    for (which, g) in [("m", &opt.m), ("v", &opt.v)] {
        for (id, l) in LAYERS.iter().zip(g.layers()) {
            for (part, v) in [("weight", &l.weight), ("bias", &l.bias)] {
                tensors.push((
                    format!("{which}.{}.{part}", id.name()),
                    v.iter().flat_map(|x| x.to_le_bytes()).collect(),
                ));
            }
        }
    }
    let views = tensors
        .iter()
        .map(|(n, d)| TensorView::new(Dtype::F32, vec![d.len() / 4], d).map(|v| (n.as_str(), v)))
        .collect::<Result<Vec<_>, _>>()
        .map_err(|e| bad(Path::new("<optimizer>"), e.to_string()))?;
    let meta = HashMap::from([("t".to_string(), opt.t.to_string())]);
    safetensors::serialize(views, Some(meta))
        .map_err(|e| bad(Path::new("<optimizer>"), e.to_string()))
}

fn read_optim(path: &Path, opt: &mut Optimizer) -> Result<()> {
    let bytes = std::fs::read(path).map_err(io(path))?;
    let st = SafeTensors::deserialize(&bytes).map_err(|e| bad(path, e.to_string()))?;
    let (_, meta) = SafeTensors::read_metadata(&bytes).map_err(|e| bad(path, e.to_string()))?;
    let t = meta
        .metadata()
        .as_ref()
        .and_then(|m| m.get("t"))
        .and_then(|t| t.parse::<u64>().ok())
        .ok_or_else(|| bad(path, "no step count `t` in the metadata"))?;
    let fill = |which: &str, g: &mut Gradients| -> Result<()> {
        for (id, l) in LAYERS.iter().zip(g.layers_mut()) {
            for (part, v) in [("weight", &mut l.weight), ("bias", &mut l.bias)] {
                let name = format!("{which}.{}.{part}", id.name());
                let t = st
                    .tensor(&name)
                    .map_err(|_| bad(path, format!("missing tensor {name}")))?;
                if t.dtype() != Dtype::F32 || t.data().len() != 4 * v.len() {
                    return Err(bad(path, format!("tensor {name}: want {} f32", v.len())));
                }
                for (x, b) in v.iter_mut().zip(t.data().chunks_exact(4)) {
                    *x = f32::from_le_bytes([b[0], b[1], b[2], b[3]]);
                }
            }
        }
        Ok(())
    };
    fill("m", &mut opt.m)?;
    fill("v", &mut opt.v)?;
    opt.t = t;
    Ok(())
}

/// Writes the three files of a checkpoint at `stem`.
pub fn save(stem: &Path, fcn: &Fcn, opt: &Optimizer, meta: &CheckpointMeta) -> Result<()> {
    let (model, json, optim) = paths(stem);
    write_atomic(&model, &fcn.to_bytes()?)?;
    write_atomic(&optim, &optim_bytes(opt)?)?;
    let text = serde_json::to_string_pretty(meta).map_err(|e| bad(&json, e.to_string()))?;
    write_atomic(&json, text.as_bytes())
}

/// Reads a checkpoint: the model, its optimizer state and the JSON, checked against each other.
pub fn load(stem: &Path) -> Result<(Fcn, Optimizer, CheckpointMeta)> {
    let (model, json, optim) = paths(stem);
    let text = std::fs::read_to_string(&json).map_err(io(&json))?;
    let meta: CheckpointMeta =
        serde_json::from_str(&text).map_err(|e| bad(&json, e.to_string()))?;
    if meta.format != FORMAT {
        return Err(bad(
            &json,
            format!("format `{}`, expected `{FORMAT}`", meta.format),
        ));
    }
    let fcn = Fcn::load(&model)?;
    if fcn.config() != &meta.train.model {
        return Err(bad(
            &model,
            "the weights' config differs from the JSON's model config",
        ));
    }
    let mut opt = Optimizer::new(meta.train.optim, fcn.config())?;
    read_optim(&optim, &mut opt)?;
    if opt.t != meta.step {
        return Err(bad(
            &optim,
            format!("optimizer at step {}, JSON at step {}", opt.t, meta.step),
        ));
    }
    Ok((fcn, opt, meta))
}
