//! `calib` files: the camera projections P0-P3, the rectifying rotation and the sensor-to-sensor transforms.

use crate::error::{KittiError, Result, read_text, write_file};
use nalgebra::{Matrix3, Matrix3x4};
use std::fmt::Write as _;
use std::path::Path;

/// One frame's calibration, as in KITTI's `calib/NNNNNN.txt` (all matrices row-major in the file).
///
/// A velodyne point `X` projects to the left colour image as `x = P2 * R0_rect * Tr_velo_to_cam * X`, with `R0_rect`
/// and `Tr_velo_to_cam` padded to 4x4.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Calib {
    /// Left grey camera projection (rectified).
    pub p0: Matrix3x4<f64>,
    /// Right grey camera projection.
    pub p1: Matrix3x4<f64>,
    /// Left colour camera projection: the one labels' 2D boxes live in.
    pub p2: Matrix3x4<f64>,
    /// Right colour camera projection.
    pub p3: Matrix3x4<f64>,
    /// Rectifying rotation of camera 0.
    pub r0_rect: Matrix3<f64>,
    /// Velodyne frame to (unrectified) camera 0 frame.
    pub tr_velo_to_cam: Matrix3x4<f64>,
    /// IMU/GPS frame to velodyne frame.
    pub tr_imu_to_velo: Matrix3x4<f64>,
}

/// The keys in file order, their accepted aliases (the KITTI tracking benchmark's spellings) and sizes.
const KEYS: [(&str, &str, usize); 7] = [
    ("P0", "P0", 12),
    ("P1", "P1", 12),
    ("P2", "P2", 12),
    ("P3", "P3", 12),
    ("R0_rect", "R_rect", 9),
    ("Tr_velo_to_cam", "Tr_velo_cam", 12),
    ("Tr_imu_to_velo", "Tr_imu_velo", 12),
];

impl Calib {
    /// A typical KITTI calibration (the values of training frame 000008, recorded 2011-09-26), for the simulator
    /// and tests.
    pub fn kitti_like() -> Self {
        Self {
            p0: Matrix3x4::new(
                721.5377, 0.0, 609.5593, 0.0, 0.0, 721.5377, 172.854, 0.0, 0.0, 0.0, 1.0, 0.0,
            ),
            p1: Matrix3x4::new(
                721.5377, 0.0, 609.5593, -387.5744, 0.0, 721.5377, 172.854, 0.0, 0.0, 0.0, 1.0, 0.0,
            ),
            p2: Matrix3x4::new(
                721.5377,
                0.0,
                609.5593,
                44.85728,
                0.0,
                721.5377,
                172.854,
                0.2163791,
                0.0,
                0.0,
                1.0,
                0.002745884,
            ),
            p3: Matrix3x4::new(
                721.5377,
                0.0,
                609.5593,
                -339.5242,
                0.0,
                721.5377,
                172.854,
                2.199936,
                0.0,
                0.0,
                1.0,
                0.002729905,
            ),
            r0_rect: Matrix3::new(
                0.9999239,
                0.00983776,
                -0.007445048,
                -0.009869795,
                0.9999421,
                -0.004278459,
                0.007402527,
                0.004351614,
                0.9999631,
            ),
            tr_velo_to_cam: Matrix3x4::new(
                0.007533745,
                -0.9999714,
                -0.000616602,
                -0.004069766,
                0.01480249,
                0.0007280733,
                -0.9998902,
                -0.07631618,
                0.9998621,
                0.00752379,
                0.01480755,
                -0.2717806,
            ),
            tr_imu_to_velo: Matrix3x4::new(
                0.9999976,
                0.0007553071,
                -0.002035826,
                -0.8086759,
                -0.0007854027,
                0.9998898,
                -0.01482298,
                0.3195559,
                0.002024406,
                0.01482454,
                0.9998881,
                -0.7997231,
            ),
        }
    }

