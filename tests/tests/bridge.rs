//! The Zenoh bridge, with the real processes, on loopback only: every frame detect publishes
//! reaches a Zenoh subscriber in another process unchanged; the Python consumer receives frames;
//! subscribers and peers that go away and come back leave the pipeline and the bridge running,
//! with the undelivered frames counted; a stalled or missing Zenoh side never holds up detect.
//!
//! Every session here sets multicast scouting off and uses its own loopback port (never 7447).

use std::io::{BufRead, BufReader};
use std::path::PathBuf;
use std::process::{Command, Stdio};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use serde_json::Value;
use velofcn_bridge::counts::BridgeCounts;
use velofcn_bridge::wire::{DetectionsMsg, TracksMsg, WIRE_SCHEMA, WireBox, WireTrack};
use velofcn_ipc::{Bus, ObjectSubscriber, TopicQos, Waiter};
use velofcn_msgs::{Detections, FrameHeader, Stage, Tracks, topics};
use velofcn_tests::{
    Proc, SIGINT, SIGKILL, bin_dir, root, serial, start_pipeline, unaccounted, unique_prefix,
};

const RATE: &str = "3"; // slow enough that a debug build keeps up on 2 cores

/// A loopback port nobody listens on now.
fn free_port() -> u16 {
    let l = std::net::TcpListener::bind("127.0.0.1:0").unwrap();
    l.local_addr().unwrap().port()
}

fn endpoint(port: u16) -> String {
    format!("tcp/127.0.0.1:{port}")
}

/// The shipped config with `[bridge]` edited: each `(from, to)` must be found.
fn bridge_config(name: &str, edits: &[(&str, String)]) -> PathBuf {
    let mut text = std::fs::read_to_string(root().join("config/pipeline.toml")).unwrap();
    let mut all = vec![(
        "stats_interval_ms = 10000",
        "stats_interval_ms = 200".to_string(),
    )];
    all.extend(edits.iter().map(|(a, b)| (*a, b.clone())));
    for (from, to) in all {
        assert!(text.contains(from), "the shipped config lost {from:?}");
        text = text.replacen(from, &to, 1);
    }
    let path =
        std::env::temp_dir().join(format!("velofcn_bridge_{name}_{}.toml", std::process::id()));
    std::fs::write(&path, text).unwrap();
    path
}

/// A running `velofcn-bridge` with its `--stats-file`.
struct Bridge {
    proc: Proc,
    stats: PathBuf,
}

impl Bridge {
    fn start(config: &std::path::Path, prefix: &str) -> Self {
        let stats = config.with_extension("stats.json");
        let _ = std::fs::remove_file(&stats);
        let cfg = config.display().to_string();
        let file = stats.display().to_string();
        let args = ["--config", &cfg, "--prefix", prefix, "--stats-file", &file];
        Self {
            proc: Proc::start("bridge", &args).unwrap(),
            stats,
        }
    }

    /// The counters last written (none before the first write).
    fn counts(&self) -> Option<BridgeCounts> {
        let text = std::fs::read(&self.stats).ok()?;
        serde_json::from_slice(&text).ok()
    }

    /// Waits until `ok` holds for the counters.
    fn wait_counts(&self, timeout: Duration, ok: impl Fn(&BridgeCounts) -> bool) -> BridgeCounts {
        let end = Instant::now() + timeout;
        loop {
            if let Some(c) = self.counts().filter(&ok) {
                return c;
            }
            assert!(
                Instant::now() < end,
                "bridge counters never got there: {:?}",
                self.counts()
            );
            std::thread::sleep(Duration::from_millis(100));
        }
    }
}

/// A `velofcn-bridge-tap --print` process and the lines it printed.
struct ZenohTap {
    proc: Proc,
    lines: Arc<Mutex<Vec<String>>>,
}

