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
        let ids: Vec<String> = crate::velodyne_scans(&root.join("velodyne"))?
            .iter()
            .filter_map(|p| Some(p.file_stem()?.to_str()?.to_string()))
            .collect();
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
        let known: std::collections::HashSet<&str> = self.ids.iter().map(String::as_str).collect();
        if let Some(id) = ids.iter().find(|id| !known.contains(id.as_str())) {
            return Err(self.unknown(id));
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::label::{ObjectType, parse_label_line, write_labels};
    use crate::velodyne::write_velodyne;

    fn tree(name: &str, labels: bool) -> PathBuf {
        let root =
            std::env::temp_dir().join(format!("velofcn-kitti-ds-{name}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&root);
        let mut subs = vec!["velodyne", "calib"];
        if labels {
            subs.push("label_2");
        }
        for s in subs {
            std::fs::create_dir_all(root.join(s)).unwrap();
        }
        root
    }

    #[test]
    fn lists_sorted_ids_and_reads_frames() {
        let root = tree("ok", true);
        let car = parse_label_line(
            "Car 0.00 0 1.74 741.18 168.83 792.25 208.43 1.70 1.63 4.08 7.24 1.55 33.20 1.95",
            Path::new("x"),
            1,
        )
        .unwrap();
        for (id, n) in [("000002", 3usize), ("000000", 0), ("000001", 1)] {
            write_velodyne(
                root.join(format!("velodyne/{id}.bin")),
                &vec![[1.0, 2.0, 3.0, 0.5]; n],
            )
            .unwrap();
            write_labels(root.join(format!("label_2/{id}.txt")), &vec![car; n]).unwrap();
            Calib::kitti_like()
                .write(root.join(format!("calib/{id}.txt")))
                .unwrap();
        }
        std::fs::write(root.join("velodyne/readme.txt"), "not a scan").unwrap();
        let ds = Dataset::open(&root).unwrap();
        assert_eq!(ds.ids(), ["000000", "000001", "000002"]);
        assert_eq!(ds.len(), 3);
        let f = ds.frame("000002").unwrap();
        assert_eq!(
            (f.id.as_str(), f.points.len(), f.labels.len()),
            ("000002", 3, 3)
        );
        assert_eq!(f.labels[0].kind, ObjectType::Car);
        assert_eq!(f.calib, Calib::kitti_like());
        assert!(ds.frame("000000").unwrap().points.is_empty());

        std::fs::write(root.join("split.txt"), "000002\n\n000000\n").unwrap();
        let ids = Dataset::read_id_list(root.join("split.txt")).unwrap();
        assert_eq!(ids, ["000002", "000000"]);
        let sub = ds.select(&ids).unwrap();
        assert_eq!(sub.ids(), ["000002", "000000"]);
        // A selection of a selection (ids no longer sorted) still checks membership right.
        let subsub = sub.select(&["000000".to_string()]).unwrap();
        assert_eq!(subsub.ids(), ["000000"]);
        assert!(sub.select(&["000001".to_string()]).is_err());
        assert!(matches!(
            ds.select(&["000009".to_string()]),
            Err(KittiError::UnknownFrame { .. })
        ));
        std::fs::write(root.join("bad.txt"), "000002\n000000 000001\n").unwrap();
        assert!(matches!(
            Dataset::read_id_list(root.join("bad.txt")),
            Err(KittiError::Parse { line: 2, .. })
        ));

        // A missing label file of a listed frame is an error naming it.
        std::fs::remove_file(root.join("label_2/000001.txt")).unwrap();
        match ds.frame("000001") {
            Err(KittiError::Missing { path }) => assert!(path.ends_with("label_2/000001.txt")),
            other => panic!("{other:?}"),
        }
        std::fs::remove_dir_all(&root).unwrap();
    }

    #[test]
    fn trees_without_labels_or_velodyne() {
        let root = tree("nolabels", false);
        write_velodyne(root.join("velodyne/000005.bin"), &[[1.0, 0.0, 0.0, 0.0]]).unwrap();
        Calib::kitti_like()
            .write(root.join("calib/000005.txt"))
            .unwrap();
        let ds = Dataset::open(&root).unwrap();
        assert!(!ds.has_labels());
        assert!(ds.frame("000005").unwrap().labels.is_empty());
        std::fs::remove_dir_all(root.join("velodyne")).unwrap();
        assert!(matches!(
            Dataset::open(&root),
            Err(KittiError::NotADataset { .. })
        ));
        assert!(matches!(
            Dataset::open(root.join("nowhere")),
            Err(KittiError::Missing { .. })
        ));
        std::fs::remove_dir_all(&root).unwrap();
    }
}
