//! Per-laser calibration: ros-drivers YAML and Velodyne's db.xml (HDL-64E).
//!
//! Units inside: metres and radians. db.xml is in centimetres and degrees and is converted on load.

use std::path::Path;

use serde::Deserialize;

use crate::error::Error;

/// One laser's corrections, as the ros-drivers `velodyne_pointcloud` calibration defines them.
#[derive(Clone, Debug, PartialEq)]
pub struct LaserCorrection {
    /// Laser id as the packet orders returns (0..num_lasers).
    pub laser_id: usize,
    /// Rotational correction (rad), subtracted from the block azimuth.
    pub rot_correction: f64,
    /// Elevation of the laser (rad).
    pub vert_correction: f64,
    /// Distance offset added to every range (m).
    pub dist_correction: f64,
    /// Whether the two-point (x/y) distance correction applies (HDL-64E).
    pub two_pt_correction_available: bool,
    /// Distance correction at the x reference point (m).
    pub dist_correction_x: f64,
    /// Distance correction at the y reference point (m).
    pub dist_correction_y: f64,
    /// Vertical offset of the laser from the sensor origin (m).
    pub vert_offset_correction: f64,
    /// Horizontal offset of the laser from the sensor origin (m).
    pub horiz_offset_correction: f64,
    /// Intensity clamp, upper (0..255).
    pub max_intensity: f64,
    /// Intensity clamp, lower (0..255).
    pub min_intensity: f64,
    /// Focal distance of the intensity correction (m).
    pub focal_distance: f64,
    /// Focal slope of the intensity correction.
    pub focal_slope: f64,
}

/// A sensor's calibration: lasers indexed by laser id, and the distance unit.
#[derive(Clone, Debug, PartialEq)]
pub struct Calibration {
    /// Metres per distance count (0.002 for most models, 0.004 for the VLP-32C).
    pub distance_resolution: f64,
    /// Lasers, `lasers[i].laser_id == i`.
    pub lasers: Vec<LaserCorrection>,
    /// Ring of each laser: its rank by elevation, 0 = lowest.
    pub rings: Vec<u8>,
}

#[derive(Deserialize)]
struct YamlFile {
    #[serde(default)]
    distance_resolution: Option<f64>,
    #[serde(default)]
    num_lasers: Option<usize>,
    lasers: Vec<YamlLaser>,
}

#[derive(Deserialize)]
struct YamlLaser {
    laser_id: usize,
    #[serde(default)]
    rot_correction: f64,
    #[serde(default)]
    vert_correction: f64,
    #[serde(default)]
    dist_correction: f64,
    #[serde(default)]
    two_pt_correction_available: bool,
    #[serde(default)]
    dist_correction_x: f64,
    #[serde(default)]
    dist_correction_y: f64,
    #[serde(default)]
    vert_offset_correction: f64,
    #[serde(default)]
    horiz_offset_correction: f64,
    #[serde(default)]
    max_intensity: Option<f64>,
    #[serde(default)]
    min_intensity: Option<f64>,
    #[serde(default)]
    focal_distance: f64,
    #[serde(default)]
    focal_slope: f64,
}

impl Calibration {
    /// Loads a ros-drivers YAML (`*.yaml`/`*.yml`) or a db.xml (`*.xml`) calibration.
    pub fn load(path: impl AsRef<Path>) -> Result<Self, Error> {
        let path = path.as_ref();
        let text = std::fs::read_to_string(path).map_err(|source| Error::Io {
            path: path.into(),
            source,
        })?;
        let is_xml = path
            .extension()
            .is_some_and(|e| e.eq_ignore_ascii_case("xml"))
            || text.trim_start().starts_with("<?xml");
        if is_xml {
            crate::dbxml::parse(&text, path)
        } else {
            Self::from_yaml(&text, path)
        }
    }

