//! `velofcn inspect PATH`: what is in a KITTI tree, a velodyne folder or one scan, and a picture of each scan's
//! point map (the `d` channel, like the paper's Fig. 1(a)).

use anyhow::{Context, Result, bail};
use clap::Args;
use std::collections::BTreeMap;
use std::io::Write;
use std::path::{Path, PathBuf};
use velofcn_eval::plot::map_png;
use velofcn_geom::{Plane, PointMapRef, ProjectionStats, Projector, ProjectorConfig};
use velofcn_kitti::{Dataset, KittiError, ObjectType, read_labels, read_velodyne, velodyne_scans};

/// Arguments of `velofcn inspect`.
#[derive(Args, Debug)]
#[command(
    about = "Summarise KITTI scans and labels and draw their point maps",
    long_about = "Summarise KITTI scans and labels and draw their point maps.\n\n\
        PATH is a KITTI `training/` tree (velodyne/, label_2/, calib/), a `velodyne/` folder, or one `.bin` scan. \
        For each frame it prints the points, the non-finite (NaN/Inf) points, the range from the sensor \
        (min / median / max over the finite points), the points that land in the front-view point map of eq. (1) \
        (default projector: 64 x 512 cells, 90 deg azimuth, -25..2.2 deg elevation) and the labels by class; then \
        the totals. Labels are read from label_2/ beside velodyne/ when it exists.\n\n\
        It writes one PNG per frame of the point map's d channel (jet colours spaced logarithmically from 2 m in \
        blue to 80 m in red, empty cells black), like Fig. 1(a) of the paper. A file that cannot be read is reported and skipped; the command then \
        fails at the end.",
    after_help = "Example: velofcn inspect ../shared/data/kitti/training --png out/inspect"
)]
pub struct InspectArgs {
    /// A KITTI training/ tree, a velodyne/ folder, or one .bin scan.
    pub path: PathBuf,
    /// Folder for the point-map pictures (`<id>_d.png`), created if needed.
    #[arg(long, value_name = "DIR", default_value = "out/inspect")]
    pub png: PathBuf,
    /// Write no pictures.
    #[arg(long, conflicts_with = "png")]
    pub no_png: bool,
    /// Write pictures for at most this many frames (the first ones).
    #[arg(long, value_name = "N", default_value_t = 20)]
    pub png_limit: usize,
    /// Pixels per map cell across and down (a row spans 2.4 times the angle of a column).
    #[arg(long, value_name = "SX,SY", default_value = "2,5", value_parser = parse_scale)]
    pub scale: (usize, usize),
    /// Also write each frame's network input, the (d, z) planes as raw little-endian f32 `[1, 2, rows, cols]`,
    /// to `<DIR>/<id>.f32` (what `fcn-bench forward --input` reads).
    #[arg(long, value_name = "DIR")]
    pub fcn_input: Option<PathBuf>,
}

/// The d channel's colour scale: log-spaced from this range (darkest) ...
pub(crate) const D_NEAR_M: f64 = 2.0;
/// ... to this one (brightest) and beyond.
pub(crate) const D_FAR_M: f64 = 80.0;

fn parse_scale(s: &str) -> std::result::Result<(usize, usize), String> {
    let (a, b) = s.split_once(',').ok_or("expected SX,SY such as 2,5")?;
    let p = |v: &str| match v.trim().parse::<usize>() {
        Ok(n) if (1..=32).contains(&n) => Ok(n),
        _ => Err(format!("`{v}` is not a scale in 1..=32")),
    };
    Ok((p(a)?, p(b)?))
}

/// One scan to look at: its id, its file, and its label file if the tree has one.
struct Item {
    id: String,
    bin: PathBuf,
    labels: Option<PathBuf>,
}

/// The label file beside a velodyne folder, when `../label_2/` exists.
fn label_dir_for(velodyne_dir: &Path) -> Option<PathBuf> {
    let d = velodyne_dir.parent()?.join("label_2");
    d.is_dir().then_some(d)
}

fn stem(p: &Path) -> String {
    p.file_stem()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_default()
}

