//! The Python example's ctypes mirrors (`examples/python/velofcn_msgs.py`) must have the Rust
//! layouts and type names. Runs when `python3` is on the PATH.

use std::mem::{align_of, size_of};
use std::process::Command;

use velofcn_msgs::*;

#[test]
fn python_mirrors_match_rust() {
    let script = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/examples/python/velofcn_msgs.py"
    );
    let Ok(out) = Command::new("python3").arg(script).output() else {
        eprintln!("python3 not found: Python layout check skipped");
        return;
    };
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let text = String::from_utf8(out.stdout).unwrap();
    let rust: [(&str, usize, usize); 7] = [
        (
            "StageStamp",
            size_of::<StageStamp>(),
            align_of::<StageStamp>(),
        ),
        (
            "StageStats",
            size_of::<StageStats>(),
            align_of::<StageStats>(),
        ),
        (
            "FrameHeader",
            size_of::<FrameHeader>(),
            align_of::<FrameHeader>(),
        ),
        ("Detection", size_of::<Detection>(), align_of::<Detection>()),
        (
            "Detections",
            size_of::<Detections>(),
            align_of::<Detections>(),
        ),
        ("Track", size_of::<Track>(), align_of::<Track>()),
        ("Tracks", size_of::<Tracks>(), align_of::<Tracks>()),
    ];
    let names = type_names();
    let mut lines: Vec<&str> = text.lines().collect();
    let planes = lines.pop().unwrap_or_default();
    let names_rust: Vec<&str> = Plane::ALL.iter().map(|p| p.name()).collect();
    assert_eq!(
        planes,
        format!("planes {} box={BOX_MAP_PLANES}", names_rust.join(" ")),
        "point-map planes"
    );
    assert_eq!(lines.len(), rust.len());
    for ((line, (name, size, align)), (_, wire)) in lines.iter().zip(rust).zip(names) {
        let f: Vec<&str> = line.split(' ').collect();
        assert_eq!(f[0], name);
        assert_eq!(f[1], wire, "{name} type name");
        assert_eq!(f[2].parse::<usize>().unwrap(), size, "{name} size");
        assert_eq!(f[3].parse::<usize>().unwrap(), align, "{name} alignment");
    }
    // Spot-check offsets that differ between packings.
    assert!(text.contains(&format!(
        "stats={}",
        std::mem::offset_of!(FrameHeader, stats)
    )));
    assert!(text.contains(&format!("items={}", std::mem::offset_of!(Tracks, items))));
    assert!(text.contains(&format!("vx={}", std::mem::offset_of!(Track, vx))));
    assert!(text.contains(&format!(
        "confidence={}",
        std::mem::offset_of!(Detection, confidence)
    )));
}
