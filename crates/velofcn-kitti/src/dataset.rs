//! A KITTI object `training/` (or `testing/`) tree: `velodyne/ID.bin`, `calib/ID.txt` and, for training,
//! `label_2/ID.txt`.

use crate::calib::Calib;
use crate::error::{KittiError, Result, read_text};
use crate::label::{Label, read_labels};
use crate::velodyne::read_velodyne;
use std::path::{Path, PathBuf};

/// One frame read from a [`Dataset`].
#[derive(Debug, Clone)]
pub struct Frame {
    /// The frame id (the file stem, e.g. `000008`).
    pub id: String,
    /// The scan, `(x, y, z, reflectance)` in the velodyne frame.
    pub points: Vec<[f32; 4]>,
    /// The labels; empty for a tree without `label_2/`.
    pub labels: Vec<Label>,
    /// The calibration.
    pub calib: Calib,
}

/// The listing of a KITTI tree. Frame ids are the stems of `velodyne/*.bin`, sorted.
#[derive(Debug, Clone)]
pub struct Dataset {
    root: PathBuf,
    ids: Vec<String>,
    has_labels: bool,
}

impl Dataset {
    /// Lists a KITTI tree. `velodyne/` and `calib/` must exist; `label_2/` is optional (the `testing/` split has
    /// none), see [`Dataset::has_labels`]. Files are only read by [`Dataset::frame`].
    pub fn open(root: impl AsRef<Path>) -> Result<Self> {
        let root = root.as_ref().to_path_buf();
        if !root.is_dir() {
            return Err(if root.exists() {
                KittiError::NotADataset {
                    path: root,
                    reason: "not a directory".into(),
                }
            } else {
                KittiError::Missing { path: root }
            });
        }
        for sub in ["velodyne", "calib"] {
            if !root.join(sub).is_dir() {
                return Err(KittiError::NotADataset {
                    path: root,
                    reason: format!("no `{sub}/` directory"),
                });
            }
        }
        let vel = root.join("velodyne");
        let mut ids = Vec::new();
        for entry in std::fs::read_dir(&vel).map_err(|e| KittiError::io(&vel, e))? {
            let entry = entry.map_err(|e| KittiError::io(&vel, e))?;
            let p = entry.path();
            if p.extension().is_some_and(|e| e == "bin")
                && let Some(stem) = p.file_stem().and_then(|s| s.to_str())
            {
                ids.push(stem.to_string());
            }
        }
        ids.sort();
        let has_labels = root.join("label_2").is_dir();
        Ok(Self {
            root,
            ids,
            has_labels,
        })
    }

    /// The same tree restricted to `ids` (e.g. from [`Dataset::read_id_list`]), in the given order. Every id must
    /// be in the tree.
    pub fn select(&self, ids: &[String]) -> Result<Self> {
        for id in ids {
            if self.ids.binary_search(id).is_err() {
                return Err(self.unknown(id));
            }
        }
        Ok(Self {
            root: self.root.clone(),
            ids: ids.to_vec(),
            has_labels: self.has_labels,
        })
    }

    /// Reads an id list such as KITTI's `ImageSets/train.txt`: one id a line, blank lines skipped.
    pub fn read_id_list(path: impl AsRef<Path>) -> Result<Vec<String>> {
        let path = path.as_ref();
        let text = read_text(path)?;
        let mut ids = Vec::new();
        for (i, line) in text.lines().enumerate() {
            let mut toks = line.split_whitespace();
            match (toks.next(), toks.next()) {
                (None, _) => {}
                (Some(id), None) => ids.push(id.to_string()),
                (Some(_), Some(_)) => {
                    return Err(KittiError::parse(
                        path,
                        i + 1,
                        "id",
                        "expected one id on the line",
                    ));
                }
            }
        }
        Ok(ids)
    }

    /// The tree's root directory.
    pub fn root(&self) -> &Path {
        &self.root
    }

    /// The frame ids, sorted (or in the order given to [`Dataset::select`]).
    pub fn ids(&self) -> &[String] {
        &self.ids
    }

    /// Number of frames.
    pub fn len(&self) -> usize {
        self.ids.len()
    }

    /// Whether the tree has no frames.
    pub fn is_empty(&self) -> bool {
        self.ids.is_empty()
    }

    /// Whether the tree has a `label_2/` directory.
    pub fn has_labels(&self) -> bool {
        self.has_labels
    }

    /// `velodyne/ID.bin`.
    pub fn velodyne_path(&self, id: &str) -> PathBuf {
        self.root.join("velodyne").join(format!("{id}.bin"))
    }

    /// `label_2/ID.txt`.
    pub fn label_path(&self, id: &str) -> PathBuf {
        self.root.join("label_2").join(format!("{id}.txt"))
    }

    /// `calib/ID.txt`.
    pub fn calib_path(&self, id: &str) -> PathBuf {
        self.root.join("calib").join(format!("{id}.txt"))
    }

    fn unknown(&self, id: &str) -> KittiError {
        KittiError::UnknownFrame {
            path: self.root.clone(),
            id: id.to_string(),
        }
    }

    /// Reads one frame's scan, labels (when the tree has `label_2/`; a missing label file is then an error) and
    /// calibration.
    pub fn frame(&self, id: &str) -> Result<Frame> {
        if !self.ids.iter().any(|i| i == id) {
            return Err(self.unknown(id));
        }
        let labels = if self.has_labels {
            read_labels(self.label_path(id))?
        } else {
            Vec::new()
        };
        Ok(Frame {
            id: id.to_string(),
            points: read_velodyne(self.velodyne_path(id))?,
            labels,
            calib: Calib::read(self.calib_path(id))?,
        })
    }
}
