//! `velofcn inspect PATH`: what is in a KITTI tree, a velodyne folder or one scan, and a picture of each scan's
//! point map (the `d` channel, like the paper's Fig. 1(a)).

use crate::picture::{PlaneStyle, RgbImage, Transfer};
use anyhow::{Context, Result, bail};
use clap::Args;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use velofcn_geom::{Plane, PointMapRef, ProjectionStats, Projector, ProjectorConfig};
use velofcn_kitti::{Dataset, KittiError, ObjectType, read_labels, read_velodyne};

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
}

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
    let mut out = Vec::new();
    for e in std::fs::read_dir(&dir).with_context(|| format!("listing {}", dir.display()))? {
        let p = e
            .with_context(|| format!("listing {}", dir.display()))?
            .path();
        if p.extension().is_some_and(|x| x == "bin") {
            out.push(Item {
                id: stem(&p),
                labels: labels.as_ref().map(|d| d.join(format!("{}.txt", stem(&p)))),
                bin: p,
            });
        }
    }
    if out.is_empty() {
        bail!("{}: no velodyne .bin scans here", dir.display());
    }
    out.sort_by(|a, b| a.id.cmp(&b.id));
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

/// Runs `velofcn inspect`.
pub fn run(args: InspectArgs) -> Result<()> {
    let items = items(&args.path)?;
    let projector = Projector::new(ProjectorConfig::default())?;
    let (rows, cols) = (projector.rows(), projector.cols());
    let mut map = vec![0.0f32; projector.map_len()];
    let write_png = !args.no_png;
    if write_png {
        std::fs::create_dir_all(&args.png)
            .with_context(|| format!("creating {}", args.png.display()))?;
    }
    println!("{} frame(s) in {}", items.len(), args.path.display());
    println!(
        "{:<10} {:>8} {:>6} {:>24} {:>7}  labels",
        "frame", "points", "NaN", "range min/med/max (m)", "in map"
    );
    // One fixed scale for every frame, so pictures compare: log-spaced from 2 m (blue) to 80 m (red).
    let d_style = PlaneStyle {
        range: Some((2.0, 80.0)),
        transfer: Transfer::Log,
        ..PlaneStyle::default()
    };
    let mut scratch = Vec::new();
    let (mut frames, mut points, mut non_finite, mut in_map, mut errors) = (0usize, 0, 0, 0, 0);
    let mut totals: BTreeMap<ObjectType, usize> = BTreeMap::new();
    let mut pngs = Vec::new();
    for item in &items {
        let pts = match read_velodyne(&item.bin) {
            Ok(p) => p,
            Err(e) => {
                println!("{:<10} error: {e}", item.id);
                errors += 1;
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
                    println!("{:<10} error: {e}", item.id);
                    errors += 1;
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
        println!(
            "{:<10} {:>8} {:>6} {:>24} {:>7}  {}",
            item.id,
            pts.len(),
            bad,
            range,
            st.kept,
            class_list(&counts)
        );
        if write_png && pngs.len() < args.png_limit {
            let view = PointMapRef::new(rows, cols, &map)?;
            let img = RgbImage::from_plane(
                view.plane(Plane::D),
                rows,
                cols,
                Some(view.plane(Plane::Mask)),
                &d_style,
            )?;
            let out = args.png.join(format!("{}_d.png", item.id));
            img.scaled(args.scale.0, args.scale.1).save_png(&out)?;
            pngs.push(out);
        }
        frames += 1;
        points += pts.len();
        non_finite += bad;
        in_map += st.kept;
        for (k, n) in counts {
            *totals.entry(k).or_insert(0) += n;
        }
    }
    let cars = totals.get(&ObjectType::Car).copied().unwrap_or(0);
    println!(
        "total: {frames} frames, {points} points, {non_finite} non-finite, {in_map} in the point map; \
         {cars} Cars; labels: {}",
        class_list(&totals)
    );
    if let (Some(first), true) = (pngs.first(), write_png) {
        println!(
            "wrote {} point-map picture(s) ({}x{} cells, d channel) to {}, e.g. {}",
            pngs.len(),
            rows,
            cols,
            args.png.display(),
            first.display()
        );
    }
    if errors > 0 {
        bail!("{errors} file(s) could not be read (see above)");
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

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
}
