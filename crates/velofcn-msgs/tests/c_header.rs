//! Keeps `include/velofcn_msgs.h` in sync with the Rust layouts: sizes, alignments, field
//! offsets (compiled C program, when a C compiler is on the PATH), constants and type names
//! (read from the header text, always).

use std::collections::BTreeMap;
use std::mem::{align_of, offset_of, size_of};
use std::path::PathBuf;
use std::process::Command;

use velofcn_msgs::*;

const HEADER: &str = include_str!("../include/velofcn_msgs.h");

/// `(key, value)` for every sizeof/alignof/offsetof the test compares.
fn rust_layout() -> Vec<(String, usize)> {
    let mut v = Vec::new();
    macro_rules! ty {
        ($t:ident { $($f:ident),* }) => {{
            v.push((format!("sizeof {}", stringify!($t)), size_of::<$t>()));
            v.push((format!("alignof {}", stringify!($t)), align_of::<$t>()));
            $( v.push((format!("offsetof {}.{}", stringify!($t), stringify!($f)), offset_of!($t, $f))); )*
        }};
    }
    ty!(StageStamp { start_ns, end_ns });
    ty!(StageStats {
        pid,
        generation,
        cpu_ns,
        received,
        dropped_in,
        rejected,
        published,
        dropped_out
    });
    ty!(FrameHeader {
        schema_version,
        planes,
        seq,
        sensor_stamp_ns,
        rows,
        cols,
        stamps,
        stats
    });
    ty!(Detection {
        x,
        y,
        z,
        length,
        width,
        height,
        yaw,
        score,
        support,
        heading_confidence,
        confidence
    });
    ty!(Detections {
        count,
        truncated,
        items
    });
    ty!(Track {
        id,
        bbox,
        vx,
        vy,
        age,
        misses
    });
    ty!(Tracks {
        count,
        truncated,
        items
    });
    v
}

fn c_program() -> String {
    let mut s = String::from(
        "#include <stdio.h>\n#include <stddef.h>\n#include \"velofcn_msgs.h\"\nint main(void) {\n",
    );
    for (key, _) in rust_layout() {
        let mut parts = key.split(' ');
        let (op, what) = (parts.next().unwrap(), parts.next().unwrap());
        let expr = match op {
            "sizeof" => format!("sizeof(velofcn_{what})"),
            "alignof" => format!("_Alignof(velofcn_{what})"),
            _ => {
                let (t, f) = what.split_once('.').unwrap();
                format!("offsetof(velofcn_{t}, {f})")
            }
        };
        s.push_str(&format!("  printf(\"{key} %zu\\n\", (size_t)({expr}));\n"));
    }
    s.push_str("  return 0;\n}\n");
    s
}

fn find_cc() -> Option<String> {
    let cc = std::env::var("CC").unwrap_or_else(|_| "cc".into());
    Command::new(&cc)
        .arg("--version")
        .output()
        .ok()
        .filter(|o| o.status.success())
        .map(|_| cc)
}

