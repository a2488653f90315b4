//! The real `velofcn detect` on simulated scans: a KITTI tree (camera frame) and a flat folder of `.bin` scans
//! as `velofcn decode` writes them (lidar frame), with a sparse scan that is warned about and a truncated one
//! whose error names the file.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

fn velofcn(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_velofcn"))
        .args(args)
        .output()
        .unwrap()
}

fn ok(args: &[&str]) -> Output {
    let out = velofcn(args);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    out
}

fn temp_dir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("velofcn-detect-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn repo(rel: &str) -> String {
    format!("{}/../../{rel}", env!("CARGO_MANIFEST_DIR"))
}

fn s(p: &Path) -> &str {
    p.to_str().unwrap()
}

/// Checks OUT for `ids`: parsed result files, PNGs, the summary; returns the summary.
fn check_out(out: &Path, ids: &[&str], frame: &str) -> serde_json::Value {
    for id in ids {
        let txt = out.join(format!("data/{id}.txt"));
        let labels = velofcn_kitti::read_labels(&txt).unwrap();
        for l in &labels {
            assert_eq!(l.kind, velofcn_kitti::ObjectType::Car);
            assert!(
                l.score.is_some() && l.dimensions.iter().all(|d| *d > 0.5),
                "{l:?}"
            );
        }
        let png = std::fs::read(out.join(format!("bev/{id}.png"))).unwrap();
        assert_eq!(&png[..8], b"\x89PNG\r\n\x1a\n");
    }
    let json: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap()).unwrap();
    assert_eq!(json["frames"], ids.len());
    assert_eq!(json["boxes_frame"], frame);
    let per_frame = json["per_frame"].as_array().unwrap();
    let total: u64 = per_frame
        .iter()
        .map(|f| f["detections"].as_u64().unwrap())
        .sum();
    assert_eq!(json["detections"].as_u64().unwrap(), total);
    assert!(json["mean_ms"]["network"].as_f64().unwrap() > 0.0);
    json
}

#[test]
fn detect_writes_results_pictures_and_a_summary() {
    let dir = temp_dir("run");
    let sim = dir.join("sim");
    ok(&["simulate", "--out", s(&sim), "--frames", "2", "--quiet"]);
    let config = repo("config/pipeline.toml");
    let model = repo("models/velofcn-sim.safetensors");

    // A KITTI tree with calib/: camera-frame results, which eval reads.
    let tree = sim.join("training");
    let out = dir.join("tree");
    ok(&[
        "detect",
        "--data",
        s(&tree),
        "--out",
        s(&out),
        "--config",
        &config,
        "--model",
        &model,
    ]);
    let json = check_out(&out, &["000000", "000001"], "camera");
    assert!(json["detections"].as_u64().unwrap() > 0, "{json}");
    assert_eq!(json["sparse_frames"], 0);

    // A flat folder, as `velofcn decode --out` writes it, plus a sparse scan: lidar-frame results, a warning.
    let flat = dir.join("flat");
    std::fs::create_dir_all(&flat).unwrap();
    for id in ["000000", "000001"] {
        std::fs::copy(
            tree.join(format!("velodyne/{id}.bin")),
            flat.join(format!("{id}.bin")),
        )
        .unwrap();
    }
    // 200 points on a line ahead: a few hundred cells at most.
    let sparse: Vec<[f32; 4]> = (0..200)
        .map(|i| [5.0 + i as f32 * 0.1, 0.0, -1.0, 0.5])
        .collect();
    velofcn_kitti::write_velodyne(flat.join("000002.bin"), &sparse).unwrap();
    let out = dir.join("flat-out");
    let run = ok(&[
        "detect",
        "--data",
        s(&flat),
        "--out",
        s(&out),
        "--config",
        &config,
    ]);
    let json = check_out(&out, &["000000", "000001", "000002"], "lidar");
    assert_eq!(json["sparse_frames"], 1);
    let stderr = String::from_utf8_lossy(&run.stderr);
    assert!(
        stderr.contains("warning") && stderr.contains("000002.bin") && stderr.contains("64-laser"),
        "{stderr}"
    );
    // Lidar-frame lines: no 2D box, the box on the ground ahead of or beside the sensor.
    let labels = velofcn_kitti::read_labels(out.join("data/000000.txt")).unwrap();
    assert!(!labels.is_empty());
    for l in &labels {
        assert_eq!(l.bbox, [-1.0; 4]);
        assert!(l.location[2] < 0.0 && l.location[0].abs() < 90.0, "{l:?}");
    }

    // A truncated scan: the error names the file.
    std::fs::write(flat.join("000003.bin"), [0u8; 10]).unwrap();
    let bad = velofcn(&[
        "detect",
        "--data",
        s(&flat),
        "--out",
        s(&out),
        "--config",
        &config,
    ]);
    assert!(!bad.status.success());
    let stderr = String::from_utf8_lossy(&bad.stderr);
    assert!(stderr.contains("000003.bin"), "{stderr}");

    // No scans at all.
    let empty = dir.join("empty");
    std::fs::create_dir_all(&empty).unwrap();
    let none = velofcn(&[
        "detect",
        "--data",
        s(&empty),
        "--out",
        s(&out),
        "--config",
        &config,
    ]);
    assert!(!none.status.success());
    assert!(String::from_utf8_lossy(&none.stderr).contains("no .bin scans"));
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn detect_help_names_the_frames_of_the_results() {
    let out = ok(&["detect", "--help"]);
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(
        text.contains("camera frame")
            && text.contains("lidar frame")
            && text.contains("summary.json"),
        "{text}"
    );
}