    /// Parses the text of a calib file. Lines are `KEY: v1 v2 ...`; blank lines and unknown keys are skipped (the
    /// final empty line may be absent). `path` only goes into error messages.
    pub fn parse(text: &str, path: &Path) -> Result<Self> {
        let mut vals: [Option<[f64; 12]>; 7] = [None; 7];
        for (i, raw) in text.lines().enumerate() {
            let line = i + 1;
            if raw.trim().is_empty() {
                continue;
            }
            let Some((key, rest)) = raw.split_once(':') else {
                return Err(KittiError::parse(
                    path,
                    line,
                    "key",
                    "expected `KEY: values`",
                ));
            };
            let key = key.trim();
            let Some(k) = KEYS.iter().position(|(a, b, _)| key == *a || key == *b) else {
                continue;
            };
            let (name, _, n) = KEYS[k];
            let toks: Vec<&str> = rest.split_whitespace().collect();
            if toks.len() != n {
                return Err(KittiError::parse(
                    path,
                    line,
                    name,
                    format!("expected {n} values, found {}", toks.len()),
                ));
            }
            let mut m = [0.0; 12];
            for (j, tok) in toks.iter().enumerate() {
                m[j] = match tok.parse::<f64>() {
                    Ok(v) if v.is_finite() => v,
                    _ => {
                        return Err(KittiError::parse(
                            path,
                            line,
                            format!("{name}[{j}]"),
                            format!("`{tok}` is not a finite number"),
                        ));
                    }
                };
            }
            vals[k] = Some(m);
        }
        let mut get = |k: usize| vals[k].take().ok_or(KEYS[k].0);
        let missing = |key: &'static str| KittiError::MissingKey {
            path: path.to_path_buf(),
            key,
        };
        let p0 = get(0).map_err(missing)?;
        let p1 = get(1).map_err(missing)?;
        let p2 = get(2).map_err(missing)?;
        let p3 = get(3).map_err(missing)?;
        let r0 = get(4).map_err(missing)?;
        let tr = get(5).map_err(missing)?;
        let imu = get(6).map_err(missing)?;
        Ok(Self {
            p0: Matrix3x4::from_row_slice(&p0),
            p1: Matrix3x4::from_row_slice(&p1),
            p2: Matrix3x4::from_row_slice(&p2),
            p3: Matrix3x4::from_row_slice(&p3),
            r0_rect: Matrix3::from_row_slice(&r0[..9]),
            tr_velo_to_cam: Matrix3x4::from_row_slice(&tr),
            tr_imu_to_velo: Matrix3x4::from_row_slice(&imu),
        })
    }

    /// Reads a calib file.
    pub fn read(path: impl AsRef<Path>) -> Result<Self> {
        let path = path.as_ref();
        Self::parse(&read_text(path)?, path)
    }

    /// The file text, in KITTI's own layout (`%.12e` values, row-major, a final empty line).
    pub fn to_text(&self) -> String {
        let mut s = String::with_capacity(1700);
        let mats: [(&str, &[f64]); 7] = [
            ("P0", &row_major(&self.p0)),
            ("P1", &row_major(&self.p1)),
            ("P2", &row_major(&self.p2)),
            ("P3", &row_major(&self.p3)),
            ("R0_rect", &row_major3(&self.r0_rect)),
            ("Tr_velo_to_cam", &row_major(&self.tr_velo_to_cam)),
            ("Tr_imu_to_velo", &row_major(&self.tr_imu_to_velo)),
        ];
        for (key, vals) in mats {
            s.push_str(key);
            s.push(':');
            for v in vals {
                s.push(' ');
                push_sci(&mut s, *v);
            }
            s.push('\n');
        }
        s.push('\n');
        s
    }

    /// Writes a calib file with [`Calib::to_text`].
    pub fn write(&self, path: impl AsRef<Path>) -> Result<()> {
        write_file(path.as_ref(), self.to_text().as_bytes())
    }
}

fn row_major(m: &Matrix3x4<f64>) -> [f64; 12] {
    let mut out = [0.0; 12];
    // nalgebra stores columns: the transpose's storage is the rows.
    out.copy_from_slice(m.transpose().as_slice());
    out
}

fn row_major3(m: &Matrix3<f64>) -> [f64; 9] {
    let mut out = [0.0; 9];
    out.copy_from_slice(m.transpose().as_slice());
    out
}

