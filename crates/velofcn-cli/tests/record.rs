//! `velofcn record` and `velofcn view` beside the real pipeline (`velofcn demo --prefix P`, its three stage
//! processes on simulated scans): the recording read back with the `mcap` crate against what detect
//! published, a WebSocket client that receives a scene from the live view, and bad output paths.

use std::collections::HashMap;
use std::io::{BufRead, BufReader};
use std::path::PathBuf;
use std::process::{Child, Command, Stdio};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
use std::time::{Duration, Instant};

use velofcn_foxglove::foxglove::Decode;
use velofcn_foxglove::foxglove::messages::SceneUpdate;
use velofcn_foxglove::{DETECTION_COLOR, SENSOR_FRAME, TOPICS, read_recording};
use velofcn_ipc::{Bus, ObjectSubscriber, TopicQos, Waiter};
use velofcn_msgs::{Detection, Detections, topics};
use velofcn_trace::process::{SIGINT, signal};

#[path = "support/stages.rs"]
mod stages;
use stages::{bin_dir, repo};

fn temp_dir(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("velofcn-record-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

/// A `velofcn` process that gets Ctrl-C (then SIGKILL after 10 s) when dropped, so that `demo` stops its
/// stages.
struct Velofcn(Child);

impl Velofcn {
    fn start(args: &[&str], stdout: Stdio) -> Self {
        assert!(bin_dir().join("velofcn").exists());
        let child = Command::new(env!("CARGO_BIN_EXE_velofcn"))
            .current_dir(repo())
            .args(args)
            .env("RUST_LOG", "warn")
            .stdout(stdout)
            .stderr(Stdio::inherit())
            .spawn()
            .unwrap();
        Self(child)
    }

    fn wait(&mut self, timeout: Duration) -> Option<std::process::ExitStatus> {
        let end = Instant::now() + timeout;
        while Instant::now() < end {
            if let Ok(Some(s)) = self.0.try_wait() {
                return Some(s);
            }
            std::thread::sleep(Duration::from_millis(50));
        }
        None
    }
}

impl Drop for Velofcn {
    fn drop(&mut self) {
        signal(self.0.id(), SIGINT);
        if self.wait(Duration::from_secs(10)).is_none() {
            let _ = self.0.kill();
            let _ = self.0.wait();
        }
    }
}

/// Pipelines run one at a time (two debug-build pipelines would share the 2 cores of the development machine).
fn serial() -> std::sync::MutexGuard<'static, ()> {
    static LOCK: std::sync::Mutex<()> = std::sync::Mutex::new(());
    LOCK.lock().unwrap_or_else(|e| e.into_inner())
}

/// The pipeline on simulated scans at 2 Hz (slow enough for debug builds), under `prefix`.
fn demo(prefix: &str) -> Velofcn {
    let args = ["demo", "--prefix", prefix, "--frames", "200", "--rate", "2"];
    Velofcn::start(&args, Stdio::null())
}

/// Collects every detections frame of `prefix` by sequence number until `stop`.
fn collect_detections(
    prefix: String,
    stop: Arc<AtomicBool>,
    count: Arc<AtomicUsize>,
) -> std::thread::JoinHandle<HashMap<u64, Vec<Detection>>> {
    std::thread::spawn(move || {
        let bus = Bus::new("velofcn_record_test", &prefix).unwrap();
        let qos = TopicQos::default();
        let mut sub = ObjectSubscriber::<Detections>::new(&bus, topics::DETECTIONS, &qos).unwrap();
        let waiter = Waiter::new().unwrap();
        let mut seen = HashMap::new();
        while !stop.load(Ordering::SeqCst) {
            waiter.wait(&[&sub], Duration::from_millis(50)).unwrap();
            while let Some(s) = sub.receive().unwrap() {
                seen.insert(s.header().seq, s.payload().as_slice().to_vec());
                count.store(seen.len(), Ordering::SeqCst);
            }
        }
        seen
    })
}

#[test]
fn record_writes_frames_of_a_running_pipeline_that_read_back_as_published() {
    let _serial = serial();
    let dir = temp_dir("frames");
    let (out, png) = (dir.join("run.mcap"), dir.join("run.png"));
    let prefix = format!("velofcn_rec_{}/", std::process::id());
    let stop = Arc::new(AtomicBool::new(false));
    let count = Arc::new(AtomicUsize::new(0));
    let published = collect_detections(prefix.clone(), stop.clone(), count);
    let (o, p) = (out.to_str().unwrap(), png.to_str().unwrap());
    let args = [
        "record", "--prefix", &prefix, "--out", o, "--frames", "5", "--png", p,
    ];
    let mut rec = Velofcn::start(&args, Stdio::piped());
    let _pipeline = demo(&prefix);
    let status = rec.wait(Duration::from_secs(300)).expect("record ends");
    assert!(status.success(), "{status}");
    let mut said = String::new();
    for line in BufReader::new(rec.0.stdout.take().unwrap()).lines() {
        said.push_str(&line.unwrap());
        said.push('\n');
    }
    assert!(said.contains("recorded 5 frames"), "{said}");
    stop.store(true, Ordering::SeqCst);
    let published = published.join().unwrap();

    let r = read_recording(&std::fs::read(&out).unwrap()).unwrap();
    let mut topics: Vec<_> = r.channels.iter().map(|c| c.topic.as_str()).collect();
    topics.sort();
    let mut expected = TOPICS.to_vec();
    expected.sort();
    assert_eq!(topics, expected);
    for c in &r.channels {
        assert_eq!(c.messages, 5, "{c:?}");
        let schema = match c.topic.as_str() {
            "/velofcn/points" => "foxglove.PointCloud",
            "/velofcn/detections" | "/velofcn/tracks" => "foxglove.SceneUpdate",
            "/tf" => "foxglove.FrameTransforms",
            _ => "velofcn.Latency",
        };
        assert_eq!(c.schema_name, schema, "{c:?}");
    }
    assert_eq!(r.frames.len(), 5);

    // Stamps: every message of a frame carries the frame's time; frames follow the sensor stamps, all
    // shifted by one clock offset.
    let offset = |f: &velofcn_foxglove::RecordedFrame| {
        f.log_time_ns as i128 - f.latency.as_ref().unwrap().sensor_stamp_ns as i128
    };
    let mut boxes = 0;
    for w in r.frames.windows(2) {
        let (a, b) = (
            w[0].latency.as_ref().unwrap(),
            w[1].latency.as_ref().unwrap(),
        );
        assert!(b.seq > a.seq && w[1].log_time_ns > w[0].log_time_ns);
        assert_eq!(offset(&w[0]), offset(&w[1]));
    }
    for f in &r.frames {
        let l = f.latency.as_ref().unwrap();
        assert_eq!(f.cloud_stamp_ns, f.log_time_ns);
        assert_eq!(f.cloud_frame, SENSOR_FRAME);
        assert!(
            f.points.len() > 10_000,
            "a 64-laser scan: {}",
            f.points.len()
        );
        assert_eq!(l.points as usize, f.points.len());
        let e2e = l.end_to_end_ms.expect("detect stamped");
        assert!(
            e2e > 0.0 && l.infer_ms.unwrap() > 0.0 && e2e < 60_000.0,
            "{l:?}"
        );
        // The boxes are detect's, value for value.
        let live = published
            .get(&l.seq)
            .unwrap_or_else(|| panic!("seq {} not seen live", l.seq));
        assert_eq!(f.detections.len(), live.len(), "seq {}", l.seq);
        assert_eq!(l.detections as usize, live.len());
        for (b, d) in f.detections.iter().zip(live) {
            assert_eq!(b.center, [d.x as f64, d.y as f64, d.z as f64]);
            assert_eq!(b.size, [d.length as f64, d.width as f64, d.height as f64]);
            let turn = (b.yaw - d.yaw as f64).rem_euclid(std::f64::consts::TAU);
            assert!(
                turn.min(std::f64::consts::TAU - turn) < 1e-6,
                "{} {}",
                b.yaw,
                d.yaw
            );
            assert_eq!(
                (b.color, b.frame_id.as_str()),
                (DETECTION_COLOR, SENSOR_FRAME)
            );
            assert_eq!(b.timestamp_ns, f.log_time_ns);
            boxes += 1;
        }
        assert_eq!(l.tracks as usize, f.tracks.len());
    }
    assert!(boxes > 0, "no detection in 5 simulated frames");

    // The picture of the last frame, drawn from the file.
    let head = std::fs::read(&png).unwrap();
    assert_eq!(&head[..8], b"\x89PNG\r\n\x1a\n");
    assert!(said.contains("frame 4 of"), "{said}");
    // The bird's-eye view: 0-70 m ahead and 40 m either side at 10 px/m (IHDR width and height).
    let size = |h: &[u8]| {
        let be = |k: usize| u32::from_be_bytes(h[k..k + 4].try_into().unwrap());
        (be(16), be(20))
    };
    assert_eq!(size(&head), (800, 700));
    // --draw-only draws another frame of the same file without recording.
    let again = dir.join("frame0.png");
    let out = Command::new(env!("CARGO_BIN_EXE_velofcn"))
        .args([
            "record",
            "--out",
            o,
            "--png-frame",
            "0",
            "--draw-only",
            "--png",
        ])
        .arg(&again)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert_eq!(size(&std::fs::read(&again).unwrap()), (800, 700));
    let out = Command::new(env!("CARGO_BIN_EXE_velofcn"))
        .args([
            "record",
            "--out",
            o,
            "--png-frame",
            "5",
            "--draw-only",
            "--png",
        ])
        .arg(&again)
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        !out.status.success() && err.contains("frame 5 asked for, the file has 5"),
        "{err}"
    );
}

