//! Any text as a Velodyne `db.xml` calibration: parsed or rejected, never a panic. The db.xml parser is private
//! to velofcn-velodyne and reached through `Calibration::load` of a `.xml` file, so each input is written to a
//! file of this process first (in /dev/shm where there is one).
#![no_main]

use libfuzzer_sys::fuzz_target;
use std::path::PathBuf;
use velofcn_velodyne::Calibration;

fn file() -> &'static PathBuf {
    static P: std::sync::OnceLock<PathBuf> = std::sync::OnceLock::new();
    P.get_or_init(|| {
        let shm = std::path::Path::new("/dev/shm");
        let dir = if shm.is_dir() {
            shm.to_path_buf()
        } else {
            std::env::temp_dir()
        };
        dir.join(format!("velofcn-fuzz-dbxml-{}.xml", std::process::id()))
    })
}

fuzz_target!(|data: &[u8]| {
    if std::str::from_utf8(data).is_err() {
        return;
    }
    let path = file();
    std::fs::write(path, data).expect("write the input");
    if let Ok(c) = Calibration::load(path) {
        // a db.xml calibration is also a YAML one
        Calibration::from_yaml(&c.to_yaml(), path).expect("YAML of a db.xml calibration parses");
    }
});