impl ZenohTap {
    fn start(args: &[&str]) -> Self {
        let exe = bin_dir().join("velofcn-bridge-tap");
        let mut child = Command::new(&exe)
            .args(["--print", "--tracks", "--timeout", "120"])
            .args(args)
            .stdout(Stdio::piped())
            .stderr(Stdio::null())
            .spawn()
            .unwrap_or_else(|e| panic!("{}: {e}", exe.display()));
        let out = child.stdout.take().unwrap();
        let lines = Arc::new(Mutex::new(Vec::new()));
        let kept = Arc::clone(&lines);
        std::thread::spawn(move || {
            for l in BufReader::new(out).lines().map_while(Result::ok) {
                kept.lock().unwrap().push(l);
            }
        });
        let tap = Self {
            proc: Proc {
                child,
                name: "bridge-tap".into(),
            },
            lines,
        };
        tap.wait(Duration::from_secs(30), |t| {
            t.lines
                .lock()
                .unwrap()
                .iter()
                .any(|l| l.contains("\"ready\""))
        });
        tap
    }

    fn messages(&self, key: &str) -> Vec<Value> {
        let lines = self.lines.lock().unwrap();
        lines
            .iter()
            .filter_map(|l| serde_json::from_str::<Value>(l).ok())
            .filter(|v| v["key"] == key)
            .map(|v| v["message"].clone())
            .collect()
    }

    fn detections(&self) -> Vec<DetectionsMsg> {
        let m = self.messages("detections").into_iter();
        m.map(|v| serde_json::from_value(v).unwrap()).collect()
    }

    fn wait(&self, timeout: Duration, ok: impl Fn(&Self) -> bool) {
        let end = Instant::now() + timeout;
        while !ok(self) {
            assert!(
                Instant::now() < end,
                "tap: timeout; printed {:?}",
                self.lines.lock().unwrap().len()
            );
            std::thread::sleep(Duration::from_millis(50));
        }
    }

    fn wait_frames(&self, n: usize) {
        self.wait(Duration::from_secs(60), |t| t.detections().len() >= n);
    }
}

/// An iceoryx2 subscriber of detections and tracks on `prefix`, in this process.
struct IoxTap {
    _bus: Bus,
    dets: ObjectSubscriber<Detections>,
    tracks: ObjectSubscriber<Tracks>,
    waiter: Waiter,
    got_dets: Vec<(FrameHeader, Vec<WireBox>)>,
    got_tracks: Vec<(FrameHeader, Vec<WireTrack>)>,
}

impl IoxTap {
    fn new(prefix: &str) -> Self {
        let bus = Bus::new("velofcn_test_bridge_tap", prefix).unwrap();
        let q = TopicQos::default();
        Self {
            dets: ObjectSubscriber::<Detections>::new(&bus, topics::DETECTIONS, &q).unwrap(),
            tracks: ObjectSubscriber::<Tracks>::new(&bus, topics::TRACKS, &q).unwrap(),
            _bus: bus,
            waiter: Waiter::new().unwrap(),
            got_dets: Vec::new(),
            got_tracks: Vec::new(),
        }
    }

    /// Collects until detections and tracks of frame `last_seq` came, or, once a frame came,
    /// until nothing more came for `quiet` (the pipeline dropped the last frames). Fails if no
    /// frame came within `timeout`.
    fn collect(&mut self, last_seq: u64, quiet: Duration, timeout: Duration) {
        let start = Instant::now();
        let mut heard = start;
        let reached = |seq: Option<u64>| seq.is_some_and(|s| s >= last_seq);
        loop {
            let (d, t) = (self.got_dets.last(), self.got_tracks.last());
            if reached(d.map(|x| x.0.seq)) && reached(t.map(|x| x.0.seq)) {
                return;
            }
            if d.is_some() && heard.elapsed() > quiet {
                return;
            }
            assert!(
                start.elapsed() < timeout,
                "iceoryx2 tap: no frame in {timeout:?}"
            );
            self.waiter
                .wait(&[&self.dets, &self.tracks], Duration::from_millis(100))
                .unwrap();
            while let Some(s) = self.dets.receive().unwrap() {
                let b = s.payload().as_slice().iter().map(WireBox::from).collect();
                self.got_dets.push((*s.header(), b));
                heard = Instant::now();
            }
            while let Some(s) = self.tracks.receive().unwrap() {
                let t = s.payload().as_slice().iter().map(WireTrack::from).collect();
                self.got_tracks.push((*s.header(), t));
                heard = Instant::now();
            }
        }
    }
}

