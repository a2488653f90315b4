//! `velofcn realism --real DIR --sim DIR`: simulated scans against real ones, statistic by statistic.

use anyhow::{Context, Result};
use clap::Args as ClapArgs;
use indicatif::{ProgressBar, ProgressStyle};
use std::io::Write;
use std::path::{Path, PathBuf};
use velofcn_eval::plot::{MapPanel, maps_png};
use velofcn_eval::realism::{RealismReport, TreeStats, format_table, measure_tree, write_report};
use velofcn_geom::{Plane, Projector, ProjectorConfig};

/// Arguments of `velofcn realism`.
#[derive(ClapArgs, Debug)]
#[command(
    about = "Compare simulated scans with real ones, statistic by statistic",
    long_about = "Compare simulated scans with real ones, statistic by statistic.\n\n\
        --real and --sim are KITTI trees (velodyne/*.bin, calib/, optionally label_2/). Every scan is projected \
        into the 64 x 512 front-view point map of eq. (1) (the default projector: 90 deg of azimuth, -25..2.2 deg \
        of elevation) and each statistic is pooled over the tree's frames:\n\n\
        - row fill: per row, the filled cells over all its cells. Distance: the mean over the 64 rows of the \
        absolute difference.\n\
        - empty runs along rows: the lengths of the maximal runs of empty cells along each row (holes; a wholly \
        empty row is one run of 512). Distance: Wasserstein-1 between the length distributions on a log2 scale, \
        in doublings.\n\
        - empty cells in cars (labelled frames only): per Car label, the map cells in the bounding rectangle of \
        its 8 projected box corners, and the share of them that have no point or a point more than 0.2 m beyond \
        the box's farthest corner (the ray went through the car). Distance: per distance bin (0-10, 10-20, 20-30, \
        30-40, 40+ m), Wasserstein-1 between the per-car shares; the mean over the bins both trees have.\n\
        - points per car (labelled frames only): the points of the raw scan inside each Car's 3D box. Distance: \
        per distance bin, Wasserstein-1 between the per-car log10(1 + points), in decades; the mean over bins. \
        The verdict compares medians bin by bin.\n\
        - range d of map points: the horizontal range of every map point (1 m bins to 150 m). Distance: \
        Wasserstein-1, metres.\n\
        - farthest return per row: per row, its largest d, averaged over frames. Distance: the mean over rows of \
        the absolute difference, metres.\n\
        - empty bottom rows (ego shadow): per column, the empty cells below its lowest filled cell, averaged over \
        frames. Distance: the mean over the 512 columns of the absolute difference, rows.\n\
        - ground height and ground roughness: per frame, the points 2 < x <= 20 m ahead with |y| <= 10 m; the \
        height is the 5th percentile of their z, the roughness the standard deviation of z within 0.3 m of it. \
        Distance: Wasserstein-1 between the per-frame values, metres.\n\
        - intensity: the reflectance (0..1) of every map point, 50 bins. Distance: Wasserstein-1.\n\n\
        Every distance is 0 for identical inputs and grows as one distribution moves from the other. Each \
        verdict compares one headline number of the two trees (the mean row fill, the median range, ...): \
        `close` within a tolerance, else which way the simulation is off (`too full`, `too far`, ...), and \
        `close on average, but the shape is off` when the headline numbers agree but the distance is large. Frames \
        without a label file skip the car statistics (the output says so). The command prints a table \
        (statistic, real summary, sim summary, distance, verdict), writes OUT/realism.json with every number \
        (both trees' profiles, histograms, per-car and per-frame values, and the comparison) and draws \
        OUT/realism.png, one panel per statistic, real in blue and simulated in orange, and OUT/realism-maps.png: \
        the d channel of the first real scan above the first simulated one, at the same size and in the same \
        colours as `velofcn inspect` draws it.",
    after_help = "Examples:\n  \
        velofcn simulate --out /tmp/s1 --frames 20 --seed 3\n  \
        velofcn realism --real ../shared/data/kitti/training --sim /tmp/s1/training --out /tmp/realism\n  \
        velofcn realism --real ../shared/data/kitti/testing --sim /tmp/s1/training --out /tmp/realism-testing"
)]
pub struct Args {
    /// The real KITTI tree (velodyne/, calib/, optionally label_2/).
    #[arg(long, value_name = "DIR")]
    pub real: PathBuf,
    /// The simulated KITTI tree (for `velofcn simulate --out S`, that is S/training).
    #[arg(long, value_name = "DIR")]
    pub sim: PathBuf,
    /// Folder for realism.json and realism.png, created if needed.
    #[arg(long, value_name = "DIR", default_value = "out/realism")]
    pub out: PathBuf,
    /// No progress bar.
    #[arg(long)]
    pub quiet: bool,
}

/// Reads one tree with a progress bar.
fn read_tree(which: &str, root: &Path, quiet: bool) -> Result<TreeStats> {
    let bar = if quiet {
        ProgressBar::hidden()
    } else {
        ProgressBar::new(0)
    };
    let template =
        format!("{{spinner}} {which:<4} [{{bar:40}}] {{pos}}/{{len}} frames {{per_sec}}");
    bar.set_style(ProgressStyle::with_template(&template)?.progress_chars("=> "));
    let stats = measure_tree(root, |done, total| {
        bar.set_length(total as u64);
        bar.set_position(done as u64);
    })
    .with_context(|| format!("reading the {which} tree {}", root.display()))?;
    bar.finish_and_clear();
    Ok(stats)
}