#[test]
fn ctrl_c_ends_the_recording_with_a_finished_file() {
    let _serial = serial();
    let dir = temp_dir("ctrlc");
    let out = dir.join("run.mcap");
    let prefix = format!("velofcn_recc_{}/", std::process::id());
    let (stop, count) = (
        Arc::new(AtomicBool::new(false)),
        Arc::new(AtomicUsize::new(0)),
    );
    let published = collect_detections(prefix.clone(), stop.clone(), count.clone());
    let args = [
        "record",
        "--prefix",
        &prefix,
        "--out",
        out.to_str().unwrap(),
    ];
    let mut rec = Velofcn::start(&args, Stdio::piped());
    let _pipeline = demo(&prefix);
    let end = Instant::now() + Duration::from_secs(240);
    while count.load(Ordering::SeqCst) < 3 {
        assert!(Instant::now() < end, "the pipeline published no 3 frames");
        std::thread::sleep(Duration::from_millis(50));
    }
    signal(rec.0.id(), SIGINT);
    let status = rec
        .wait(Duration::from_secs(30))
        .expect("record ends on Ctrl-C");
    assert!(status.success(), "{status}");
    stop.store(true, Ordering::SeqCst);
    published.join().unwrap();
    let mut said = String::new();
    BufReader::new(rec.0.stdout.take().unwrap())
        .read_line(&mut said)
        .unwrap();
    let n: usize = said
        .strip_prefix("recorded ")
        .and_then(|s| s.split(' ').next())
        .and_then(|s| s.parse().ok())
        .unwrap_or_else(|| panic!("{said}"));
    assert!(n >= 1, "{said}");
    // A finished file: its summary (written at close) counts every message of every channel.
    let data = std::fs::read(&out).unwrap();
    let summary = mcap::Summary::read(&data)
        .unwrap()
        .expect("a summary section");
    let stats = summary.stats.expect("statistics");
    assert_eq!(stats.channel_count as usize, TOPICS.len());
    assert_eq!(stats.message_count as usize, n * TOPICS.len());
    assert_eq!(read_recording(&data).unwrap().frames.len(), n);
}

