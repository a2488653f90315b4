//! `label_2` files: one object a line, 15 columns (ground truth) or 16 (results, with a score).

use crate::error::{KittiError, Result, read_text, write_file};
use std::fmt::Write as _;
use std::path::Path;
use std::str::FromStr;

/// The KITTI object classes, as spelled in `label_2` files.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum ObjectType {
    /// `Car`.
    Car,
    /// `Van` (neither a true nor a false positive for Car).
    Van,
    /// `Truck`.
    Truck,
    /// `Pedestrian`.
    Pedestrian,
    /// `Person_sitting`.
    PersonSitting,
    /// `Cyclist`.
    Cyclist,
    /// `Tram`.
    Tram,
    /// `Misc`.
    Misc,
    /// `DontCare`: an image region whose detections count neither way.
    DontCare,
}

impl ObjectType {
    /// Every class, in the order above.
    pub const ALL: [ObjectType; 9] = [
        Self::Car,
        Self::Van,
        Self::Truck,
        Self::Pedestrian,
        Self::PersonSitting,
        Self::Cyclist,
        Self::Tram,
        Self::Misc,
        Self::DontCare,
    ];

    /// The name as written in KITTI files.
    pub fn as_str(self) -> &'static str {
        match self {
            Self::Car => "Car",
            Self::Van => "Van",
            Self::Truck => "Truck",
            Self::Pedestrian => "Pedestrian",
            Self::PersonSitting => "Person_sitting",
            Self::Cyclist => "Cyclist",
            Self::Tram => "Tram",
            Self::Misc => "Misc",
            Self::DontCare => "DontCare",
        }
    }
}

impl std::fmt::Display for ObjectType {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.as_str())
    }
}

/// A class name that is not one of KITTI's.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("unknown KITTI object type `{0}`")]
pub struct UnknownObjectType(pub String);

impl FromStr for ObjectType {
    type Err = UnknownObjectType;

    /// Parses a KITTI class name, ignoring ASCII case as the devkit does (`strcasecmp`).
    fn from_str(s: &str) -> std::result::Result<Self, Self::Err> {
        Self::ALL
            .into_iter()
            .find(|t| t.as_str().eq_ignore_ascii_case(s))
            .ok_or_else(|| UnknownObjectType(s.to_string()))
    }
}

/// One line of a `label_2` file (camera frame: x right, y down, z forward, metres).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Label {
    /// Class.
    pub kind: ObjectType,
    /// Fraction of the object leaving the image, 0..1 (-1 on DontCare lines and usually in results).
    pub truncated: f64,
    /// 0 fully visible, 1 partly occluded, 2 largely occluded, 3 unknown; [`Label::OCCLUDED_UNSET`] for the
    /// file's -1 (DontCare lines, results).
    pub occluded: u8,
    /// Observation angle, -pi..pi (see `Calib::box_to_label_fields` for how KITTI computes it).
    pub alpha: f64,
    /// 2D box in the left colour image: left, top, right, bottom, pixels.
    pub bbox: [f64; 4],
    /// Height, width, length, metres.
    pub dimensions: [f64; 3],
    /// Bottom centre of the 3D box in the rectified camera frame, metres.
    pub location: [f64; 3],
    /// Rotation about the camera's y axis, -pi..pi (0: the object's length points along camera +x).
    pub rotation_y: f64,
    /// Detection score (the 16th column of result files), `None` for ground truth.
    pub score: Option<f64>,
}

/// The column names of a label or result line, in file order (the 16th is a result's score); error messages
/// name fields by these.
pub const LABEL_FIELDS: [&str; 16] = [
    "type",
    "truncated",
    "occluded",
    "alpha",
    "bbox_left",
    "bbox_top",
    "bbox_right",
    "bbox_bottom",
    "height",
    "width",
    "length",
    "x",
    "y",
    "z",
    "rotation_y",
    "score",
];

impl Label {
    /// The in-memory value of the file's `occluded = -1`.
    pub const OCCLUDED_UNSET: u8 = u8::MAX;