/// C's `%.12e`: Rust writes `7.215377000000e2`, KITTI files say `7.215377000000e+02`.
fn push_sci(s: &mut String, v: f64) {
    let t = format!("{v:.12e}");
    match t.split_once('e') {
        Some((mant, exp)) => {
            let e: i32 = exp.parse().unwrap_or(0);
            let sign = if e < 0 { '-' } else { '+' };
            let _ = write!(s, "{mant}e{sign}{:02}", e.abs());
        }
        None => s.push_str(&t),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    /// calib/000008.txt of the fixtures, byte for byte.
    fn fixture_text() -> String {
        let p = concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/tests/fixtures/training/calib/000008.txt"
        );
        std::fs::read_to_string(p).unwrap()
    }

    #[test]
    fn reads_the_fixture_and_writes_it_back_byte_for_byte() {
        let text = fixture_text();
        let c = Calib::parse(&text, Path::new("000008.txt")).unwrap();
        assert_eq!(c.p2[(0, 0)], 721.5377);
        assert_eq!(c.p2[(0, 3)], 44.85728);
        assert_eq!(c.p2[(2, 3)], 2.745884e-3);
        assert_eq!(c.r0_rect[(0, 1)], 9.83776e-3);
        assert_eq!(c.r0_rect[(2, 2)], 0.9999631);
        assert_eq!(c.tr_velo_to_cam[(2, 3)], -0.2717806);
        assert_eq!(c.tr_imu_to_velo[(0, 3)], -0.8086759);
        assert_eq!(c.to_text(), text);
        assert_eq!(c, Calib::kitti_like());
    }

    #[test]
    fn missing_final_empty_line_is_fine() {
        let text = fixture_text();
        let trimmed = text.trim_end();
        assert!(!trimmed.ends_with('\n'));
        let a = Calib::parse(trimmed, Path::new("a")).unwrap();
        assert_eq!(a, Calib::parse(&text, Path::new("b")).unwrap());
    }

    #[test]
    fn tracking_aliases_are_accepted() {
        let text = fixture_text()
            .replace("R0_rect:", "R_rect:")
            .replace("Tr_velo_to_cam:", "Tr_velo_cam:")
            .replace("Tr_imu_to_velo:", "Tr_imu_velo:");
        assert_eq!(
            Calib::parse(&text, Path::new("t")).unwrap(),
            Calib::kitti_like()
        );
    }

    #[test]
    fn malformed_values_name_line_and_field() {
        let text = fixture_text();
        let bad = text.replacen(
            "1.728540000000e+02 2.163791000000e-01",
            "1.728540000000e+02 oops",
            1,
        );
        match Calib::parse(&bad, Path::new("c.txt")) {
            Err(KittiError::Parse {
                path, line, field, ..
            }) => {
                assert_eq!((path.as_path(), line), (Path::new("c.txt"), 3));
                assert_eq!(field, "P2[7]");
            }
            other => panic!("{other:?}"),
        }
        let short: String = text
            .lines()
            .map(|l| {
                if l.starts_with("R0_rect") {
                    "R0_rect: 1 0 0 0 1 0 0 0".to_string()
                } else {
                    l.to_string()
                }
            })
            .collect::<Vec<_>>()
            .join("\n");
        match Calib::parse(&short, Path::new("c.txt")) {
            Err(KittiError::Parse { line, field, .. }) => {
                assert_eq!((line, field.as_str()), (5, "R0_rect"))
            }
            other => panic!("{other:?}"),
        }
        let no_colon = text.replacen("P0:", "P0", 1);
        assert!(matches!(
            Calib::parse(&no_colon, Path::new("c.txt")),
            Err(KittiError::Parse { line: 1, .. })
        ));
        let nan = text.replacen("P3: 7.215377000000e+02", "P3: NaN", 1);
        assert!(matches!(
            Calib::parse(&nan, Path::new("c.txt")),
            Err(KittiError::Parse { line: 4, .. })
        ));
    }

    #[test]
    fn missing_matrix_is_named() {
        let text: String = fixture_text()
            .lines()
            .filter(|l| !l.starts_with("Tr_velo_to_cam"))
            .map(|l| format!("{l}\n"))
            .collect();
        match Calib::parse(&text, Path::new("c.txt")) {
            Err(KittiError::MissingKey { key, .. }) => assert_eq!(key, "Tr_velo_to_cam"),
            other => panic!("{other:?}"),
        }
        assert!(matches!(
            Calib::read("/nonexistent/velofcn/calib.txt"),
            Err(KittiError::Missing { .. })
        ));
    }

    proptest! {
        #[test]
        fn write_read_round_trip(vals in proptest::collection::vec(-1e4f64..1e4, 81)) {
            let mut c = Calib::kitti_like();
            let mut it = vals.iter().copied();
            for m in [&mut c.p0, &mut c.p1, &mut c.p2, &mut c.p3, &mut c.tr_velo_to_cam, &mut c.tr_imu_to_velo] {
                for v in m.iter_mut() {
                    *v = it.next().unwrap();
                }
            }
            for v in c.r0_rect.iter_mut() {
                *v = it.next().unwrap();
            }
            let dir = std::env::temp_dir().join(format!("velofcn-kitti-calib-{}", std::process::id()));
            std::fs::create_dir_all(&dir).unwrap();
            let path = dir.join("c.txt");
            c.write(&path).unwrap();
            let back = Calib::read(&path).unwrap();
            // %.12e keeps 13 significant digits.
            let pairs = c.p0.iter().chain(c.p1.iter()).chain(c.p2.iter()).chain(c.p3.iter())
                .chain(c.r0_rect.iter()).chain(c.tr_velo_to_cam.iter()).chain(c.tr_imu_to_velo.iter())
                .zip(back.p0.iter().chain(back.p1.iter()).chain(back.p2.iter()).chain(back.p3.iter())
                .chain(back.r0_rect.iter()).chain(back.tr_velo_to_cam.iter()).chain(back.tr_imu_to_velo.iter()));
            for (a, b) in pairs {
                prop_assert!((a - b).abs() <= 1e-12 * a.abs().max(1e-300), "{a} vs {b}");
            }
            // A second write of what was read is byte-identical.
            prop_assert_eq!(back.to_text(), c.to_text());
        }
    }
}