/// Everything PATH names, in id order.
fn items(path: &Path) -> Result<Vec<Item>> {
    if !path.exists() {
        return Err(KittiError::Missing {
            path: path.to_path_buf(),
        }
        .into());
    }
    if path.is_file() {
        let labels = path
            .parent()
            .and_then(label_dir_for)
            .map(|d| d.join(format!("{}.txt", stem(path))))
            .filter(|p| p.is_file());
        return Ok(vec![Item {
            id: stem(path),
            bin: path.to_path_buf(),
            labels,
        }]);
    }
    if path.join("velodyne").is_dir() && path.join("calib").is_dir() {
        let ds = Dataset::open(path)?;
        return Ok(ds
            .ids()
            .iter()
            .map(|id| Item {
                id: id.clone(),
                bin: ds.velodyne_path(id),
                labels: ds.has_labels().then(|| ds.label_path(id)),
            })
            .collect());
    }
    let dir = if path.join("velodyne").is_dir() {
        path.join("velodyne")
    } else {
        path.to_path_buf()
    };
    let labels = label_dir_for(&dir);
    let out: Vec<Item> = velodyne_scans(&dir)?
        .into_iter()
        .map(|p| Item {
            id: stem(&p),
            labels: labels.as_ref().map(|d| d.join(format!("{}.txt", stem(&p)))),
            bin: p,
        })
        .collect();
    if out.is_empty() {
        bail!("{}: no velodyne .bin scans here", dir.display());
    }
    Ok(out)
}

/// Range statistics over the finite points: (min, median, max), metres.
fn ranges(points: &[[f32; 4]], scratch: &mut Vec<f32>) -> Option<(f32, f32, f32)> {
    scratch.clear();
    scratch.extend(
        points
            .iter()
            .filter(|p| p[..3].iter().all(|v| v.is_finite()))
            .map(|p| (p[0] * p[0] + p[1] * p[1] + p[2] * p[2]).sqrt()),
    );
    if scratch.is_empty() {
        return None;
    }
    let mid = scratch.len() / 2;
    let (_, &mut med, _) = scratch.select_nth_unstable_by(mid, f32::total_cmp);
    let (lo, hi) = scratch
        .iter()
        .fold((f32::INFINITY, f32::NEG_INFINITY), |(a, b), &v| {
            (a.min(v), b.max(v))
        });
    Some((lo, med, hi))
}

fn class_list(counts: &BTreeMap<ObjectType, usize>) -> String {
    if counts.is_empty() {
        return "-".into();
    }
    counts
        .iter()
        .map(|(k, n)| format!("{k} {n}"))
        .collect::<Vec<_>>()
        .join(", ")
}

/// What `inspect` found, over all frames.
#[derive(Debug, Default)]
pub struct Summary {
    /// Scans read.
    pub frames: usize,
    /// Points in them.
    pub points: usize,
    /// Points with a NaN or infinite value (kept by the reader, skipped by the projection).
    pub non_finite: usize,
    /// Points kept in the point maps (one a cell).
    pub in_map: usize,
    /// Labels by class.
    pub labels: BTreeMap<ObjectType, usize>,
    /// Files that could not be read.
    pub errors: usize,
    /// The pictures written.
    pub pngs: Vec<PathBuf>,
}

