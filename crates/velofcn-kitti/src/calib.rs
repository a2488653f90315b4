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
    for r in 0..3 {
        for c in 0..4 {
            out[r * 4 + c] = m[(r, c)];
        }
    }
    out
}

fn row_major3(m: &Matrix3<f64>) -> [f64; 9] {
    let mut out = [0.0; 9];
    for r in 0..3 {
        for c in 0..3 {
            out[r * 3 + c] = m[(r, c)];
        }
    }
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
