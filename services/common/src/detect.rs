//! detect: joins each box map with its point map by sequence number (both read in place),
//! decodes the candidates (the inverse of eq. 3), runs the paper's NMS and the tracker, and
//! publishes detections and tracks every frame, empty or not.

use anyhow::Result;
use velofcn_config::PipelineConfig;
use velofcn_detector::{Detector, Tracker};
use velofcn_geom::{Box3, PointMapRef};
use velofcn_ipc::Bus;
use velofcn_msgs::{BoxMapView, Detection, Detections, Stage, Track, Tracks, point_map};

use crate::ports::{DetectOutput, JoinBoxMap};
use crate::stage::{Task, Verdict, serve};

/// What detect reads for one frame.
#[derive(Debug, Clone, Copy)]
pub struct DetectIn<'a> {
    /// The point map (the exact point of each cell).
    pub points: PointMapRef<'a>,
    /// The network's output for it.
    pub boxes: BoxMapView<'a>,
    /// The frame's sensor stamp, seconds (the tracker's clock).
    pub stamp_s: f64,
}

/// Decoding, NMS and tracking: a point map and its box map in, detections and tracks out.
#[derive(Debug)]
pub struct Detect {
    detector: Detector,
    tracker: Tracker,
}

/// A box as the message's fields (centre, size, yaw; metres and radians, lidar frame).
fn box_msg(
    b: &Box3,
    score: f32,
    support: u32,
    heading_confidence: f32,
    confidence: f32,
) -> Detection {
    Detection {
        x: b.center.x as f32,
        y: b.center.y as f32,
        z: b.center.z as f32,
        length: b.length as f32,
        width: b.width as f32,
        height: b.height as f32,
        yaw: b.yaw as f32,
        score,
        support,
        heading_confidence,
        confidence,
    }
}

/// A library detection as a message.
pub fn to_msg(d: &velofcn_detector::Detection) -> Detection {
    box_msg(
        &d.bbox,
        d.score,
        d.num_points,
        d.heading_confidence,
        d.confidence,
    )
}

/// A library track as a message (its box's score is 1, its support the track's hits, its confidence the last
/// matched detection's).
pub fn track_msg(t: &velofcn_detector::Track) -> Track {
    Track {
        id: t.id,
        bbox: box_msg(&t.bbox, 1.0, t.hits, t.heading_confidence, t.confidence),
        vx: t.velocity.x as f32,
        vy: t.velocity.y as f32,
        age: t.age,
        misses: t.misses,
    }
}

impl Task for Detect {
    const STAGE: Stage = Stage::Detect;
    type In<'a> = DetectIn<'a>;
    type Out<'a> = (&'a mut Detections, &'a mut Tracks);

    fn new(config: &PipelineConfig, _threads: usize) -> Result<Self> {
        Ok(Self {
            detector: Detector::new(config.detect)?,
            tracker: Tracker::new(config.tracker)?,
        })
    }

    /// Detects in `input` and updates the tracks; a box map whose dimensions differ from its
    /// point map's is rejected.
    fn process(&mut self, input: DetectIn<'_>, (dets, tracks): Self::Out<'_>) -> Result<Verdict> {
        let (p, b) = (input.points, input.boxes);
        if (p.rows(), p.cols()) != (b.rows(), b.cols()) {
            return Ok(Verdict::Reject("point map and box map dimensions differ"));
        }
        let found = self
            .detector
            .detect(p, b.objectness(), b.boxes_and_heading())?;
        dets.fill(found.iter().map(to_msg));
        let t = self.tracker.update(found, input.stamp_s);
        tracks.fill(t.iter().map(track_msg));
        Ok(Verdict::Publish)
    }
}

const ABOUT: &str = "velofcn's detect stage: joins each velofcn/box_map sample with its \
velofcn/point_map by sequence number, decodes boxes (the inverse of eq. 3), runs the paper's \
NMS (and the pipeline's additions in [detect]) and the tracker, and publishes velofcn/detections \
and velofcn/tracks every frame.";

/// `velofcn-detect`'s main.
pub fn main() -> Result<()> {
    let open = |bus: &Bus, c: &PipelineConfig| {
        Ok((JoinBoxMap::open(bus, c)?, DetectOutput::open(bus, c)?))
    };
    serve(
        "velofcn-detect",
        ABOUT,
        |c| &c.process.detect,
        open,
        |t: &mut Detect, f, (d, k)| {
            let input = DetectIn {
                points: point_map(f.points.header(), f.points.data())?,
                boxes: BoxMapView::new(f.boxes.header(), f.boxes.data())?,
                stamp_s: f.boxes.header().sensor_stamp_ns as f64 * 1e-9,
            };
            t.process(input, (d.payload_mut(), k.payload_mut()))
        },
    )
}

#[cfg(test)]
mod tests;