/// Inspects everything `args.path` names, writing the report to `out`. Unreadable files are reported and counted
/// in [`Summary::errors`]; only a PATH that names nothing readable, or a failure to write, is an error here.
pub fn inspect(args: &InspectArgs, out: &mut impl Write) -> Result<Summary> {
    let items = items(&args.path)?;
    let projector = Projector::new(ProjectorConfig::default())?;
    let (rows, cols) = (projector.rows(), projector.cols());
    let mut map = vec![0.0f32; projector.map_len()];
    if let Some(dir) = &args.fcn_input {
        std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    }
    let write_png = !args.no_png;
    if write_png {
        std::fs::create_dir_all(&args.png)
            .with_context(|| format!("creating {}", args.png.display()))?;
    }
    writeln!(out, "{} frame(s) in {}", items.len(), args.path.display())?;
    writeln!(
        out,
        "{:<10} {:>8} {:>6} {:>24} {:>7}  labels",
        "frame", "points", "NaN", "range min/med/max (m)", "in map"
    )?;
    // One fixed scale for every frame, so pictures compare: log-spaced from 2 m (dark) to 80 m (bright).
    let (near, far) = (D_NEAR_M.ln(), D_FAR_M.ln());
    let mut log_d = vec![0.0f32; rows * cols];
    let mut scratch = Vec::new();
    let mut sum = Summary::default();
    for item in &items {
        let pts = match read_velodyne(&item.bin) {
            Ok(p) => p,
            Err(e) => {
                writeln!(out, "{:<10} error: {e}", item.id)?;
                sum.errors += 1;
                continue;
            }
        };
        let mut counts = BTreeMap::new();
        if let Some(lp) = &item.labels {
            match read_labels(lp) {
                Ok(labels) => {
                    for l in labels {
                        *counts.entry(l.kind).or_insert(0usize) += 1;
                    }
                }
                Err(e) => {
                    writeln!(out, "{:<10} error: {e}", item.id)?;
                    sum.errors += 1;
                }
            }
        }
        let st: ProjectionStats = projector.project_into(&pts, &mut map)?;
        let bad = pts
            .iter()
            .filter(|p| !p.iter().all(|v| v.is_finite()))
            .count();
        let range = match ranges(&pts, &mut scratch) {
            Some((a, m, b)) => format!("{a:.2} / {m:.2} / {b:.2}"),
            None => "- (no finite points)".into(),
        };
        writeln!(
            out,
            "{:<10} {:>8} {:>6} {:>24} {:>7}  {}",
            item.id,
            pts.len(),
            bad,
            range,
            st.kept,
            class_list(&counts)
        )?;
        if let Some(dir) = &args.fcn_input {
            let view = PointMapRef::new(rows, cols, &map)?;
            let bytes: Vec<u8> = view
                .fcn_input()
                .iter()
                .flat_map(|v| v.to_le_bytes())
                .collect();
            let path = dir.join(format!("{}.f32", item.id));
            std::fs::write(&path, bytes).with_context(|| format!("writing {}", path.display()))?;
        }
        if write_png && sum.pngs.len() < args.png_limit {
            let view = PointMapRef::new(rows, cols, &map)?;
            for (l, d) in log_d.iter_mut().zip(view.plane(Plane::D)) {
                *l = d.max(1e-3).ln();
            }
            let path = args.png.join(format!("{}_d.png", item.id));
            let mask = view.plane(Plane::Mask);
            map_png(&path, "", rows, cols, &log_d, mask, near, far, args.scale)?;
            sum.pngs.push(path);
        }
        sum.frames += 1;
        sum.points += pts.len();
        sum.non_finite += bad;
        sum.in_map += st.kept;
        for (k, n) in counts {
            *sum.labels.entry(k).or_insert(0) += n;
        }
    }
    let cars = sum.labels.get(&ObjectType::Car).copied().unwrap_or(0);
    writeln!(
        out,
        "total: {} frames, {} points, {} non-finite, {} in the point map; {cars} Cars; labels: {}",
        sum.frames,
        sum.points,
        sum.non_finite,
        sum.in_map,
        class_list(&sum.labels)
    )?;
    if let Some(first) = sum.pngs.first() {
        writeln!(
            out,
            "wrote {} point-map picture(s) ({rows}x{cols} cells, d channel) to {}, e.g. {}",
            sum.pngs.len(),
            args.png.display(),
            first.display()
        )?;
    }
    Ok(sum)
}

