//! What `velofcn record` and `velofcn view` share: a subscriber on the point map, detections and tracks topics
//! of a running pipeline whose samples are joined into frames by sequence number, the clock map for their
//! stamps, and the run's stop conditions.

use std::path::Path;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant, SystemTime, UNIX_EPOCH};

use anyhow::Result;
use velofcn_config::PipelineConfig;
use velofcn_foxglove::{ClockMap, FrameJoiner, FrameView};
use velofcn_ipc::{Bus, MapSubscriber, ObjectSubscriber, Waiter};
use velofcn_msgs::{Detections, POINT_MAP_PLANES, Tracks, topics};

/// Frames in assembly at once: the point map of frame `n` waits for the network and detect (a few frames at
/// 10 Hz on a slow host), so this is well above the pipeline's depth.
const JOIN_DEPTH: usize = 8;

/// The pipeline config of `config`, with `prefix` replacing `ipc.prefix` when given.
pub fn load_config(config: &Path, prefix: Option<&str>) -> Result<PipelineConfig> {
    let (mut c, _) = PipelineConfig::find_and_load(config)?;
    if let Some(p) = prefix {
        c.ipc.prefix = p.to_string();
    }
    Ok(c)
}

/// The map from CLOCK_MONOTONIC to the Unix clock, read now.
pub fn clock_now() -> ClockMap {
    let mono = velofcn_trace::monotonic_ns();
    let unix = SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .map_or(0, |d| d.as_nanos() as u64);
    ClockMap::new(mono, unix)
}

/// Subscribers on the three topics of a frame, and the joiner.
pub struct FrameTap {
    _bus: Bus,
    points: MapSubscriber,
    detections: ObjectSubscriber<Detections>,
    tracks: ObjectSubscriber<Tracks>,
    waiter: Waiter,
    woke: [bool; 3],
    joiner: FrameJoiner,
    malformed: u64,
}

impl FrameTap {
    /// Subscribes as node `node` under the config's prefix, with the config's QoS (the topics are created if
    /// the pipeline is not up yet).
    pub fn new(c: &PipelineConfig, node: &str) -> Result<Self> {
        let bus = Bus::new(node, &c.ipc.prefix)?;
        let points =
            MapSubscriber::new(&bus, topics::POINT_MAP, POINT_MAP_PLANES, &c.ipc.point_map)?;
        let detections =
            ObjectSubscriber::<Detections>::new(&bus, topics::DETECTIONS, &c.ipc.detections)?;
        let tracks = ObjectSubscriber::<Tracks>::new(&bus, topics::TRACKS, &c.ipc.tracks)?;
        Ok(Self {
            _bus: bus,
            points,
            detections,
            tracks,
            waiter: Waiter::new()?,
            woke: [false; 3],
            joiner: FrameJoiner::new(JOIN_DEPTH),
            malformed: 0,
        })
    }

    /// Waits up to `timeout` for samples, drains all three topics, and calls `each` for every frame completed;
    /// returns how many. A frame whose point map does not match its header is skipped and counted.
    pub fn poll(&mut self, timeout: Duration, mut each: impl FnMut(&FrameView<'_>)) -> Result<u64> {
        self.waiter.wait_into(
            &[&self.points, &self.detections, &self.tracks],
            timeout,
            &mut self.woke,
        )?;
        let mut done = 0;
        let mut emit = |joiner: &mut FrameJoiner, slot: Option<usize>, malformed: &mut u64| {
            let Some(i) = slot else { return };
            match joiner.frame(i) {
                Some(Ok(f)) => {
                    each(&f);
                    done += 1;
                }
                Some(Err(e)) => {
                    *malformed += 1;
                    tracing::warn!("skipping a frame: {e}");
                }
                None => {}
            }
            joiner.release(i);
        };
        while let Some(s) = self.points.receive()? {
            let slot = self.joiner.push_points(s.header(), s.data());
            emit(&mut self.joiner, slot, &mut self.malformed);
        }
        while let Some(s) = self.detections.receive()? {
            let slot = self.joiner.push_detections(s.header(), s.payload());
            emit(&mut self.joiner, slot, &mut self.malformed);
        }
        while let Some(s) = self.tracks.receive()? {
            let slot = self.joiner.push_tracks(s.header(), s.payload());
            emit(&mut self.joiner, slot, &mut self.malformed);
        }
        Ok(done)
    }

    /// Frames dropped: some part never arrived (lost by safe overflow, or the subscriber started mid-frame),
    /// or the point map did not match its header.
    pub fn incomplete(&self) -> u64 {
        self.joiner.incomplete() + self.malformed
    }
}

/// When a run stops: Ctrl-C, a frame count, a duration.
pub struct Until<'a> {
    /// Ctrl-C (or SIGTERM).
    pub stop: &'a AtomicBool,
    /// Frames to take (0: no limit).
    pub frames: u64,
    /// Seconds to run (0: no limit).
    pub duration: Duration,
    /// When the run started.
    pub t0: Instant,
}

impl<'a> Until<'a> {
    /// A run that starts now and ends on `stop`, after `frames` frames (0: no limit) or after `seconds`
    /// (0 or less: no limit).
    pub fn starting_now(stop: &'a AtomicBool, frames: u64, seconds: f64) -> Self {
        Self {
            stop,
            frames,
            duration: Duration::from_secs_f64(seconds.max(0.0)),
            t0: Instant::now(),
        }
    }

    /// Whether the run is over after `frames` frames.
    pub fn done(&self, frames: u64) -> bool {
        self.stop.load(Ordering::SeqCst)
            || (self.frames > 0 && frames >= self.frames)
            || (!self.duration.is_zero() && self.t0.elapsed() >= self.duration)
    }
}
