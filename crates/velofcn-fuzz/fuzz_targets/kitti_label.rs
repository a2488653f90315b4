//! Any text as a KITTI `label_2` file: parsed or rejected, never a panic; every parsed label writes a line that
//! parses back.
#![no_main]

use libfuzzer_sys::fuzz_target;
use std::path::Path;
use velofcn_kitti::{parse_label_line, parse_labels};

fuzz_target!(|data: &[u8]| {
    let Ok(text) = std::str::from_utf8(data) else {
        return;
    };
    let path = Path::new("fuzz/label_2/000000.txt");
    if let Ok(labels) = parse_labels(text, path) {
        for l in &labels {
            let line = l.to_line();
            if let Err(e) = parse_label_line(&line, path, 1) {
                panic!("{line:?} written from {l:?} does not parse back: {e}");
            }
        }
    }
});
