//! Where the shipped files (`config/pipeline.toml`, `models/velofcn-sim.safetensors`) are, from
//! whatever folder a command runs in.

use std::path::{Path, PathBuf};

/// A file found by [`locate`], and how.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Located {
    /// The path to open.
    pub path: PathBuf,
    /// Where it was found: `"working folder"` or `"installation"`.
    pub from: &'static str,
}

/// Finds `path`: as given when it exists (absolute, or relative to the working folder); else,
/// for a relative path, beside the running executable's installation: in each folder above the
/// executable (a build's `target/release/` lies two below the repository root) and in its
/// `share/velofcn/` (an installed `bin/velofcn` with the files in `share/velofcn/`). `None`
/// when none exists; the caller reports `path` as given.
pub fn locate(path: &Path) -> Option<Located> {
    if path.exists() {
        return Some(Located {
            path: path.to_path_buf(),
            from: "working folder",
        });
    }
    if path.is_absolute() {
        return None;
    }
    let exe = std::env::current_exe().ok()?;
    locate_from(path, exe.parent()?)
}

fn locate_from(path: &Path, exe_dir: &Path) -> Option<Located> {
    exe_dir
        .ancestors()
        .flat_map(|a| [a.join(path), a.join("share/velofcn").join(path)])
        .find(|p| p.exists())
        .map(|path| Located {
            path,
            from: "installation",
        })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn files_are_found_above_the_executable_and_in_share() {
        let root = std::env::temp_dir().join(format!("velofcn_locate_{}", std::process::id()));
        let bin = root.join("target/release");
        std::fs::create_dir_all(&bin).unwrap();
        std::fs::create_dir_all(root.join("config")).unwrap();
        std::fs::write(root.join("config/p.toml"), "").unwrap();
        std::fs::create_dir_all(root.join("share/velofcn/models")).unwrap();
        std::fs::write(root.join("share/velofcn/models/m.bin"), "").unwrap();
        let found = locate_from(Path::new("config/p.toml"), &bin).unwrap();
        assert_eq!(found.path, root.join("config/p.toml"));
        assert_eq!(found.from, "installation");
        let found = locate_from(Path::new("models/m.bin"), &bin).unwrap();
        assert_eq!(found.path, root.join("share/velofcn/models/m.bin"));
        assert!(locate_from(Path::new("config/none.toml"), &bin).is_none());
        std::fs::remove_dir_all(&root).ok();
        let here = locate(Path::new("Cargo.toml")).unwrap();
        assert_eq!(here.from, "working folder");
    }
}
