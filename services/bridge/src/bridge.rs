//! The bridge loop: reads detections and tracks (and, with `[bridge] points`, point maps) from
//! iceoryx2 through velofcn-ipc and publishes each as one JSON sample on Zenoh.
//!
//! It never holds up the pipeline: iceoryx2's safe overflow means detect never waits for the
//! bridge (a full queue loses its oldest sample, which the bridge counts as `dropped_in`), and
//! every `put` uses [`CongestionControl::Drop`], so a stalled Zenoh subscriber costs the bridge at
//! most Zenoh's short wait before it drops. Without a session (a client whose router is down),
//! samples are still read and counted, and the open is retried with a back-off.

use std::path::Path;
use std::time::{Duration, Instant};

use anyhow::Result;
use velofcn_config::PipelineConfig;
use velofcn_ipc::{Bus, MapSubscriber, ObjectSubscriber, Waiter, Wakeable};
use velofcn_msgs::{
    Detections, MAX_DETECTIONS, MAX_TRACKS, POINT_MAP_PLANES, Tracks, point_map, topics,
};
use velofcn_trace::monotonic_ns;
use zenoh::Wait;
use zenoh::pubsub::Publisher;
use zenoh::qos::CongestionControl;

use crate::counts::{BridgeCounts, KeyCounts};
use crate::session::{Keys, SessionSpec};
use crate::wire::{DetectionsMsg, PointsMsg, TracksMsg, WireFrame, encode};

/// How long one wait for a sample lasts before the loop looks at its stop flag again.
const WAIT: Duration = Duration::from_millis(100);
/// The first and the longest pause between attempts to open the session.
const OPEN_RETRY: (Duration, Duration) = (Duration::from_millis(500), Duration::from_secs(5));

/// The open session and its publishers.
struct Zenoh {
    _session: zenoh::Session,
    detections: Publisher<'static>,
    tracks: Publisher<'static>,
    points: Option<Publisher<'static>>,
}

impl Zenoh {
    fn open(spec: &SessionSpec, keys: &Keys, points: bool) -> Result<Self> {
        let session = spec.open()?;
        let declare = |key: &zenoh::key_expr::KeyExpr<'static>, express: bool| {
            session
                .declare_publisher(key.clone())
                .congestion_control(CongestionControl::Drop)
                .express(express)
                .wait()
                .map_err(|e| anyhow::anyhow!("declaring the publisher of {key}: {e}"))
        };
        Ok(Self {
            detections: declare(&keys.detections, true)?,
            tracks: declare(&keys.tracks, true)?,
            points: points.then(|| declare(&keys.points, false)).transpose()?,
            _session: session,
        })
    }
}

/// Hands `payload` to `publisher` (if there is a session) and counts the outcome.
pub fn publish(publisher: Option<&Publisher<'_>>, payload: &[u8], c: &mut KeyCounts) {
    let Some(p) = publisher else {
        c.no_session += 1;
        return;
    };
    let matching = p.matching_status().wait().map(|m| m.matching());
    match p.put(payload).wait() {
        Err(e) => {
            c.failed += 1;
            if c.failed == 1 || c.failed.is_multiple_of(100) {
                tracing::warn!(key = %p.key_expr(), failed = c.failed, error = %e, "put failed");
            }
        }
        // An unknown matching status counts as delivered: the put itself succeeded.
        Ok(()) if matching.unwrap_or(true) => c.published += 1,
        Ok(()) => c.unmatched += 1,
    }
}

/// The bridge: its iceoryx2 subscribers, its Zenoh session, its reused messages and counters.
pub struct Bridge {
    spec: SessionSpec,
    keys: Keys,
    with_points: bool,
    zenoh: Option<Zenoh>,
    next_open: Instant,
    open_delay: Duration,
    detections: ObjectSubscriber<Detections>,
    tracks: ObjectSubscriber<Tracks>,
    points: Option<MapSubscriber>,
    waiter: Waiter,
    det_msg: DetectionsMsg,
    track_msg: TracksMsg,
    point_msg: PointsMsg,
    buf: Vec<u8>,
    counts: BridgeCounts,
}

