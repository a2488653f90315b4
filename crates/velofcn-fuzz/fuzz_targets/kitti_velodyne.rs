//! Any bytes as a KITTI velodyne `.bin` scan: `len / 16` points when the length is a multiple of 16, else an
//! error; the points write back to the same bytes.
#![no_main]

use libfuzzer_sys::fuzz_target;
use std::path::Path;
use velofcn_kitti::{POINT_BYTES, parse_velodyne, velodyne_bytes};

fuzz_target!(|data: &[u8]| {
    let path = Path::new("fuzz/velodyne/000000.bin");
    match parse_velodyne(data, path) {
        Ok(points) => {
            assert_eq!(points.len() * POINT_BYTES, data.len());
            assert_eq!(velodyne_bytes(&points), data);
        }
        Err(_) => assert!(!data.len().is_multiple_of(POINT_BYTES)),
    }
});