#[test]
fn every_frame_detect_publishes_reaches_a_zenoh_subscriber_unchanged() {
    let _serial = serial();
    let p = unique_prefix("bridge_eq");
    let port = free_port();
    let cfg = bridge_config(
        "eq",
        &[(
            "listen = [\"tcp/127.0.0.1:7447\"]",
            format!("listen = [\"{}\"]", endpoint(port)),
        )],
    );
    let mut iox = IoxTap::new(&p);
    let bridge = Bridge::start(&cfg, &p);
    bridge.wait_counts(Duration::from_secs(30), |c| c.session_opens == 1);
    let tap = ZenohTap::start(&["--endpoint", &endpoint(port), "--prefix", &p]);
    // The subscriber's declaration reaches the bridge's session in well under this.
    std::thread::sleep(Duration::from_millis(500));
    const N: usize = 12;
    let _pipeline = start_pipeline(&p, &["--rate", RATE, "--frames", &N.to_string()]).unwrap();
    // A debug build on two busy cores can fall behind the rate; infer then skips a map and counts
    // it. The claim is about the frames detect published, which the iceoryx2 tap sees.
    let last = N as u64 - 1;
    iox.collect(last, Duration::from_secs(10), Duration::from_secs(90));
    let n = iox.got_dets.len();
    assert!(n >= N / 2, "detect published {n} of {N} frames");
    assert_eq!(
        iox.got_tracks.len(),
        n,
        "tracks with every detections frame"
    );
    let (first, newest) = (&iox.got_dets[0].0, &iox.got_dets[n - 1].0);
    assert_eq!(
        unaccounted(first, newest),
        0,
        "frames neither published nor counted"
    );
    tap.wait(Duration::from_secs(30), |t| {
        t.detections().len() >= n && t.messages("tracks").len() >= n
    });
    let dets = tap.detections();
    let tracks: Vec<TracksMsg> = tap
        .messages("tracks")
        .into_iter()
        .map(|v| serde_json::from_value(v).unwrap())
        .collect();
    assert_eq!((dets.len(), tracks.len()), (n, n), "every frame once");
    let mut boxes = 0;
    for (i, ((h, want), got)) in iox.got_dets.iter().zip(&dets).enumerate() {
        assert_eq!((got.schema, got.kind.as_str()), (WIRE_SCHEMA, "detections"));
        assert_eq!(got.frame.seq, h.seq, "frame {i}");
        assert_eq!(got.frame.sensor_stamp_ns, h.sensor_stamp_ns);
        for st in Stage::ALL {
            let w = h.stamp(st);
            let g = [
                got.frame.stamps.ingest,
                got.frame.stamps.infer,
                got.frame.stamps.detect,
            ][st.index()];
            assert_eq!(
                (g.start_ns, g.end_ns),
                (w.start_ns, w.end_ns),
                "{st:?} of frame {i}"
            );
        }
        assert_eq!(got.frame.detect_pid, h.stats[Stage::Detect.index()].pid);
        assert!(got.frame.bridge_ns >= h.stamp(Stage::Detect).end_ns);
        assert_eq!(&got.detections, want, "boxes of frame {i}");
        boxes += want.len();
    }
    for (i, ((h, want), got)) in iox.got_tracks.iter().zip(&tracks).enumerate() {
        assert_eq!(
            (got.frame.seq, got.frame.sensor_stamp_ns),
            (h.seq, h.sensor_stamp_ns)
        );
        assert_eq!(&got.tracks, want, "tracks (ids, boxes) of frame {i}");
    }
    // The simulated street has cars: the comparison covered real boxes and track ids.
    assert!(boxes > 0, "no detections in {n} frames");
    assert!(
        tracks.iter().any(|t| !t.tracks.is_empty()),
        "no tracks in {n} frames"
    );
    let c = bridge.wait_counts(Duration::from_secs(10), |c| {
        c.detections.received >= n as u64
    });
    assert_eq!(
        (c.detections.published, c.detections.undelivered()),
        (n as u64, 0),
        "{c:?}"
    );
    assert_eq!(c.detections.dropped_in, 0);
}

