//! Velodyne scans: little-endian float32 records `(x, y, z, reflectance)`, 16 bytes a point.

use crate::error::{KittiError, Result, write_file};
use std::path::Path;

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
