//! The file names of one evaluation run, so that runs written into one folder do not collide: each name carries
//! the data set (with its frame count) and the detection stage.
//!
//! ```
//! use velofcn_eval::RunNames;
//! let n = RunNames::new("kitti", 13, "-pipeline");
//! assert_eq!(n.metrics(), "kitti13-metrics-pipeline.json");
//! assert_eq!(n.results_dir(), "kitti13-data-pipeline");
//! assert_eq!(n.pr_prefix(), "kitti13-"); // kitti13-pr_bev_0.7-pipeline.png
//! assert_eq!(n.figure_prefix("000008"), "kitti-000008"); // kitti-000008-c_candidates-pipeline.png
//! ```

use std::path::Path;

/// The names of a run on `frames` frames of data set `name`, with detection stage suffix `stage` (`-pipeline`,
/// or empty).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct RunNames {
    /// The data set's name, file-safe.
    pub name: String,
    /// The number of frames evaluated.
    pub frames: usize,
    /// The stage's suffix, file-safe: `-pipeline`, `-results`, or empty.
    pub stage: String,
}

impl RunNames {
    /// Names for data set `name`, `frames` frames, stage suffix `stage` (both made file-safe with
    /// [`file_safe`]).
    pub fn new(name: &str, frames: usize, stage: &str) -> Self {
        Self {
            name: file_safe(name),
            frames,
            stage: file_safe(stage),
        }
    }

    /// The set: the name and the frame count, `kitti13`, or `sim-seed7-500` when the name ends in a digit.
    pub fn set(&self) -> String {
        if self.name.ends_with(|c: char| c.is_ascii_digit()) {
            format!("{}-{}", self.name, self.frames)
        } else {
            format!("{}{}", self.name, self.frames)
        }
    }

    /// The report, `{set}-metrics{stage}.json`.
    pub fn metrics(&self) -> String {
        format!("{}-metrics{}.json", self.set(), self.stage)
    }

    /// The folder of result files, `{set}-data{stage}`.
    pub fn results_dir(&self) -> String {
        format!("{}-data{}", self.set(), self.stage)
    }

    /// The prefix of the PR curves ([`crate::Report::write_pr_curves`], with [`RunNames::stage`] as suffix).
    pub fn pr_prefix(&self) -> String {
        format!("{}-", self.set())
    }

    /// The prefix of frame `id`'s Fig. 1 panels ([`crate::plot::write_fig1`], with [`RunNames::stage`] as
    /// suffix), `{name}-{id}`.
    pub fn figure_prefix(&self, id: &str) -> String {
        format!("{}-{}", self.name, file_safe(id))
    }

    /// A data folder's default name: its own, or its parent's when it is `training` or `testing` (`kitti` for
    /// `../shared/data/kitti/training`).
    pub fn data_name(data: &Path) -> String {
        let abs = std::fs::canonicalize(data).unwrap_or_else(|_| data.to_path_buf());
        let mut names = abs
            .iter()
            .rev()
            .filter_map(|c| c.to_str())
            .filter(|c| *c != "/");
        let name = match names.next() {
            Some("training" | "testing") => names.next(),
            other => other,
        };
        file_safe(name.unwrap_or("data"))
    }
}

/// `name` with every character outside `[A-Za-z0-9._-]` replaced by `_`.
pub fn file_safe(name: &str) -> String {
    name.chars()
        .map(|c| {
            if c.is_ascii_alphanumeric() || "._-".contains(c) {
                c
            } else {
                '_'
            }
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_carry_the_data_set_its_size_and_the_stage() {
        assert_eq!(
            RunNames::data_name(Path::new("/no/such/kitti/training")),
            "kitti"
        );
        assert_eq!(
            RunNames::data_name(Path::new("/no/such/h7/training/")),
            "h7"
        );
        assert_eq!(RunNames::data_name(Path::new("/no/such/my set")), "my_set");
        let sim = RunNames::new("sim-seed7", 500, "");
        assert_eq!(sim.metrics(), "sim-seed7-500-metrics.json");
        assert_eq!(sim.figure_prefix("000000"), "sim-seed7-000000");
        let odd = RunNames::new("a/b", 2, "-my tune");
        assert_eq!((odd.set(), odd.stage.as_str()), ("a_b2".into(), "-my_tune"));
    }
}