    /// Height of the 2D box in pixels (what KITTI's difficulty levels threshold).
    pub fn bbox_height(&self) -> f64 {
        self.bbox[3] - self.bbox[1]
    }

    /// The label as one line of a KITTI file, without a newline: 15 columns, or 16 when `score` is set.
    ///
    /// Floats are written with two decimals like the official files (`%.2f`), the score with four so that
    /// rankings keep their order; the devkit reads every column with `%lf`, so both parse.
    pub fn to_line(&self) -> String {
        let mut s = String::with_capacity(112);
        let occ: i32 = if self.occluded == Self::OCCLUDED_UNSET {
            -1
        } else {
            i32::from(self.occluded)
        };
        // Writing to a String cannot fail.
        let _ = write!(
            s,
            "{} {:.2} {} {:.2} {:.2} {:.2} {:.2} {:.2} {:.2} {:.2} {:.2} {:.2} {:.2} {:.2} {:.2}",
            self.kind.as_str(),
            self.truncated,
            occ,
            self.alpha,
            self.bbox[0],
            self.bbox[1],
            self.bbox[2],
            self.bbox[3],
            self.dimensions[0],
            self.dimensions[1],
            self.dimensions[2],
            self.location[0],
            self.location[1],
            self.location[2],
            self.rotation_y,
        );
        if let Some(score) = self.score {
            let _ = write!(s, " {score:.4}");
        }
        s
    }
}

fn float(tok: &str, path: &Path, line: usize, col: usize) -> Result<f64> {
    let v: f64 = tok.parse().map_err(|_| {
        KittiError::parse(
            path,
            line,
            LABEL_FIELDS[col],
            format!("`{tok}` is not a number"),
        )
    })?;
    if !v.is_finite() {
        return Err(KittiError::parse(
            path,
            line,
            LABEL_FIELDS[col],
            format!("`{tok}` is not finite"),
        ));
    }
    Ok(v)
}

/// Parses one line of a `label_2` file (15 columns, or 16 with a score). `path` and `line` (1-based) only go into
/// error messages.
pub fn parse_label_line(text: &str, path: &Path, line: usize) -> Result<Label> {
    let toks: Vec<&str> = text.split_whitespace().collect();
    if toks.len() != 15 && toks.len() != 16 {
        let field = LABEL_FIELDS.get(toks.len()).copied().unwrap_or("line");
        return Err(KittiError::parse(
            path,
            line,
            field,
            format!("expected 15 or 16 columns, found {}", toks.len()),
        ));
    }
    let kind: ObjectType = toks[0].parse().map_err(|e: UnknownObjectType| {
        KittiError::parse(path, line, LABEL_FIELDS[0], e.to_string())
    })?;
    let mut v = [0.0f64; 16];
    for (col, tok) in toks.iter().enumerate().skip(1) {
        v[col] = float(tok, path, line, col)?;
    }
    let occ = v[2];
    let occluded = if occ == -1.0 {
        Label::OCCLUDED_UNSET
    } else if occ.fract() == 0.0 && (0.0..=3.0).contains(&occ) {
        occ as u8
    } else {
        return Err(KittiError::parse(
            path,
            line,
            LABEL_FIELDS[2],
            format!("`{}` is not one of -1, 0, 1, 2, 3", toks[2]),
        ));
    };
    Ok(Label {
        kind,
        truncated: v[1],
        occluded,
        alpha: v[3],
        bbox: [v[4], v[5], v[6], v[7]],
        dimensions: [v[8], v[9], v[10]],
        location: [v[11], v[12], v[13]],
        rotation_y: v[14],
        score: (toks.len() == 16).then_some(v[15]),
    })
}

/// Parses the text of a whole `label_2` file; blank lines are skipped.
pub fn parse_labels(text: &str, path: &Path) -> Result<Vec<Label>> {
    text.lines()
        .enumerate()
        .filter(|(_, l)| !l.trim().is_empty())
        .map(|(i, l)| parse_label_line(l, path, i + 1))
        .collect()
}

