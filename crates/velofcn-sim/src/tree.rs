//! Writing simulated frames as a KITTI `training/` tree.

use crate::error::SimError;
use crate::sim::{SequenceSim, SimFrame, Simulator};
use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use velofcn_kitti::{write_labels, write_velodyne};

/// The sub-directories of `training/` that every tree has.
pub const TREE_DIRS: [&str; 3] = ["velodyne", "label_2", "calib"];
/// The extra sub-directory of sequence trees: per frame, one line per ground-truth object.
pub const TRACKS_DIR: &str = "tracks";

fn mkdirs(root: &Path, with_tracks: bool) -> Result<PathBuf, SimError> {
    let training = root.join("training");
    let extra = with_tracks.then_some(TRACKS_DIR);
    for d in TREE_DIRS.iter().copied().chain(extra) {
        let p = training.join(d);
        std::fs::create_dir_all(&p).map_err(|source| SimError::Io {
            path: p.clone(),
            source,
        })?;
    }
    Ok(training)
}

/// Writes one frame as `training/{velodyne,label_2,calib}/{id}.{bin,txt,txt}`.
pub fn write_frame(training: &Path, id: &str, frame: &SimFrame) -> Result<(), SimError> {
    write_velodyne(
        training.join("velodyne").join(format!("{id}.bin")),
        &frame.points,
    )?;
    write_labels(
        training.join("label_2").join(format!("{id}.txt")),
        &frame.labels,
    )?;
    frame
        .calib
        .write(training.join("calib").join(format!("{id}.txt")))?;
    Ok(())
}

/// The `tracks/` text of a frame: a header line, then per object `track_id type x y z l w h yaw vx vy label_line`
/// (lidar frame, geometric centre; `label_line` is the 0-based line in `label_2`, -1 when not labelled).
pub fn tracks_text(frame: &SimFrame) -> String {
    let mut s = String::from("# track_id type x y z length width height yaw vx vy label_line\n");
    for (i, o) in frame.objects.iter().enumerate() {
        let b = &o.bbox;
        let line = frame
            .label_index
            .get(i)
            .copied()
            .flatten()
            .map_or(-1, |l| l as i64);
        let _ = writeln!(
            s,
            "{} {} {:.4} {:.4} {:.4} {:.4} {:.4} {:.4} {:.6} {:.4} {:.4} {}",
            o.track_id,
            o.kind.as_str(),
            b.center.x,
            b.center.y,
            b.center.z,
            b.length,
            b.width,
            b.height,
            b.yaw,
            o.velocity.x,
            o.velocity.y,
            line
        );
    }
    s
}

/// Writes frames `0..frames` of `sim` under `out_dir/training/`, ids `000000`, `000001`, ...; `progress` is
/// called after each frame with the number written so far.
pub fn write_tree(
    out_dir: &Path,
    sim: &mut Simulator,
    frames: u64,
    mut progress: impl FnMut(u64),
) -> Result<(), SimError> {
    let training = mkdirs(out_dir, false)?;
    let mut frame = SimFrame::default();
    for i in 0..frames {
        sim.frame_into(i, &mut frame);
        write_frame(&training, &format!("{i:06}"), &frame)?;
        progress(i + 1);
    }
    Ok(())
}

/// Writes frames `0..frames` of a 10 Hz sequence like [`write_tree`], plus `training/tracks/{id}.txt` with the
/// ground-truth track ids and velocities (see [`tracks_text`]).
pub fn write_sequence_tree(
    out_dir: &Path,
    seq: &mut SequenceSim,
    frames: u64,
    mut progress: impl FnMut(u64),
) -> Result<(), SimError> {
    let training = mkdirs(out_dir, true)?;
    let mut frame = SimFrame::default();
    for i in 0..frames {
        seq.frame_into(i, &mut frame);
        let id = format!("{i:06}");
        write_frame(&training, &id, &frame)?;
        let p = training.join(TRACKS_DIR).join(format!("{id}.txt"));
        std::fs::write(&p, tracks_text(&frame))
            .map_err(|source| SimError::Io { path: p, source })?;
        progress(i + 1);
    }
    Ok(())
}