#[test]
fn compiled_c_layout_matches_rust() {
    let Some(cc) = find_cc() else {
        eprintln!("no C compiler on PATH: compiled layout check skipped (text checks still run)");
        return;
    };
    let dir =
        PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join(format!("c_header_{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let src = dir.join("layout.c");
    let exe = dir.join("layout");
    std::fs::write(&src, c_program()).unwrap();
    let include = concat!(env!("CARGO_MANIFEST_DIR"), "/include");
    let out = Command::new(&cc)
        .args(["-std=c11", "-Wall", "-Werror", "-I", include, "-o"])
        .arg(&exe)
        .arg(&src)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "cc failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    let run = Command::new(&exe).output().unwrap();
    assert!(run.status.success());
    let c: BTreeMap<String, usize> = String::from_utf8(run.stdout)
        .unwrap()
        .lines()
        .map(|l| {
            let (k, v) = l.rsplit_once(' ').unwrap();
            (k.to_string(), v.parse().unwrap())
        })
        .collect();
    let rust = rust_layout();
    assert_eq!(c.len(), rust.len());
    for (k, v) in rust {
        assert_eq!(c[&k], v, "{k}: C {} vs Rust {v}", c[&k]);
    }
    let _ = std::fs::remove_dir_all(&dir);
}

fn define(name: &str) -> String {
    let prefix = format!("#define {name} ");
    HEADER
        .lines()
        .find_map(|l| l.strip_prefix(&prefix))
        .unwrap_or_else(|| panic!("{name} missing from header"))
        .trim()
        .to_string()
}

#[test]
fn header_constants_match_rust() {
    assert_eq!(
        define("VELOFCN_SCHEMA_VERSION"),
        format!("{SCHEMA_VERSION}u")
    );
    assert_eq!(define("VELOFCN_MAX_STAGES"), MAX_STAGES.to_string());
    assert_eq!(define("VELOFCN_MAX_DETECTIONS"), MAX_DETECTIONS.to_string());
    assert_eq!(define("VELOFCN_MAX_TRACKS"), MAX_TRACKS.to_string());
    assert_eq!(
        define("VELOFCN_POINT_MAP_PLANES"),
        POINT_MAP_PLANES.to_string()
    );
    assert_eq!(define("VELOFCN_BOX_MAP_PLANES"), BOX_MAP_PLANES.to_string());
    for p in Plane::ALL {
        let name = format!("VELOFCN_PLANE_{}", p.name().to_uppercase());
        assert_eq!(define(&name), p.index().to_string(), "{name}");
    }
    for s in Stage::ALL {
        let name = format!("VELOFCN_STAGE_{}", s.name().to_uppercase());
        assert_eq!(define(&name), s.index().to_string());
    }
}

#[test]
fn header_type_names_match_rust() {
    for (rust, wire) in type_names() {
        assert_eq!(
            define(&format!("VELOFCN_TYPE_NAME_{rust}")),
            format!("\"{wire}\"")
        );
        assert!(
            HEADER.contains(&format!("}} velofcn_{rust};")),
            "typedef velofcn_{rust} missing"
        );
    }
    for t in topics::ALL {
        assert!(
            HEADER.contains(&format!("\"{t}\"")),
            "topic {t} not documented in header"
        );
    }
}

/// The header is usable from C++ as it stands (a C++ consumer includes it unchanged): every sizeof,
/// alignof and offsetof of the Rust side, as `static_assert`s compiled by `c++ -std=c++17` (when a C++
/// compiler is on the PATH).
#[test]
fn header_compiles_as_cpp() {
    let cxx = std::env::var("CXX").unwrap_or_else(|_| "c++".into());
    let found = Command::new(&cxx)
        .arg("--version")
        .output()
        .is_ok_and(|o| o.status.success());
    if !found {
        eprintln!("no C++ compiler on PATH: C++ header check skipped");
        return;
    }
    let mut src = String::from("#include <cstddef>\n#include \"velofcn_msgs.h\"\n");
    for (key, value) in rust_layout() {
        let (op, what) = key.split_once(' ').unwrap();
        let expr = match op {
            "sizeof" => format!("sizeof(velofcn_{what})"),
            "alignof" => format!("alignof(velofcn_{what})"),
            _ => {
                let (t, f) = what.split_once('.').unwrap();
                format!("offsetof(velofcn_{t}, {f})")
            }
        };
        src.push_str(&format!("static_assert({expr} == {value}, \"{key}\");\n"));
    }
    let dir = PathBuf::from(env!("CARGO_TARGET_TMPDIR"))
        .join(format!("cpp_header_{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let file = dir.join("layout.cpp");
    std::fs::write(&file, src).unwrap();
    let include = concat!(env!("CARGO_MANIFEST_DIR"), "/include");
    let out = Command::new(&cxx)
        .args([
            "-std=c++17",
            "-Wall",
            "-Werror",
            "-fsyntax-only",
            "-I",
            include,
        ])
        .arg(&file)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "c++ failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    let _ = std::fs::remove_dir_all(&dir);
}