/// Reads a `label_2` (or result) file.
pub fn read_labels(path: impl AsRef<Path>) -> Result<Vec<Label>> {
    let path = path.as_ref();
    parse_labels(&read_text(path)?, path)
}

/// Writes labels one a line with [`Label::to_line`]; an empty slice gives an empty file (what the devkit expects
/// for a frame without detections).
pub fn write_labels(path: impl AsRef<Path>, labels: &[Label]) -> Result<()> {
    let mut s = String::with_capacity(labels.len() * 112);
    for l in labels {
        s.push_str(&l.to_line());
        s.push('\n');
    }
    write_file(path.as_ref(), s.as_bytes())
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    const P: &str = "label_2/000008.txt";

    fn parse(line: &str) -> Result<Label> {
        parse_label_line(line, Path::new(P), 7)
    }

    fn field_of(e: KittiError) -> (usize, String) {
        match e {
            KittiError::Parse {
                path, line, field, ..
            } => {
                assert_eq!(path, Path::new(P));
                (line, field)
            }
            other => panic!("not a parse error: {other}"),
        }
    }

    #[test]
    fn reads_all_fifteen_columns() {
        let l = parse(
            "Car 0.88 3 -0.69 0.00 192.37 402.31 374.00 1.60 1.57 3.23 -2.70 1.74 3.68 -1.29",
        )
        .unwrap();
        assert_eq!(l.kind, ObjectType::Car);
        assert_eq!(l.truncated, 0.88);
        assert_eq!(l.occluded, 3);
        assert_eq!(l.alpha, -0.69);
        assert_eq!(l.bbox, [0.0, 192.37, 402.31, 374.0]);
        assert_eq!(l.dimensions, [1.6, 1.57, 3.23]);
        assert_eq!(l.location, [-2.7, 1.74, 3.68]);
        assert_eq!(l.rotation_y, -1.29);
        assert_eq!(l.score, None);
        assert!((l.bbox_height() - 181.63).abs() < 1e-9);
    }

    #[test]
    fn dont_care_round_trips_with_minus_one_occlusion() {
        let line = "DontCare -1 -1 -10 800.38 163.67 825.45 184.07 -1 -1 -1 -1000 -1000 -1000 -10";
        let l = parse(line).unwrap();
        assert_eq!(l.occluded, Label::OCCLUDED_UNSET);
        let again = parse(&l.to_line()).unwrap();
        assert_eq!(again, l);
        assert!(l.to_line().starts_with("DontCare -1.00 -1 -10.00 800.38"));
    }

    #[test]
    fn result_line_has_sixteen_columns_and_score() {
        let line = "Car -1 -1 -1.65 884.52 178.31 956.41 240.18 1.59 1.59 2.47 8.48 1.75 19.96 -1.25 0.9731";
        let l = parse(line).unwrap();
        assert_eq!(l.score, Some(0.9731));
        let out = l.to_line();
        assert_eq!(out.split_whitespace().count(), 16);
        assert_eq!(
            out,
            "Car -1.00 -1 -1.65 884.52 178.31 956.41 240.18 1.59 1.59 2.47 8.48 1.75 19.96 -1.25 0.9731"
        );
    }

    #[test]
    fn malformed_lines_name_line_and_field() {
        let ok = "Car 0.00 0 1.74 741.18 168.83 792.25 208.43 1.70 1.63 4.08 7.24 1.55 33.20 1.95";
        let cases = [
            (ok.replace("Car", "Bus"), "type"),
            (ok.replace(" 0 1.74", " 7 1.74"), "occluded"),
            (ok.replace(" 0 1.74", " 0.5 1.74"), "occluded"),
            (ok.replace("792.25", "79x.25"), "bbox_right"),
            (ok.replace("33.20", "nan"), "z"),
            (ok.replace("1.63", "inf"), "width"),
            (ok.replace(" 1.95", ""), "rotation_y"),
            (format!("{ok} 0.5 9"), "line"),
        ];
        for (line, want) in cases {
            let (lineno, field) = field_of(parse(&line).unwrap_err());
            assert_eq!(lineno, 7);
            assert_eq!(field, want, "{line}");
        }
    }

    #[test]
    fn file_errors_carry_the_path_and_the_real_line_number() {
        let text = "\nCar 0 0 0 0 0 1 1 1 1 1 0 0 5 0\n\nCar 0 0 0 0 0 1 1 1 1 1 0 0 5\n";
        let err = parse_labels(text, Path::new(P)).unwrap_err();
        assert_eq!(field_of(err), (4, "rotation_y".to_string()));
        let dir = std::env::temp_dir().join(format!("velofcn-kitti-labels-{}", std::process::id()));
        let missing = dir.join("nope.txt");
        match read_labels(&missing) {
            Err(KittiError::Missing { path }) => assert_eq!(path, missing),
            other => panic!("{other:?}"),
        }
    }

    #[test]
    fn object_type_names_round_trip() {
        for t in ObjectType::ALL {
            assert_eq!(t.as_str().parse::<ObjectType>(), Ok(t));
            assert_eq!(t.as_str().to_ascii_lowercase().parse::<ObjectType>(), Ok(t));
        }
        assert_eq!("Person_sitting".parse(), Ok(ObjectType::PersonSitting));
        assert!("Bus".parse::<ObjectType>().is_err());
    }

    #[test]
    fn write_then_read_a_file() {
        let dir = std::env::temp_dir().join(format!("velofcn-kitti-wl-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("000001.txt");
        let a = parse(
            "Van 0.10 1 -1.57 599.41 156.40 629.75 189.25 2.85 2.63 5.34 0.47 1.49 69.44 -1.56",
        )
        .unwrap();
        let b = Label {
            score: Some(0.25),
            ..a
        };
        write_labels(&path, &[a, b]).unwrap();
        assert_eq!(read_labels(&path).unwrap(), vec![a, b]);
        write_labels(&path, &[]).unwrap();
        assert!(read_labels(&path).unwrap().is_empty());
        std::fs::remove_dir_all(&dir).unwrap();
    }

    /// A value on the two-decimal grid that the writer keeps exactly.
    fn cents(lo: i64, hi: i64) -> impl Strategy<Value = f64> {
        (lo..hi).prop_map(|c| c as f64 / 100.0)
    }

    proptest! {
        #[test]
        fn label_line_round_trip(
            kind in 0usize..9,
            truncated in cents(0, 100),
            occluded in prop_oneof![Just(Label::OCCLUDED_UNSET), 0u8..4],
            alpha in cents(-314, 315),
            bbox in proptest::array::uniform4(cents(0, 124_200)),
            dims in proptest::array::uniform3(cents(1, 2000)),
            loc in proptest::array::uniform3(cents(-10_000, 10_000)),
            ry in cents(-314, 315),
            score in proptest::option::of((0i64..10_000).prop_map(|s| s as f64 / 10_000.0)),
        ) {
            let l = Label {
                kind: ObjectType::ALL[kind], truncated, occluded, alpha, bbox,
                dimensions: dims, location: loc, rotation_y: ry, score,
            };
            let line = l.to_line();
            let toks: Vec<&str> = line.split_whitespace().collect();
            prop_assert_eq!(toks.len(), if score.is_some() { 16 } else { 15 });
            // The devkit's readers: ground truth is `%s %lf %d %lf x12`, results `%s %lf x15`; so occluded must be
            // a bare integer (a "0.00" there would shift every later column) and the rest plain decimals.
            prop_assert!(toks[2].parse::<i32>().is_ok());
            prop_assert!(toks[1..].iter().all(|t| t.parse::<f64>().is_ok_and(f64::is_finite)));
            prop_assert!(!toks[1..].iter().any(|t| t.contains(['e', 'E'])));
            let back = parse(&line).unwrap();
            prop_assert_eq!(back, l);
        }
    }
}