/// Measures both trees, writes the report and prints the table to `out`.
pub fn realism(args: &Args, out: &mut impl Write) -> Result<RealismReport> {
    let real = read_tree("real", &args.real, args.quiet)?;
    let sim = read_tree("sim", &args.sim, args.quiet)?;
    let report = RealismReport::new(real, sim);
    for (which, t) in [("real", &report.real), ("sim", &report.sim)] {
        writeln!(
            out,
            "{which}: {} ({} frames, {} labelled, {} cars)",
            t.root.display(),
            t.frames,
            t.labelled_frames,
            t.cars.len()
        )?;
    }
    writeln!(out)?;
    write!(out, "{}", format_table(&report.statistics))?;
    let skipped = report.skipped();
    if !skipped.is_empty() {
        writeln!(out)?;
        for s in &skipped {
            writeln!(out, "{s}")?;
        }
    }
    let (json, png) = write_report(&args.out, &report)?;
    let maps = args.out.join("realism-maps.png");
    draw_maps(&args.real, &args.sim, &maps)?;
    writeln!(
        out,
        "\nwrote {}, {} and {}",
        json.display(),
        png.display(),
        maps.display()
    )?;
    Ok(report)
}

/// Draws the d channel of each tree's first scan, the real one above the simulated one.
fn draw_maps(real: &Path, sim: &Path, out: &Path) -> Result<()> {
    let projector = Projector::new(ProjectorConfig::default())?;
    let (rows, cols) = (projector.rows(), projector.cols());
    let mut maps = Vec::new();
    for (which, root) in [("real", real), ("sim", sim)] {
        let scans = velofcn_kitti::velodyne_scans(root)
            .with_context(|| format!("listing the {which} tree {}", root.display()))?;
        let Some(first) = scans.first() else {
            anyhow::bail!("the {which} tree {} has no .bin scan", root.display());
        };
        let points = velofcn_kitti::read_velodyne(first)
            .with_context(|| format!("reading {}", first.display()))?;
        let (map, _) = projector.project(&points);
        let view = map.view();
        let log_d: Vec<f32> = view
            .plane(Plane::D)
            .iter()
            .map(|d| d.max(1e-3).ln())
            .collect();
        let name = first.file_stem().map(|s| s.to_string_lossy().into_owned());
        let caption = format!("{which} {}", name.unwrap_or_default());
        maps.push((caption, log_d, view.plane(Plane::Mask).to_vec()));
    }
    let panels: Vec<MapPanel<'_>> = maps
        .iter()
        .map(|(caption, values, mask)| MapPanel {
            caption,
            rows,
            cols,
            values,
            mask,
        })
        .collect();
    let (near, far) = (crate::inspect::D_NEAR_M.ln(), crate::inspect::D_FAR_M.ln());
    maps_png(out, &panels, near, far, (2, 5))
        .with_context(|| format!("writing {}", out.display()))?;
    Ok(())
}

/// Runs `velofcn realism`.
pub fn run(args: Args) -> Result<()> {
    realism(&args, &mut std::io::stdout().lock())?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn fixtures() -> PathBuf {
        Path::new(env!("CARGO_MANIFEST_DIR")).join("../velofcn-kitti/tests/fixtures/training")
    }

    #[test]
    fn a_tree_against_itself_prints_the_table_and_writes_both_files() {
        let out = std::env::temp_dir().join(format!("velofcn-cli-realism-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&out);
        let args = Args {
            real: fixtures(),
            sim: fixtures(),
            out: out.clone(),
            quiet: true,
        };
        let mut text = Vec::new();
        let report = realism(&args, &mut text).unwrap();
        let text = String::from_utf8(text).unwrap();
        assert!(
            text.contains("real: ") && text.contains("(2 frames, 2 labelled, 11 cars)"),
            "{text}"
        );
        assert!(
            text.contains("statistic") && text.contains("ground roughness"),
            "{text}"
        );
        assert!(
            report.statistics.iter().all(|c| c.distance == Some(0.0)),
            "{text}"
        );
        assert!(out.join("realism.json").is_file() && out.join("realism.png").is_file());
        // The two maps one above the other: 64 rows x 5 px each, 8 px apart, 512 columns x 2 px.
        let maps = std::fs::read(out.join("realism-maps.png")).unwrap();
        let (w, h) = (
            u32::from_be_bytes(maps[16..20].try_into().unwrap()),
            u32::from_be_bytes(maps[20..24].try_into().unwrap()),
        );
        assert_eq!((w, h), (1024, 2 * 320 + 8));
        std::fs::remove_dir_all(&out).unwrap();
    }

    #[test]
    fn a_missing_tree_is_named() {
        let args = Args {
            real: PathBuf::from("/nonexistent/kitti"),
            sim: fixtures(),
            out: std::env::temp_dir(),
            quiet: true,
        };
        let e = format!("{:#}", realism(&args, &mut Vec::new()).unwrap_err());
        assert!(
            e.contains("/nonexistent/kitti") && e.contains("real"),
            "{e}"
        );
    }
}