/// Runs `velofcn inspect`: the report on stdout; fails when any file could not be read.
pub fn run(args: InspectArgs) -> Result<()> {
    let sum = inspect(&args, &mut std::io::stdout().lock())?;
    if sum.errors > 0 {
        bail!("{} file(s) could not be read (see above)", sum.errors);
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use velofcn_kitti::write_velodyne;

    #[test]
    fn median_and_extremes_skip_non_finite_points() {
        let pts = [
            [3.0, 4.0, 0.0, 0.0],
            [f32::NAN, 0.0, 0.0, 0.0],
            [0.0, 0.0, 1.0, 0.0],
            [0.0, 0.0, f32::INFINITY, 0.0],
            [0.0, 10.0, 0.0, 0.0],
        ];
        let mut s = Vec::new();
        assert_eq!(ranges(&pts, &mut s), Some((1.0, 5.0, 10.0)));
        assert_eq!(ranges(&[], &mut s), None);
        assert_eq!(ranges(&pts[1..2], &mut s), None);
    }

    #[test]
    fn scale_argument() {
        assert_eq!(parse_scale("2,5"), Ok((2, 5)));
        assert!(parse_scale("0,5").is_err());
        assert!(parse_scale("3").is_err());
    }

    fn args(path: &Path, png: Option<&Path>) -> InspectArgs {
        InspectArgs {
            path: path.to_path_buf(),
            png: png.map(Path::to_path_buf).unwrap_or_default(),
            no_png: png.is_none(),
            png_limit: 20,
            scale: (1, 1),
            fcn_input: None,
        }
    }

    #[test]
    fn bad_input_is_reported_and_counted_never_a_panic() {
        let root = std::env::temp_dir().join(format!("velofcn-inspect-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&root);
        for d in ["velodyne", "label_2", "calib"] {
            std::fs::create_dir_all(root.join(d)).unwrap();
        }
        let v = |id: &str| root.join(format!("velodyne/{id}.bin"));
        let l = |id: &str| root.join(format!("label_2/{id}.txt"));
        let car =
            "Car 0.00 0 1.74 741.18 168.83 792.25 208.43 1.70 1.63 4.08 7.24 1.55 33.20 1.95\n";
        // 000000: 3 good points ahead (10 m and 20 m), one NaN and one Inf point; two Cars.
        write_velodyne(
            v("000000"),
            &[
                [10.0, 0.0, -1.0, 0.3],
                [20.0, 1.0, -1.0, 0.3],
                [10.0, -0.5, -1.0, 0.3],
                [f32::NAN, 0.0, 0.0, 0.0],
                [1.0, f32::INFINITY, 0.0, 0.0],
            ],
        )
        .unwrap();
        std::fs::write(l("000000"), format!("{car}{car}")).unwrap();
        // 000001: an empty scan without labels.
        write_velodyne(v("000001"), &[]).unwrap();
        std::fs::write(l("000001"), "").unwrap();
        // 000002: truncated scan; 000003: a malformed label line; 000004: no label file.
        std::fs::write(v("000002"), [0u8; 20]).unwrap();
        write_velodyne(v("000003"), &[[5.0, 0.0, 0.0, 0.0]]).unwrap();
        std::fs::write(l("000003"), "Car 0 0 0 0 0 1 1 1 1 1 0 0 x 0\n").unwrap();
        write_velodyne(v("000004"), &[[5.0, 0.0, 0.0, 0.0]]).unwrap();
        let png = root.join("png");
        let mut out = Vec::new();
        let sum = inspect(&args(&root, Some(&png)), &mut out).unwrap();
        let text = String::from_utf8(out).unwrap();
        assert_eq!(sum.frames, 4, "{text}");
        assert_eq!(sum.points, 7);
        assert_eq!(sum.non_finite, 2);
        assert_eq!(sum.in_map, 5);
        assert_eq!(sum.labels.get(&ObjectType::Car), Some(&2));
        assert_eq!(sum.errors, 3, "{text}");
        assert!(
            text.contains("000002.bin: 20 bytes is not a multiple of 16"),
            "{text}"
        );
        assert!(text.contains("000003.txt:1: field `z`"), "{text}");
        assert!(text.contains("label_2/000004.txt: no such file"), "{text}");
        assert!(text.contains("- (no finite points)"), "{text}");
        assert!(text.contains("total: 4 frames"), "{text}");
        assert_eq!(sum.pngs.len(), 4);
        assert!(sum.pngs.iter().all(|p| p.is_file()));
        // One scan alone, and its folder, give the same counts for that scan.
        let one = inspect(&args(&v("000000"), None), &mut Vec::new()).unwrap();
        assert_eq!((one.frames, one.points, one.errors), (1, 5, 0));
        assert_eq!(one.labels.get(&ObjectType::Car), Some(&2));
        let dir = inspect(&args(&root.join("velodyne"), None), &mut Vec::new()).unwrap();
        assert_eq!((dir.frames, dir.errors), (4, 3));
        assert!(inspect(&args(&root.join("nowhere"), None), &mut Vec::new()).is_err());
        std::fs::remove_dir_all(&root).unwrap();
    }
}
