//! How realistic simulated scans are: a simulated KITTI tree against a real one, statistic by statistic.
//!
//! Each tree ([`measure_tree`]) is read frame by frame; each scan is projected with the default projector (the
//! 64 x 512 front-view point map of eq. 1, planes in [`velofcn_geom::Plane`] order) and the statistics are
//! pooled over the tree's frames:
//!
//! | statistic | what is measured | distance |
//! |---|---|---|
//! | row fill | per row, filled cells over all its cells | mean over rows of the absolute difference |
//! | empty runs along rows | lengths of the maximal runs of empty cells along each row (a wholly empty row is one run of 512) | Wasserstein-1 of log2(length), in doublings |
//! | empty cells in cars | per Car label, the share of its cells that are empty or see past the box ([`cars`]) | per distance bin, Wasserstein-1 of the per-car shares; mean over bins |
//! | points per car | per Car label, the raw scan's points inside its box | per distance bin, Wasserstein-1 of log10(1 + points), in decades; mean over bins |
//! | range | the horizontal range `d` of every map point, 1 m bins to 150 m | Wasserstein-1, metres |
//! | farthest return per row | per row, its largest `d`, averaged over frames | mean over rows of the absolute difference, metres |
//! | ego shadow | per column, the empty rows below its lowest filled cell, averaged over frames | mean over columns of the absolute difference, rows |
//! | ground height, roughness | per frame, the 5th percentile of `z` ahead and the spread around it ([`ground`]) | Wasserstein-1 of the per-frame values, metres |
//! | intensity | the reflectance of every map point, 50 bins over 0..1 | Wasserstein-1 |
//!
//! Every distance is 0 for identical inputs and grows as one distribution moves away from the other. The car
//! statistics come from labelled frames only (`label_2/ID.txt` exists); unlabelled frames skip them.
//! [`compare`] gives each statistic a summary per tree, the distance and a one-line verdict; [`write_report`]
//! writes every number as JSON and draws one panel per statistic ([`picture`]).

pub mod cars;
mod compare;
pub mod dist;
pub mod ground;
pub mod map;
pub mod picture;
mod tree;

pub use cars::CarSample;
pub use compare::{Comparison, compare, format_table};
pub use dist::Histogram;
pub use ground::GroundSample;
pub use map::MapStats;
pub use tree::{StatsBuilder, TreeStats, measure_tree};

use crate::EvalError;
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

/// Errors of the realism measurement. Each names the file or folder.
#[derive(Debug, thiserror::Error)]
pub enum RealismError {
    /// A KITTI file or tree could not be read.
    #[error(transparent)]
    Kitti(#[from] velofcn_kitti::KittiError),
    /// The report or the picture could not be written.
    #[error(transparent)]
    Eval(#[from] EvalError),
    /// The projector rejected its config or buffer.
    #[error(transparent)]
    Geom(#[from] velofcn_geom::GeomError),
    /// A tree without any scan.
    #[error("{path}: no velodyne scans (*.bin) in this tree")]
    NoScans {
        /// The `velodyne/` folder.
        path: PathBuf,
    },
}

/// Both trees' statistics and their comparison: what `realism.json` holds.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RealismReport {
    /// The real tree.
    pub real: TreeStats,
    /// The simulated tree.
    pub sim: TreeStats,
    /// One row per statistic.
    pub statistics: Vec<Comparison>,
}

impl RealismReport {
    /// Compares `sim` with `real`.
    pub fn new(real: TreeStats, sim: TreeStats) -> Self {
        let statistics = compare(&real, &sim);
        Self {
            real,
            sim,
            statistics,
        }
    }

    /// What the car statistics could not use: one line per tree whose frames are (partly) unlabelled.
    pub fn skipped(&self) -> Vec<String> {
        [("real", &self.real), ("sim", &self.sim)]
            .iter()
            .filter(|(_, t)| t.labelled_frames < t.frames)
            .map(|(which, t)| {
                format!(
                    "{which}: {} of {} frames unlabelled; the car statistics skip them",
                    t.frames - t.labelled_frames,
                    t.frames
                )
            })
            .collect()
    }
}

/// Writes `out/realism.json` (every number of the report) and `out/realism.png` (one panel per statistic), making
/// `out` if needed; returns the two paths.
pub fn write_report(
    out: &Path,
    report: &RealismReport,
) -> Result<(PathBuf, PathBuf), RealismError> {
    std::fs::create_dir_all(out).map_err(|e| EvalError::io(out, e))?;
    let json = out.join("realism.json");
    let text = serde_json::to_string_pretty(report).map_err(|e| EvalError::Json {
        path: json.clone(),
        source: e,
    })?;
    std::fs::write(&json, text).map_err(|e| EvalError::io(&json, e))?;
    let png = out.join("realism.png");
    picture::draw(report).save_png(&png)?;
    Ok((json, png))
}

#[cfg(test)]
mod tests;