#[test]
fn the_python_consumer_receives_frames_over_zenoh() {
    let _serial = serial();
    let Some(python) = velofcn_tests::python::consumer_python().unwrap() else {
        return;
    };
    let p = unique_prefix("bridge_py");
    let port = free_port();
    let cfg = bridge_config(
        "py",
        &[(
            "listen = [\"tcp/127.0.0.1:7447\"]",
            format!("listen = [\"{}\"]", endpoint(port)),
        )],
    );
    let _bridge = Bridge::start(&cfg, &p);
    let _pipeline = start_pipeline(&p, &["--rate", RATE]).unwrap();
    let script = root().join("crates/velofcn-msgs/examples/python/zenoh_consumer.py");
    let out = Command::new(&python)
        .arg(&script)
        .args([
            "--endpoint",
            &endpoint(port),
            "--prefix",
            &p,
            "--frames",
            "3",
            "--timeout",
            "90",
        ])
        .output()
        .unwrap();
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "zenoh consumer failed: {text} {}",
        String::from_utf8_lossy(&out.stderr)
    );
    let frames: Vec<&str> = text.lines().filter(|l| l.starts_with("frame ")).collect();
    assert_eq!(frames.len(), 3, "{text}");
    for f in frames {
        // "frame N: K detections, latency L ms from the sensor (H ms from detect's publish)"
        let ms: f64 = f
            .split("latency ")
            .nth(1)
            .and_then(|r| r.split(' ').next())
            .unwrap()
            .parse()
            .unwrap();
        assert!(ms > 0.0 && ms < 10_000.0, "{f}");
    }
}

#[test]
fn subscribers_and_peers_that_go_away_leave_everything_running_and_are_counted() {
    let _serial = serial();
    let p = unique_prefix("bridge_churn");
    let (port, peer_port) = (free_port(), free_port());
    // The bridge listens for clients and also connects to a peer that is not up yet.
    let cfg = bridge_config(
        "churn",
        &[
            (
                "listen = [\"tcp/127.0.0.1:7447\"]",
                format!("listen = [\"{}\"]", endpoint(port)),
            ),
            (
                "connect = []",
                format!("connect = [\"{}\"]", endpoint(peer_port)),
            ),
        ],
    );
    let mut bridge = Bridge::start(&cfg, &p);
    let mut iox = velofcn_tests::Tap::new(&p).unwrap();
    let (mut detect, mut infer, mut ingest) = start_pipeline(&p, &["--rate", RATE]).unwrap();
    let first = iox
        .collect(Duration::from_secs(60), |h| !h.is_empty())
        .unwrap()[0];

    let peer_args = ["--listen", &endpoint(peer_port), "--prefix", &p];
    let peer = ZenohTap::start(&peer_args);
    peer.wait_frames(2); // the bridge connected to it
    let client = ZenohTap::start(&["--endpoint", &endpoint(port), "--prefix", &p]);
    client.wait_frames(2);
    // Both go: one subscriber disappears, the peer dies with it.
    client.proc.signal(SIGKILL);
    peer.proc.signal(SIGKILL);
    drop((client, peer));
    let before = bridge.counts().unwrap().detections.unmatched;
    let gone = bridge.wait_counts(Duration::from_secs(30), |c| {
        c.detections.unmatched >= before + 3
    });
    assert!(bridge.proc.alive(), "the bridge died with its subscribers");
    // The peer restarts on its port: the bridge reconnects to it and delivers again.
    let peer = ZenohTap::start(&peer_args);
    peer.wait_frames(2);
    let back = bridge.counts().unwrap();
    assert!(
        back.detections.published > gone.detections.published,
        "{back:?}"
    );

    let last = *iox
        .collect(Duration::from_secs(30), |h| h.len() >= 2)
        .unwrap()
        .last()
        .unwrap();
    for (proc, st) in [
        (&mut ingest, Stage::Ingest),
        (&mut infer, Stage::Infer),
        (&mut detect, Stage::Detect),
    ] {
        assert!(proc.alive(), "{st:?} died");
        assert_eq!(
            last.stats[st.index()].pid,
            first.stats[st.index()].pid,
            "{st:?} restarted"
        );
    }
    assert_eq!(unaccounted(&first, &last), 0);
    // A clean stop, and every frame the bridge read is published or counted as undelivered.
    bridge.proc.signal(SIGINT);
    let status = bridge
        .proc
        .wait_timeout(Duration::from_secs(10))
        .expect("bridge did not stop");
    assert!(status.success(), "{status}");
    let c = bridge.counts().unwrap();
    let d = c.detections;
    assert_eq!(d.received, d.published + d.undelivered(), "{c:?}");
    assert!(d.unmatched >= 3 && d.failed == 0, "{c:?}");
    assert_eq!(
        c.session_opens, 1,
        "one session, its links reconnected by Zenoh: {c:?}"
    );
}

