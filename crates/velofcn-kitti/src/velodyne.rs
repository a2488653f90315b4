//! Velodyne scans: little-endian float32 records `(x, y, z, reflectance)`, 16 bytes a point.

use crate::error::{KittiError, Result, write_file};
use std::path::{Path, PathBuf};

/// The `.bin` scans of a folder, sorted by name: of `dir/velodyne` when `dir` is a KITTI tree, else of `dir`.
pub fn velodyne_scans(dir: &Path) -> Result<Vec<PathBuf>> {
    let vel = dir.join("velodyne");
    let dir = if vel.is_dir() { vel.as_path() } else { dir };
    let mut out = Vec::new();
    for entry in std::fs::read_dir(dir).map_err(|e| KittiError::io(dir, e))? {
        let p = entry.map_err(|e| KittiError::io(dir, e))?.path();
        if p.extension().is_some_and(|e| e == "bin") {
            out.push(p);
        }
    }
    out.sort();
    Ok(out)
}

/// Bytes per point record.
pub const POINT_BYTES: usize = 16;

/// Decodes a scan's bytes. NaN and infinite values are kept as they are (the projection skips and counts them).
pub fn parse_velodyne(bytes: &[u8], path: &Path) -> Result<Vec<[f32; 4]>> {
    if !bytes.len().is_multiple_of(POINT_BYTES) {
        return Err(KittiError::TruncatedScan {
            path: path.to_path_buf(),
            len: bytes.len() as u64,
        });
    }
    let mut out = Vec::with_capacity(bytes.len() / POINT_BYTES);
    for rec in bytes.chunks_exact(POINT_BYTES) {
        let mut p = [0.0f32; 4];
        for (v, b) in p.iter_mut().zip(rec.chunks_exact(4)) {
            *v = f32::from_le_bytes([b[0], b[1], b[2], b[3]]);
        }
        out.push(p);
    }
    Ok(out)
}

/// Reads a `velodyne/NNNNNN.bin` scan: `bytes / 16` points. A size that is not a multiple of 16 is a
/// [`KittiError::TruncatedScan`]; an empty file is an empty scan.
pub fn read_velodyne(path: impl AsRef<Path>) -> Result<Vec<[f32; 4]>> {
    let path = path.as_ref();
    let bytes = std::fs::read(path).map_err(|e| KittiError::io(path, e))?;
    parse_velodyne(&bytes, path)
}

/// Encodes points as a scan's bytes.
pub fn velodyne_bytes(points: &[[f32; 4]]) -> Vec<u8> {
    let mut out = Vec::with_capacity(points.len() * POINT_BYTES);
    for p in points {
        for v in p {
            out.extend_from_slice(&v.to_le_bytes());
        }
    }
    out
}

/// Writes a scan in the velodyne `.bin` format.
pub fn write_velodyne(path: impl AsRef<Path>, points: &[[f32; 4]]) -> Result<()> {
    write_file(path.as_ref(), &velodyne_bytes(points))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn tmp(name: &str) -> std::path::PathBuf {
        let dir = std::env::temp_dir().join(format!("velofcn-kitti-vel-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        dir.join(name)
    }

    #[test]
    fn round_trip_keeps_every_bit_including_nan_and_inf() {
        let pts = vec![
            [1.5, -2.25, 0.125, 0.5],
            [f32::NAN, 0.0, 1.0, 0.0],
            [f32::INFINITY, f32::NEG_INFINITY, -0.0, 1.0],
            [-81.2, 33.3, -1.73, 0.28],
        ];
        let path = tmp("a.bin");
        write_velodyne(&path, &pts).unwrap();
        assert_eq!(std::fs::metadata(&path).unwrap().len(), 64);
        let back = read_velodyne(&path).unwrap();
        assert_eq!(back.len(), 4);
        for (a, b) in pts.iter().zip(&back) {
            for k in 0..4 {
                assert_eq!(a[k].to_bits(), b[k].to_bits());
            }
        }
    }

    #[test]
    fn known_bytes_decode_little_endian() {
        let mut bytes = Vec::new();
        for v in [1.0f32, 2.0, 3.0, 0.25] {
            bytes.extend_from_slice(&v.to_le_bytes());
        }
        assert_eq!(&bytes[..4], &[0, 0, 0x80, 0x3f]);
        assert_eq!(
            parse_velodyne(&bytes, Path::new("x")).unwrap(),
            vec![[1.0, 2.0, 3.0, 0.25]]
        );
        assert_eq!(velodyne_bytes(&[[1.0, 2.0, 3.0, 0.25]]), bytes);
    }

    #[test]
    fn truncated_empty_and_missing_scans() {
        let path = tmp("t.bin");
        std::fs::write(&path, [0u8; 35]).unwrap();
        match read_velodyne(&path) {
            Err(KittiError::TruncatedScan { path: p, len }) => {
                assert_eq!((p, len), (path.clone(), 35));
            }
            other => panic!("{other:?}"),
        }
        let msg = read_velodyne(&path).unwrap_err().to_string();
        assert!(msg.contains("t.bin") && msg.contains("35"), "{msg}");
        std::fs::write(&path, []).unwrap();
        assert!(read_velodyne(&path).unwrap().is_empty());
        let missing = tmp("missing.bin");
        match read_velodyne(&missing) {
            Err(KittiError::Missing { path: p }) => assert_eq!(p, missing),
            other => panic!("{other:?}"),
        }
    }
}
