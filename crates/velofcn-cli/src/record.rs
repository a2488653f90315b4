//! `velofcn record --out FILE.mcap`: records a running pipeline for Foxglove, and optionally draws one
//! recorded frame as a bird's-eye view, read back from the file.

use std::path::{Path, PathBuf};
use std::time::Duration;

use anyhow::{Context, Result, bail};
use indicatif::{ProgressBar, ProgressStyle};
use nalgebra::Vector3;
use velofcn_eval::plot::{BevView, BoxLayer, DETECTION, Rgb, bev_png};
use velofcn_foxglove::{RecordedBox, Recorder, check_output_path, read_recording};
use velofcn_geom::Box3;

use crate::foxglove_tap::{FrameTap, Until, clock_now, load_config};

/// Record a running pipeline to an MCAP file that Foxglove opens.
///
/// Subscribes to the point map, detections and tracks topics of a running pipeline (`velofcn launch`,
/// `velofcn demo --prefix P`), joins them by sequence number and writes each frame to FILE: the point cloud
/// (`/velofcn/points`, foxglove.PointCloud in the `velodyne` frame), the detections and tracks as 3D boxes
/// (`/velofcn/detections`, `/velofcn/tracks`, foxglove.SceneUpdate), the transform `base_link` -> `velodyne`
/// (`/tf`) and the per-stage latency (`/velofcn/latency`, JSON). Open the file in Foxglove with the layout
/// `docs/foxglove-layout.json` (see `docs/foxglove.md`).
///
/// The output path is checked before anything else (its folder must exist; it must not be a directory, nor an
/// existing file without --force). Ctrl-C ends the recording and finishes the file cleanly.
#[derive(Debug, Clone, clap::Args)]
#[command(
    after_help = "Example:\n  velofcn demo --prefix demo/ --frames 300 &\n  \
velofcn record --prefix demo/ --out run.mcap --frames 100 --png run-bev.png"
)]
pub struct Args {
    /// The MCAP file to write (zstd-compressed chunks).
    #[arg(long)]
    pub out: PathBuf,
    /// Stop after this many frames (0: until Ctrl-C or --duration).
    #[arg(long, default_value_t = 0)]
    pub frames: u64,
    /// Stop after this many seconds (0: no limit).
    #[arg(long, default_value_t = 0.0)]
    pub duration: f64,
    /// Service-name prefix of the pipeline (overrides the config's `ipc.prefix`).
    #[arg(long)]
    pub prefix: Option<String>,
    /// Pipeline config (for the prefix and the topics' QoS).
    #[arg(long, default_value = "config/pipeline.toml")]
    pub config: PathBuf,
    /// Overwrite FILE if it exists.
    #[arg(long)]
    pub force: bool,
    /// After recording, read FILE back and draw one frame as a bird's-eye view PNG here: its points, the
    /// detections (blue) and the tracks (coloured by track id, as in Foxglove).
    #[arg(long)]
    pub png: Option<PathBuf>,
    /// The recorded frame that --png draws, counted from 0 [default: the last one].
    #[arg(long)]
    pub png_frame: Option<usize>,
    /// Record nothing: draw --png from FILE, an existing recording.
    #[arg(long, requires = "png")]
    pub draw_only: bool,
}

/// `velofcn record`.
pub fn run(a: Args) -> Result<()> {
    if let (true, Some(png)) = (a.draw_only, &a.png) {
        check_output_path(png, true)?;
        return draw(&a.out, png, a.png_frame);
    }
    check_output_path(&a.out, a.force)?;
    if let Some(png) = &a.png {
        check_output_path(png, true)?;
    }
    let stop = velofcn_trace::stop_flag()?;
    let c = load_config(&a.config, a.prefix.as_deref())?;
    let mut recorder = Recorder::create(&a.out, a.force)?;
    let mut tap = FrameTap::new(&c, "velofcn_record")?;
    eprintln!(
        "recording the pipeline of prefix {:?} to {} (Ctrl-C ends the file)",
        c.ipc.prefix,
        a.out.display()
    );
    let bar = progress(a.frames)?;
    let clock = clock_now();
    let until = Until::starting_now(&stop, a.frames, a.duration);
    while !until.done(recorder.frames()) {
        let mut seq = None;
        tap.poll(Duration::from_millis(100), |f| {
            if !until.done(recorder.frames()) {
                recorder.write(f, &clock);
                seq = Some(f.header.seq);
            }
        })?;
        if let Some(s) = seq {
            bar.set_position(recorder.frames());
            bar.set_message(format!("frame {s}"));
        }
    }
    bar.finish_and_clear();
    let frames = recorder
        .finish()
        .with_context(|| format!("finishing {}", a.out.display()))?;
    println!(
        "recorded {frames} frames to {} ({} incomplete frames skipped)",
        a.out.display(),
        tap.incomplete()
    );
    if let Some(png) = &a.png {
        draw(&a.out, png, a.png_frame)?;
    }
    Ok(())
}

