//! Any text as `config/pipeline.toml`: parsed and validated, or rejected, never a panic.
#![no_main]

use libfuzzer_sys::fuzz_target;
use std::path::Path;
use velofcn_config::PipelineConfig;

fuzz_target!(|data: &[u8]| {
    let Ok(text) = std::str::from_utf8(data) else {
        return;
    };
    if let Ok(c) = PipelineConfig::parse(text) {
        let _ = c.validate(Path::new("fuzz/pipeline.toml"));
    }
});