impl Bridge {
    /// Subscribes on `bus` and checks the key expressions; the session opens in [`Bridge::run`].
    pub fn new(bus: &Bus, c: &PipelineConfig) -> Result<Self> {
        let ipc = &c.ipc;
        let cells = c.projection.rows * c.projection.cols;
        Ok(Self {
            spec: SessionSpec::from(&c.bridge),
            keys: Keys::new(&ipc.prefix)?,
            with_points: c.bridge.points,
            zenoh: None,
            next_open: Instant::now(),
            open_delay: OPEN_RETRY.0,
            detections: ObjectSubscriber::<Detections>::new(
                bus,
                topics::DETECTIONS,
                &ipc.detections,
            )?,
            tracks: ObjectSubscriber::<Tracks>::new(bus, topics::TRACKS, &ipc.tracks)?,
            points: c
                .bridge
                .points
                .then(|| {
                    MapSubscriber::new(bus, topics::POINT_MAP, POINT_MAP_PLANES, &ipc.point_map)
                })
                .transpose()?,
            waiter: Waiter::new()?,
            det_msg: DetectionsMsg::with_capacity(MAX_DETECTIONS),
            track_msg: TracksMsg::with_capacity(MAX_TRACKS),
            point_msg: PointsMsg::with_capacity(cells, c.bridge.points_stride),
            buf: Vec::with_capacity(64 * 1024),
            counts: BridgeCounts::default(),
        })
    }

    /// The counters so far.
    pub fn counts(&self) -> BridgeCounts {
        let mut c = self.counts;
        c.detections.observe(self.detections.stats());
        c.tracks.observe(self.tracks.stats());
        if let Some(p) = &self.points {
            c.points.observe(p.stats());
        }
        c
    }

    /// Opens the session when it is due (at once, then after a doubling pause while it fails).
    fn open_if_due(&mut self) {
        if self.zenoh.is_some() || Instant::now() < self.next_open {
            return;
        }
        match Zenoh::open(&self.spec, &self.keys, self.with_points) {
            Ok(z) => {
                self.counts.session_opens += 1;
                self.open_delay = OPEN_RETRY.0;
                tracing::info!(mode = ?self.spec.mode, listen = ?self.spec.listen, connect = ?self.spec.connect, detections = %self.keys.detections, "zenoh session open");
                self.zenoh = Some(z);
            }
            Err(e) => {
                self.counts.session_failures += 1;
                tracing::warn!(retry_ms = self.open_delay.as_millis() as u64, "{e:#}");
                self.next_open = Instant::now() + self.open_delay;
                self.open_delay = (self.open_delay * 2).min(OPEN_RETRY.1);
            }
        }
    }

    /// Reads and publishes everything queued.
    fn drain(&mut self) -> Result<()> {
        let z = self.zenoh.as_ref();
        while let Some(s) = self.detections.receive()? {
            let c = &mut self.counts.detections;
            c.received += 1;
            let d = s.payload();
            self.det_msg.set(
                WireFrame::new(s.header(), monotonic_ns()),
                d.truncated,
                d.as_slice(),
            );
            drop(s);
            match encode(&self.det_msg, &mut self.buf) {
                Ok(()) => publish(z.map(|z| &z.detections), &self.buf, c),
                Err(_) => c.failed += 1,
            }
        }
        while let Some(s) = self.tracks.receive()? {
            let c = &mut self.counts.tracks;
            c.received += 1;
            let t = s.payload();
            self.track_msg.set(
                WireFrame::new(s.header(), monotonic_ns()),
                t.truncated,
                t.as_slice(),
            );
            drop(s);
            match encode(&self.track_msg, &mut self.buf) {
                Ok(()) => publish(z.map(|z| &z.tracks), &self.buf, c),
                Err(_) => c.failed += 1,
            }
        }
        if let Some(sub) = self.points.as_mut() {
            while let Some(s) = sub.receive()? {
                let c = &mut self.counts.points;
                c.received += 1;
                // The subscriber checked the dimensions against the header; a mismatch here is
                // counted, never a panic.
                let Ok(map) = point_map(s.header(), s.data()) else {
                    c.failed += 1;
                    continue;
                };
                self.point_msg
                    .set(WireFrame::new(s.header(), monotonic_ns()), map);
                drop(s);
                match encode(&self.point_msg, &mut self.buf) {
                    Ok(()) => publish(z.and_then(|z| z.points.as_ref()), &self.buf, c),
                    Err(_) => c.failed += 1,
                }
            }
        }
        Ok(())
    }

