//! Any text as a ros-drivers YAML calibration: parsed or rejected, never a panic; a parsed calibration writes
//! YAML that parses back to an equal value.
#![no_main]

use libfuzzer_sys::fuzz_target;
use std::path::Path;
use velofcn_velodyne::Calibration;

fuzz_target!(|data: &[u8]| {
    let Ok(text) = std::str::from_utf8(data) else {
        return;
    };
    let path = Path::new("fuzz.yaml");
    if let Ok(c) = Calibration::from_yaml(text, path) {
        let back = c.to_yaml();
        match Calibration::from_yaml(&back, path) {
            Ok(d) => assert_eq!(c, d, "{back}"),
            Err(e) => panic!("{back:?} does not parse back: {e}"),
        }
    }
});
