//! Any text as a KITTI `calib` file: parsed or rejected, never a panic; a parsed calib writes text that parses
//! back.
#![no_main]

use libfuzzer_sys::fuzz_target;
use std::path::Path;
use velofcn_kitti::Calib;

fuzz_target!(|data: &[u8]| {
    let Ok(text) = std::str::from_utf8(data) else {
        return;
    };
    let path = Path::new("fuzz/calib/000000.txt");
    if let Ok(c) = Calib::parse(text, path) {
        let back = c.to_text();
        if let Err(e) = Calib::parse(&back, path) {
            panic!("{back:?} written from {c:?} does not parse back: {e}");
        }
    }
});