    /// Parses a ros-drivers YAML calibration; `path` is only for error messages.
    pub fn from_yaml(text: &str, path: &Path) -> Result<Self, Error> {
        let file: YamlFile =
            serde_saphyr::from_str(text).map_err(|e| Error::CalibrationSyntax {
                path: path.into(),
                message: e.to_string(),
            })?;
        let lasers = file
            .lasers
            .into_iter()
            .map(|l| LaserCorrection {
                laser_id: l.laser_id,
                rot_correction: l.rot_correction,
                vert_correction: l.vert_correction,
                dist_correction: l.dist_correction,
                two_pt_correction_available: l.two_pt_correction_available,
                dist_correction_x: l.dist_correction_x,
                dist_correction_y: l.dist_correction_y,
                vert_offset_correction: l.vert_offset_correction,
                horiz_offset_correction: l.horiz_offset_correction,
                max_intensity: l.max_intensity.unwrap_or(255.0),
                min_intensity: l.min_intensity.unwrap_or(0.0),
                focal_distance: l.focal_distance,
                focal_slope: l.focal_slope,
            })
            .collect();
        Self::new(
            file.distance_resolution.unwrap_or(0.002),
            lasers,
            file.num_lasers,
            path,
        )
    }

    /// Checks and orders lasers (ids must be exactly 0..n, each once), and ranks them into rings.
    pub(crate) fn new(
        distance_resolution: f64,
        mut lasers: Vec<LaserCorrection>,
        num_lasers: Option<usize>,
        path: &Path,
    ) -> Result<Self, Error> {
        let bad = |field: &str, message: String| Error::CalibrationField {
            path: path.into(),
            field: field.to_string(),
            message,
        };
        if !(distance_resolution.is_finite()
            && distance_resolution > 0.0
            && distance_resolution < 1.0)
        {
            return Err(bad(
                "distance_resolution",
                format!("{distance_resolution} is not a resolution in metres"),
            ));
        }
        let n = lasers.len();
        if !matches!(n, 16 | 32 | 64) {
            return Err(bad("lasers", format!("{n} lasers; expected 16, 32 or 64")));
        }
        if let Some(k) = num_lasers.filter(|&k| k != n) {
            return Err(bad(
                "num_lasers",
                format!("says {k}, but {n} lasers are listed"),
            ));
        }
        lasers.sort_by_key(|l| l.laser_id);
        for (i, l) in lasers.iter().enumerate() {
            if l.laser_id != i {
                return Err(bad(
                    "laser_id",
                    format!(
                        "ids must be 0..{n} each once; found {} at rank {i}",
                        l.laser_id
                    ),
                ));
            }
            let values = [
                l.rot_correction,
                l.vert_correction,
                l.dist_correction,
                l.dist_correction_x,
                l.dist_correction_y,
                l.vert_offset_correction,
                l.horiz_offset_correction,
                l.max_intensity,
                l.min_intensity,
                l.focal_distance,
                l.focal_slope,
            ];
            if values.iter().any(|v| !v.is_finite()) {
                return Err(bad(
                    "lasers",
                    format!("laser {i} has a value that is not finite"),
                ));
            }
            if l.vert_correction.abs() > std::f64::consts::FRAC_PI_2 {
                return Err(bad(
                    "vert_correction",
                    format!("laser {i}: {} rad is beyond +-90 deg", l.vert_correction),
                ));
            }
        }
        let mut order: Vec<usize> = (0..n).collect();
        order.sort_by(|&a, &b| {
            lasers[a]
                .vert_correction
                .total_cmp(&lasers[b].vert_correction)
                .then(a.cmp(&b))
        });
        let mut rings = vec![0u8; n];
        for (rank, &laser) in order.iter().enumerate() {
            rings[laser] = rank as u8;
        }
        Ok(Calibration {
            distance_resolution,
            lasers,
            rings,
        })
    }

    /// Number of lasers.
    pub fn num_lasers(&self) -> usize {
        self.lasers.len()
    }

    /// The calibration as a ros-drivers YAML file, which [`Calibration::from_yaml`] reads back to an equal value
    /// (floats are written in Rust's shortest round-trip form).
    pub fn to_yaml(&self) -> String {
        use std::fmt::Write;
        let mut s = String::new();
        // writing to a String cannot fail
        let _ = writeln!(s, "distance_resolution: {:?}", self.distance_resolution);
        let _ = writeln!(s, "num_lasers: {}", self.lasers.len());
        s.push_str("lasers:\n");
        for l in &self.lasers {
            let _ = writeln!(s, "- laser_id: {}", l.laser_id);
            let fields = [
                ("rot_correction", l.rot_correction),
                ("vert_correction", l.vert_correction),
                ("dist_correction", l.dist_correction),
                ("dist_correction_x", l.dist_correction_x),
                ("dist_correction_y", l.dist_correction_y),
                ("vert_offset_correction", l.vert_offset_correction),
                ("horiz_offset_correction", l.horiz_offset_correction),
                ("max_intensity", l.max_intensity),
                ("min_intensity", l.min_intensity),
                ("focal_distance", l.focal_distance),
                ("focal_slope", l.focal_slope),
            ];
            for (name, v) in fields {
                let _ = writeln!(s, "  {name}: {v:?}");
            }
            let _ = writeln!(
                s,
                "  two_pt_correction_available: {}",
                l.two_pt_correction_available
            );
        }
        s
    }
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;

