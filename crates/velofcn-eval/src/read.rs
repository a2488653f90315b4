//! Label and result files, read the way the devkit reads them.

use crate::{EvalError, Kind, Object};
use std::path::Path;

use velofcn_kitti::LABEL_FIELDS as FIELDS;

/// Parses one KITTI label line (15 columns) or result line (16 columns, the last is the score).
///
/// A 15-column line gets score 0. `occluded` is read as an integer for ground truth (the devkit's `%d`); in a
/// result line truncation and occlusion are not used by the devkit and may be any number (-1 is common).
pub fn parse_object_line(line: &str, path: &Path, lineno: usize) -> Result<Object, EvalError> {
    let tok: Vec<&str> = line.split_whitespace().collect();
    let bad = |k: usize, text: &str| EvalError::Parse {
        path: path.to_path_buf(),
        line: lineno,
        field: FIELDS[k.min(15)],
        text: text.to_string(),
    };
    if tok.len() != 15 && tok.len() != 16 {
        return Err(bad(
            tok.len().min(15),
            &format!("{} columns (want 15 or 16)", tok.len()),
        ));
    }
    let mut num = [0.0f64; 16];
    for k in 1..tok.len() {
        num[k] = tok[k].parse::<f64>().map_err(|_| bad(k, tok[k]))?;
        if num[k].is_nan() {
            return Err(bad(k, tok[k]));
        }
    }
    let occluded = if tok.len() == 15 {
        tok[2].parse::<i32>().map_err(|_| bad(2, tok[2]))?
    } else {
        num[2] as i32
    };
    Ok(Object {
        kind: Kind::from_name(tok[0]),
        truncated: num[1],
        occluded,
        alpha: num[3],
        bbox: [num[4], num[5], num[6], num[7]],
        dimensions: [num[8], num[9], num[10]],
        location: [num[11], num[12], num[13]],
        rotation_y: num[14],
        score: num[15],
    })
}

/// Reads every object of a label or result file. With `need_score`, every line must have 16 columns.
pub fn read_objects(path: &Path, need_score: bool) -> Result<Vec<Object>, EvalError> {
    let text = std::fs::read_to_string(path).map_err(|e| EvalError::io(path, e))?;
    let mut out = Vec::new();
    for (i, line) in text.lines().enumerate() {
        if line.trim().is_empty() {
            continue;
        }
        if need_score && line.split_whitespace().count() != 16 {
            return Err(EvalError::Parse {
                path: path.to_path_buf(),
                line: i + 1,
                field: "score",
                text: line.to_string(),
            });
        }
        out.push(parse_object_line(line, path, i + 1)?);
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parses_label_and_result_lines() {
        let p = Path::new("x.txt");
        let g = parse_object_line(
            "Car 0.00 1 -1.58 587.01 173.33 614.12 200.12 1.65 1.67 3.64 -0.65 1.71 46.70 -1.59",
            p,
            1,
        )
        .unwrap();
        assert_eq!((g.kind, g.occluded, g.score), (Kind::Car, 1, 0.0));
        assert_eq!(g.bbox, [587.01, 173.33, 614.12, 200.12]);
        assert_eq!(g.location, [-0.65, 1.71, 46.70]);
        let d = parse_object_line(
            "Car -1 -1 0.2 10 20 30 60 1.5 1.6 4.0 1 1.7 20 0.1 0.93",
            p,
            2,
        )
        .unwrap();
        assert_eq!(d.score, 0.93);
        let e = parse_object_line("Car 0 0 x 1 2 3 4 5 6 7 8 9 10 11", p, 7).unwrap_err();
        assert!(e.to_string().contains("x.txt:7: field `alpha`"), "{e}");
        let short = parse_object_line("Car 0 0", p, 3).unwrap_err();
        assert!(short.to_string().contains(":3:"), "{short}");
    }
}
