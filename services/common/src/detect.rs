//! detect: joins each box map with its point map by sequence number (both read in place),
//! decodes candidates, runs the paper's NMS and the tracker, and publishes detections and
//! tracks every frame, empty or not.

use std::collections::VecDeque;
use std::time::{Duration, Instant};

use anyhow::Result;
use velofcn_detect::{Detector, Tracker};
use velofcn_ipc::{Bus, MapSample, MapSubscriber, ObjectPublisher, Waiter};
use velofcn_msgs::{
    BOX_MAP_PLANES, BoxMapView, Detection, Detections, FrameHeader, POINT_MAP_PLANES, Stage,
    StageStamp, StageStats, Track, Tracks, topics,
};
use velofcn_trace::{monotonic_ns, process_cpu_ns};

use crate::runtime::{StageEnv, setup, stopping};

/// `velofcn-detect`'s main.
pub fn main() -> Result<()> {
    let (env, _threads) = setup("detect", |c| &c.process.detect)?;
    run(&env)
}

/// A library detection as a message.
pub fn to_msg(d: &velofcn_detect::Detection) -> Detection {
    let b = &d.bbox;
    Detection {
        x: b.center.x as f32,
        y: b.center.y as f32,
        z: b.center.z as f32,
        length: b.length as f32,
        width: b.width as f32,
        height: b.height as f32,
        yaw: b.yaw as f32,
        score: d.score,
        support: d.num_points,
        reserved: 0,
    }
}

fn track_msg(t: &velofcn_detect::Track) -> Track {
    let b = &t.bbox;
    Track {
        id: t.id,
        bbox: Detection {
            x: b.center.x as f32,
            y: b.center.y as f32,
            z: b.center.z as f32,
            length: b.length as f32,
            width: b.width as f32,
            height: b.height as f32,
            yaw: b.yaw as f32,
            score: 1.0,
            support: t.hits,
            reserved: 0,
        },
        vx: t.velocity.x as f32,
        vy: t.velocity.y as f32,
        age: t.age,
        misses: t.misses,
    }
}

/// The detect loop until Ctrl-C.
pub fn run(env: &StageEnv) -> Result<()> {
    let c = &env.config;
    let mut detector = Detector::new(c.detect)?;
    let mut tracker = Tracker::new(c.tracker)?;
    let bus = Bus::new("velofcn_detect", &c.ipc.prefix)?;
    let mut points =
        MapSubscriber::new(&bus, topics::POINT_MAP, POINT_MAP_PLANES, &c.ipc.point_map)?;
    let mut boxes = MapSubscriber::new(&bus, topics::BOX_MAP, BOX_MAP_PLANES, &c.ipc.box_map)?;
    let mut det_pub =
        ObjectPublisher::<Detections>::new(&bus, topics::DETECTIONS, &c.ipc.detections)?;
    let mut trk_pub = ObjectPublisher::<Tracks>::new(&bus, topics::TRACKS, &c.ipc.tracks)?;
    let waiter = Waiter::new()?;
    let mut woke = [false, false];
    // Point maps waiting for their box map; holding samples counts against max_borrowed.
    let hold = c.ipc.point_map.max_borrowed.saturating_sub(1).max(1);
    let mut pending: VecDeque<MapSample> = VecDeque::with_capacity(hold + 1);
    let pid = std::process::id();
    let (mut unjoined, mut wrong_dims) = (0u64, 0u64);
    let mut last_cleanup = Instant::now();
    tracing::info!(hold, "detect running");
    while !stopping(&env.stop) {
        waiter.wait_into(&[&boxes, &points], Duration::from_millis(100), &mut woke)?;
        while let Some(p) = points.receive()? {
            if pending.len() == hold {
                pending.pop_front();
            }
            pending.push_back(p);
        }
        while let Some(b) = boxes.receive()? {
            let start = monotonic_ns();
            let seq = b.header().seq;
            let _span = tracing::info_span!("detect", seq).entered();
            while pending.front().is_some_and(|p| p.header().seq < seq) {
                pending.pop_front();
            }
            let Some(pm) = pending.front().filter(|p| p.header().seq == seq) else {
                unjoined += 1;
                tracing::warn!(
                    seq,
                    unjoined,
                    "box map without its point map: frame dropped"
                );
                continue;
            };
            let bm = BoxMapView::new(b.header(), b.data())?;
            if (pm.header().rows, pm.header().cols) != (b.header().rows, b.header().cols) {
                wrong_dims += 1;
                tracing::warn!(seq, "point map and box map dimensions differ: rejected");
                continue;
            }
            let dets =
                detector.detect(pm.data(), bm.rows(), bm.cols(), bm.objectness(), bm.boxes())?;
            let stamp_s = b.header().sensor_stamp_ns as f64 * 1e-9;
            let mut header: FrameHeader = *b.header();
            header.planes = 0;
            let mut dl = det_pub.loan()?;
            dl.payload_mut().fill(dets.iter().map(to_msg));
            let tracks = tracker.update(dets, stamp_s);
            let mut tl = trk_pub.loan()?;
            tl.payload_mut().fill(tracks.iter().map(track_msg));
            let (rb, rp, pd) = (boxes.stats(), points.stats(), det_pub.stats());
            header.stats[Stage::Detect.index()] = StageStats {
                pid,
                generation: env.generation,
                cpu_ns: process_cpu_ns(),
                received: rb.received,
                dropped_in: rb.dropped + unjoined,
                rejected: rb.rejected + rp.rejected + wrong_dims,
                published: pd.published + 1,
                dropped_out: pd.failed,
            };
            header.stamps[Stage::Detect.index()] = StageStamp {
                start_ns: start,
                end_ns: monotonic_ns(),
            };
            *dl.header_mut() = header;
            *tl.header_mut() = header;
            pending.pop_front();
            drop(b);
            det_pub.send(dl)?;
            trk_pub.send(tl)?;
        }
        if last_cleanup.elapsed() > Duration::from_secs(1) {
            bus.cleanup_dead_nodes();
            last_cleanup = Instant::now();
        }
    }
    tracing::info!(boxes = ?boxes.stats(), points = ?points.stats(), unjoined, "detect stopped");
    Ok(())
}