    /// Runs until `stopping()` says so; logs the counters every `stats_every` (and writes them
    /// to `stats_file`, if given) and once more at the end. Cleans up dead nodes once a second.
    pub fn run(
        &mut self,
        bus: &Bus,
        stopping: impl Fn() -> bool,
        stats_every: Duration,
        stats_file: Option<&Path>,
    ) -> Result<BridgeCounts> {
        let mut last_cleanup = Instant::now();
        let mut last_stats = Instant::now();
        let mut woke = [false; 3];
        while !stopping() {
            self.open_if_due();
            if last_cleanup.elapsed() > Duration::from_secs(1) {
                bus.cleanup_dead_nodes();
                last_cleanup = Instant::now();
            }
            if last_stats.elapsed() >= stats_every {
                self.report("counters", stats_file)?;
                last_stats = Instant::now();
            }
            let n = if self.points.is_some() { 3 } else { 2 };
            {
                let mut sources: [&dyn Wakeable; 3] =
                    [&self.detections, &self.tracks, &self.tracks];
                if let Some(p) = &self.points {
                    sources[2] = p;
                }
                self.waiter.wait_into(&sources[..n], WAIT, &mut woke[..n])?;
            }
            self.drain()?;
        }
        self.report("stopped", stats_file)?;
        Ok(self.counts())
    }

    fn report(&self, what: &'static str, stats_file: Option<&Path>) -> Result<()> {
        let c = self.counts();
        let (d, t) = (c.detections, c.tracks);
        tracing::info!(
            received = d.received,
            published = d.published,
            undelivered = d.undelivered(),
            unmatched = d.unmatched,
            no_session = d.no_session,
            failed = d.failed,
            dropped_in = d.dropped_in,
            tracks_published = t.published,
            tracks_undelivered = t.undelivered(),
            points_published = c.points.published,
            session_opens = c.session_opens,
            session_failures = c.session_failures,
            "{what}"
        );
        if let Some(path) = stats_file {
            write_stats(path, &c)?;
        }
        Ok(())
    }
}

/// Writes `c` as JSON to `path` (through a temporary file and a rename, so that a reader never
/// sees half a file).
pub fn write_stats(path: &Path, c: &BridgeCounts) -> Result<()> {
    use anyhow::Context;
    let tmp = path.with_extension("tmp");
    let text = serde_json::to_vec(c)?;
    std::fs::write(&tmp, text).with_context(|| format!("writing {}", tmp.display()))?;
    std::fs::rename(&tmp, path)
        .with_context(|| format!("renaming {} to {}", tmp.display(), path.display()))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A unique loopback port per test process (never 7447).
    fn port(offset: u16) -> u16 {
        17_000 + (std::process::id() % 20_000) as u16 + offset
    }

    #[test]
    fn publishing_counts_matched_unmatched_and_missing_sessions() {
        let endpoint = format!("tcp/127.0.0.1:{}", port(0));
        let keys = Keys::new("velofcn_unit_publish/").unwrap();
        let spec = SessionSpec {
            listen: vec![endpoint.clone()],
            ..SessionSpec::from(&velofcn_config::BridgeConfig::default())
        };
        let z = Zenoh::open(&spec, &keys, false).unwrap();
        let mut c = KeyCounts::default();
        publish(None, b"{}", &mut c);
        assert_eq!(c.no_session, 1);
        publish(Some(&z.detections), b"{}", &mut c);
        assert_eq!((c.unmatched, c.published), (1, 0));
        let consumer = SessionSpec::client_of(&endpoint).open().unwrap();
        let sub = consumer
            .declare_subscriber(keys.detections.clone())
            .wait()
            .unwrap();
        // The subscriber's declaration reaches the bridge's session shortly after.
        let end = Instant::now() + Duration::from_secs(5);
        while !z.detections.matching_status().wait().unwrap().matching() {
            assert!(Instant::now() < end, "the subscriber never matched");
            std::thread::sleep(Duration::from_millis(10));
        }
        publish(Some(&z.detections), b"{\"x\":1}", &mut c);
        assert_eq!(c.published, 1);
        let got = sub.recv_timeout(Duration::from_secs(5)).unwrap().unwrap();
        assert_eq!(got.payload().to_bytes().as_ref(), b"{\"x\":1}");
        assert_eq!(c.undelivered(), 2);
    }
}