/// Reads text frames until one has `"op": op`.
fn until_op(
    ws: &mut tungstenite::WebSocket<impl std::io::Read + std::io::Write>,
    op: &str,
) -> serde_json::Value {
    loop {
        if let tungstenite::Message::Text(t) = ws.read().unwrap() {
            let v: serde_json::Value = serde_json::from_str(&t).unwrap();
            if v["op"] == op {
                return v;
            }
        }
    }
}

#[test]
fn a_websocket_client_receives_scenes_from_view() {
    use tungstenite::client::IntoClientRequest;
    let _serial = serial();
    let prefix = format!("velofcn_view_{}/", std::process::id());
    let args = [
        "view",
        "--addr",
        "127.0.0.1:0",
        "--prefix",
        &prefix,
        "--interval",
        "0",
    ];
    let mut view = Velofcn::start(&args, Stdio::piped());
    let mut line = String::new();
    BufReader::new(view.0.stdout.as_mut().unwrap())
        .read_line(&mut line)
        .unwrap();
    let url = line
        .trim()
        .strip_prefix("serving ")
        .expect(&line)
        .to_string();
    assert!(url.starts_with("ws://127.0.0.1:"), "{url}");
    let _pipeline = demo(&prefix);

    let mut req = url.as_str().into_client_request().unwrap();
    req.headers_mut()
        .insert("Sec-WebSocket-Protocol", "foxglove.sdk.v1".parse().unwrap());
    let (mut ws, resp) = tungstenite::connect(req).unwrap();
    assert_eq!(resp.headers()["Sec-WebSocket-Protocol"], "foxglove.sdk.v1");
    if let tungstenite::stream::MaybeTlsStream::Plain(s) = ws.get_mut() {
        s.set_read_timeout(Some(Duration::from_secs(120))).unwrap();
    }
    assert_eq!(until_op(&mut ws, "serverInfo")["name"], "velofcn");
    let adv = until_op(&mut ws, "advertise");
    let channel = adv["channels"]
        .as_array()
        .unwrap()
        .iter()
        .find(|c| c["topic"] == "/velofcn/detections")
        .unwrap_or_else(|| panic!("{adv}"));
    assert_eq!(channel["schemaName"], "foxglove.SceneUpdate");
    let sub = serde_json::json!({"op": "subscribe", "subscriptions": [{"id": 7, "channelId": channel["id"]}]});
    ws.send(tungstenite::Message::text(sub.to_string()))
        .unwrap();

    let end = Instant::now() + Duration::from_secs(240);
    let mut scenes = 0;
    loop {
        assert!(
            Instant::now() < end,
            "no scene with a box after {scenes} scenes"
        );
        let tungstenite::Message::Binary(b) = ws.read().unwrap() else {
            continue;
        };
        // Opcode 1 (message data), subscription id, log time, then the protobuf SceneUpdate.
        assert_eq!(b[0], 1);
        assert_eq!(u32::from_le_bytes(b[1..5].try_into().unwrap()), 7);
        let scene = SceneUpdate::decode(&b[13..]).unwrap();
        assert_eq!(scene.deletions.len(), 1, "each scene replaces the last");
        scenes += 1;
        if let Some(e) = scene.entities.first() {
            assert_eq!(e.frame_id, SENSOR_FRAME);
            assert_eq!(e.cubes.len(), 1);
            assert!(e.texts[0].text.starts_with("det 0 "), "{}", e.texts[0].text);
            break;
        }
    }
    ws.close(None).unwrap();
    while ws.read().is_ok() {}
    signal(view.0.id(), SIGINT);
    let status = view
        .wait(Duration::from_secs(20))
        .expect("view stops on Ctrl-C");
    assert!(status.success(), "{status}");
}