#[test]
fn a_stalled_or_missing_zenoh_side_never_holds_up_detect() {
    let _serial = serial();
    let p = unique_prefix("bridge_stall");
    let (port, dead) = (free_port(), free_port());
    // Bridge 1 also sends every point of every frame (hundreds of kB a frame), to a subscriber
    // that never reads; bridge 2 is a client of a router that does not exist.
    let stalled = bridge_config(
        "stalled",
        &[
            (
                "listen = [\"tcp/127.0.0.1:7447\"]",
                format!("listen = [\"{}\"]", endpoint(port)),
            ),
            ("points = false", "points = true".into()),
            ("points_stride = 4", "points_stride = 1".into()),
        ],
    );
    let routerless = bridge_config(
        "routerless",
        &[
            ("mode = \"peer\"", "mode = \"client\"".into()),
            ("listen = [\"tcp/127.0.0.1:7447\"]", "listen = []".into()),
            (
                "connect = []",
                format!("connect = [\"{}\"]", endpoint(dead)),
            ),
        ],
    );
    let mut b1 = Bridge::start(&stalled, &p);
    let mut b2 = Bridge::start(&routerless, &p);
    b1.wait_counts(Duration::from_secs(30), |c| c.session_opens == 1);
    let tap = ZenohTap::start(&["--endpoint", &endpoint(port), "--prefix", &p, "--points"]);
    tap.proc.signal(19); // SIGSTOP: subscribed, never reads again
    let mut iox = velofcn_tests::Tap::new(&p).unwrap();
    const N: u64 = 24;
    let _pipeline = start_pipeline(&p, &["--rate", RATE, "--frames", &N.to_string()]).unwrap();
    // The tap in this process may lose frames in its own queue when the CPUs are busy; detect's
    // own counters in the last frame's header say what detect did.
    let got = iox
        .collect(Duration::from_secs(90), |h| {
            h.last().is_some_and(|h| h.seq == N - 1)
        })
        .unwrap();
    let (first, last) = (got[0], got[got.len() - 1]);
    // detect published every frame it received, lost none, at ingest's pace. A slow host can make
    // infer skip a map or miss ingest's first one: that is upstream of detect and counted there.
    let (d, i) = (
        last.stats[Stage::Detect.index()],
        last.stats[Stage::Infer.index()],
    );
    assert_eq!(d.published, d.received, "detect: {d:?}");
    assert!(
        d.published >= N - 2,
        "detect published {} of {N}; infer: {i:?}",
        d.published
    );
    assert_eq!((d.dropped_in, d.dropped_out), (0, 0));
    assert_eq!(unaccounted(&first, &last), 0);
    let span_s =
        (last.stamp(Stage::Detect).end_ns - first.stamp(Stage::Detect).end_ns) as f64 * 1e-9;
    let rate = (last.seq - first.seq) as f64 / span_s;
    assert!(
        (rate - 3.0).abs() < 0.3,
        "detect ran at {rate:.2} Hz, ingest at 3"
    );
    // Both bridges kept up with iceoryx2 and ran on; the router-less one counted every frame.
    let n = d.published;
    let c1 = b1.wait_counts(Duration::from_secs(10), |c| c.detections.received >= n);
    assert!(c1.points.received >= N - 1, "{c1:?}");
    let c2 = b2.wait_counts(Duration::from_secs(10), |c| c.detections.received >= n);
    assert_eq!(c2.detections.no_session, c2.detections.received, "{c2:?}");
    assert!(c2.session_failures >= 1, "{c2:?}");
    assert!(b1.proc.alive() && b2.proc.alive());
    tap.proc.signal(SIGKILL);
}