    pub(crate) fn data(rel: &str) -> std::path::PathBuf {
        Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("fixtures")
            .join(rel)
    }

    #[test]
    fn loads_every_shipped_yaml() {
        for (name, n, res) in [
            ("nebula_VLP16.yaml", 16, 0.002),
            ("nebula_VLP32.yaml", 32, 0.004),
            ("rosdrivers_32db.yaml", 32, 0.002),
            ("rosdrivers_64e_s2.1-sztaki.yaml", 64, 0.002),
            ("rosdrivers_64e_s3-xiesc.yaml", 64, 0.002),
            ("rosdrivers_64e_utexas.yaml", 64, 0.002),
            ("rosdrivers_VLP16db.yaml", 16, 0.002),
            ("rosdrivers_VeloView-VLP-32C.yaml", 32, 0.004),
        ] {
            let c = Calibration::load(data(&format!("calibration/{name}"))).unwrap();
            assert_eq!(c.num_lasers(), n, "{name}");
            assert_eq!(c.distance_resolution, res, "{name}");
            let mut rings = c.rings.clone();
            rings.sort();
            assert_eq!(rings, (0..n as u8).collect::<Vec<_>>(), "{name}");
        }
    }

    #[test]
    fn vlp16_rings_follow_elevation() {
        let c = Calibration::load(data("calibration/rosdrivers_VLP16db.yaml")).unwrap();
        // VLP-16 interleaves: laser 0 is -15 deg (ring 0), laser 1 is +1 deg (ring 8), laser 15 is +15 deg.
        assert_eq!(&c.rings[..4], &[0, 8, 1, 9]);
        assert_eq!(c.rings[15], 15);
        assert!((c.lasers[0].vert_correction.to_degrees() + 15.0).abs() < 1e-9);
    }

    #[test]
    fn sztaki_first_laser_values() {
        let c = Calibration::load(data("calibration/rosdrivers_64e_s2.1-sztaki.yaml")).unwrap();
        let l = &c.lasers[0];
        assert!(l.two_pt_correction_available);
        assert_eq!((l.min_intensity, l.max_intensity), (30.0, 235.0));
        assert!((l.dist_correction - 1.5195264).abs() < 1e-12);
        assert_eq!(c.lasers[1].max_intensity, 255.0);
    }

    #[test]
    fn yaml_written_reads_back_equal() {
        for name in [
            "rosdrivers_64e_utexas.yaml",
            "rosdrivers_VLP16db.yaml",
            "rosdrivers_tests_64e_s2.1-sztaki.xml",
        ] {
            let c = Calibration::load(data(&format!("calibration/{name}"))).unwrap();
            let back = Calibration::from_yaml(&c.to_yaml(), Path::new("written.yaml")).unwrap();
            assert_eq!(back, c, "{name}");
        }
    }

    #[test]
    fn bad_yaml_is_a_typed_error() {
        let p = Path::new("x.yaml");
        assert!(matches!(
            Calibration::from_yaml("lasers: [", p),
            Err(Error::CalibrationSyntax { .. })
        ));
        let three = "lasers:\n- {laser_id: 0}\n- {laser_id: 1}\n- {laser_id: 2}\n";
        assert!(matches!(
            Calibration::from_yaml(three, p),
            Err(Error::CalibrationField { .. })
        ));
        let mut dup = String::from("lasers:\n");
        for _ in 0..16 {
            dup.push_str("- {laser_id: 3}\n");
        }
        let e = Calibration::from_yaml(&dup, p).unwrap_err();
        assert!(e.to_string().contains("laser_id"), "{e}");
    }
}