#[test]
fn bad_output_paths_are_refused_before_waiting_for_a_pipeline() {
    let dir = temp_dir("paths");
    let exists = dir.join("exists.mcap");
    std::fs::write(&exists, b"keep").unwrap();
    let missing = dir.join("no-such-folder/out.mcap");
    let cases = [
        (missing.clone(), "does not exist"),
        (dir.clone(), "is a directory"),
        (exists.clone(), "already exists"),
        (exists.join("out.mcap"), "is not a folder"),
    ];
    for (path, why) in &cases {
        let t0 = Instant::now();
        // No pipeline runs under this prefix: a command that waited for one would not return.
        let out = Command::new(env!("CARGO_BIN_EXE_velofcn"))
            .current_dir(repo())
            .args(["record", "--prefix", "velofcn_no_pipeline/", "--out"])
            .arg(path)
            .output()
            .unwrap();
        assert!(!out.status.success());
        assert!(t0.elapsed() < Duration::from_secs(10));
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(
            err.contains(&path.display().to_string()) && err.contains(why),
            "{err}"
        );
    }
    assert_eq!(std::fs::read(&exists).unwrap(), b"keep");
    assert!(!missing.parent().unwrap().exists());
    // The picture's path is checked as early.
    let out = Command::new(env!("CARGO_BIN_EXE_velofcn"))
        .current_dir(repo())
        .args(["record", "--prefix", "velofcn_no_pipeline/", "--out"])
        .arg(dir.join("ok.mcap"))
        .arg("--png")
        .arg(&missing)
        .output()
        .unwrap();
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("does not exist"));
    assert!(!dir.join("ok.mcap").exists());
}

#[test]
fn help_explains_record_and_view() {
    for (cmd, says) in [
        (
            "record",
            ["--out", "--frames", "MCAP", "foxglove-layout.json"],
        ),
        (
            "view",
            ["--addr", "127.0.0.1", "WebSocket", "foxglove-layout.json"],
        ),
    ] {
        let out = Command::new(env!("CARGO_BIN_EXE_velofcn"))
            .args([cmd, "--help"])
            .output()
            .unwrap();
        assert!(out.status.success());
        let text = String::from_utf8_lossy(&out.stdout);
        for s in says {
            assert!(text.contains(s), "{cmd} --help lacks {s}: {text}");
        }
    }
}