fn progress(frames: u64) -> Result<ProgressBar> {
    let (bar, template) = if frames > 0 {
        (
            ProgressBar::new(frames),
            "{bar:40} {pos}/{len} frames {msg} [{elapsed_precise}]",
        )
    } else {
        (
            ProgressBar::new_spinner(),
            "{spinner} {pos} frames {msg} [{elapsed_precise}]",
        )
    };
    bar.set_style(ProgressStyle::with_template(template).map_err(|e| anyhow::anyhow!("{e}"))?);
    bar.enable_steady_tick(Duration::from_millis(250));
    Ok(bar)
}

fn to_box(b: &RecordedBox) -> Box3 {
    let [x, y, z] = b.center;
    Box3::new(
        Vector3::new(x, y, z),
        b.size[0],
        b.size[1],
        b.size[2],
        b.yaw,
    )
}

fn rgb(c: [f64; 4]) -> Rgb {
    [c[0], c[1], c[2]].map(|v| (v.clamp(0.0, 1.0) * 255.0).round() as u8)
}

/// Reads the recording `mcap` back and draws its frame `frame` (default: the last) to `png` with the BEV
/// plotting of `velofcn eval` and `velofcn detect`: points grey, detections blue, tracks in their colours.
pub fn draw(mcap: &Path, png: &Path, frame: Option<usize>) -> Result<()> {
    let data = std::fs::read(mcap).with_context(|| format!("reading {}", mcap.display()))?;
    let rec = read_recording(&data).with_context(|| format!("reading {}", mcap.display()))?;
    let Some(last) = rec.frames.len().checked_sub(1) else {
        bail!("{}: no frame recorded, nothing to draw", mcap.display());
    };
    let k = frame.unwrap_or(last);
    let Some(f) = rec.frames.get(k) else {
        bail!(
            "{}: frame {k} asked for, the file has {} frames",
            mcap.display(),
            last + 1
        );
    };
    let points: Vec<[f64; 2]> = f
        .points
        .iter()
        .map(|p| [p[0] as f64, p[1] as f64])
        .collect();
    let detections: Vec<Box3> = f.detections.iter().map(to_box).collect();
    let tracks: Vec<(Box3, Rgb)> = f.tracks.iter().map(|t| (to_box(t), rgb(t.color))).collect();
    let mut layers = vec![BoxLayer {
        boxes: &detections,
        color: DETECTION,
        thick: 3,
    }];
    for (b, color) in &tracks {
        layers.push(BoxLayer {
            boxes: std::slice::from_ref(b),
            color: *color,
            thick: 1,
        });
    }
    let seq = f
        .latency
        .as_ref()
        .map_or(String::from("?"), |l| l.seq.to_string());
    let caption = format!(
        "{} frame {k} (seq {seq}): {} points, {} detections (blue), {} tracks (thin, colour by id)",
        mcap.file_name()
            .map_or(String::new(), |n| n.to_string_lossy().into_owned()),
        f.points.len(),
        detections.len(),
        tracks.len()
    );
    bev_png(png, &caption, &BevView::default(), &points, &layers)
        .with_context(|| format!("writing {}", png.display()))?;
    println!("frame {k} of {} drawn to {}", mcap.display(), png.display());
    Ok(())
}
