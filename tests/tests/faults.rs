//! Fault tests on the real processes: kill -9 and restart, a stalled consumer, a foreign
//! publisher with inconsistent dimensions, Ctrl-C on each service and on the launcher.
//! Each test runs under its own service prefix; every process is killed on drop.

use std::time::Duration;

use velofcn_ipc::{
    Bus, MapPublisher, MapSubscriber, ObjectSubscriber, TopicQos, services_with_prefix,
};
use velofcn_msgs::{FrameHeader, POINT_MAP_PLANES, Stage, Tracks, point_map_len, topics};
use velofcn_tests::*;

const SLOW: &[&str] = &["--rate", "3"]; // slow enough that a debug build keeps up on 2 cores

fn seqs(h: &[FrameHeader]) -> Vec<u64> {
    h.iter().map(|h| h.seq).collect()
}

#[test]
fn kill_9_infer_then_restart_resumes_and_counts_the_lost_frames() {
    let _serial = serial();
    let p = unique_prefix("kill9");
    let mut tap = Tap::new(&p).unwrap();
    let (_detect, mut infer, mut ingest) = start_pipeline(&p, SLOW).unwrap();
    let ingest_pid = ingest.pid();
    let before = tap
        .collect(Duration::from_secs(60), |h| h.len() >= 4)
        .unwrap();
    infer.signal(SIGKILL);
    assert!(
        infer.wait_timeout(Duration::from_secs(5)).is_some(),
        "infer survived kill -9"
    );
    std::thread::sleep(Duration::from_millis(1500)); // infer is down: ingest goes on alone
    let base = [
        "--config",
        "config/pipeline.toml",
        "--prefix",
        p.as_str(),
        "--generation",
        "1",
    ];
    let _infer2 = Proc::start("infer", &base).unwrap();
    let after = tap
        .collect(Duration::from_secs(60), |h| {
            h.iter()
                .filter(|h| h.stats[Stage::Infer.index()].generation == 1)
                .count()
                >= 4
        })
        .unwrap();
    assert!(ingest.alive(), "ingest must be unaffected");
    let all: Vec<FrameHeader> = before.iter().chain(after.iter()).copied().collect();
    // ingest is the same process throughout and never failed to publish.
    assert!(
        all.iter()
            .all(|h| h.stats[Stage::Ingest.index()].pid == ingest_pid)
    );
    // The frames around the downtime: the last of the old infer and the first of the new one
    // are apart by the frames published while infer was down, all of them lost and counted.
    let last_old = all
        .iter()
        .rfind(|h| h.stats[Stage::Infer.index()].generation == 0)
        .unwrap();
    let first_new = all
        .iter()
        .find(|h| h.stats[Stage::Infer.index()].generation == 1)
        .unwrap();
    let lost = first_new.seq - last_old.seq - 1;
    assert_eq!(
        unaccounted(last_old, first_new),
        0,
        "frames lost over the downtime must all be counted"
    );
    assert_eq!(
        unaccounted(&all[0], all.last().unwrap()),
        0,
        "unaccounted frames in {:?}",
        seqs(&all)
    );
    // Other losses (infer skipping a stale frame under load) are counted too, and rare.
    let s = seqs(&all);
    let other: u64 = s
        .windows(2)
        .filter(|w| w[0] != last_old.seq)
        .map(|w| w[1] - w[0] - 1)
        .sum();
    assert!(
        other <= lost,
        "more frames lost outside the downtime ({other}) than in it ({lost}): {s:?}"
    );
    assert!(lost >= 3, "infer was down 1.5 s at 3 Hz, lost {lost}");
}

#[test]
fn a_consumer_that_stops_reading_does_not_stall_the_pipeline() {
    let _serial = serial();
    let p = unique_prefix("stall");
    let bus = Bus::new("velofcn_test_stalled", &p).unwrap();
    let pm_qos = TopicQos {
        buffer_size: 4,
        max_borrowed: 4,
        ..TopicQos::default()
    };
    // Subscribed to two topics, never reads.
    let _stalled_tracks =
        ObjectSubscriber::<Tracks>::new(&bus, topics::TRACKS, &TopicQos::default()).unwrap();
    let _stalled_points =
        MapSubscriber::new(&bus, topics::POINT_MAP, POINT_MAP_PLANES, &pm_qos).unwrap();
    let mut tap = Tap::new(&p).unwrap();
    let _pipeline = start_pipeline(&p, SLOW).unwrap();
    let got = tap
        .collect(Duration::from_secs(90), |h| h.len() >= 12)
        .unwrap();
    // The pipeline kept going, and every frame is published or counted.
    assert_eq!(
        unaccounted(&got[0], got.last().unwrap()),
        0,
        "{:?}",
        seqs(&got)
    );
    let i = Stage::Ingest.index();
    let (a, b) = (got[0].stats[i], got.last().unwrap().stats[i]);
    assert_eq!(
        b.published - a.published,
        got.last().unwrap().seq - got[0].seq,
        "ingest never blocked nor failed"
    );
}

#[test]
fn an_inconsistent_foreign_sample_is_rejected_and_counted() {
    let _serial = serial();
    let p = unique_prefix("foreign");
    let mut tap = Tap::new(&p).unwrap();
    let (_detect, mut infer, _ingest) = start_pipeline(&p, SLOW).unwrap();
    tap.collect(Duration::from_secs(60), |h| !h.is_empty())
        .unwrap();
    let bus = Bus::new("velofcn_test_foreign", &p).unwrap();
    let qos = TopicQos {
        buffer_size: 4,
        max_borrowed: 4,
        ..TopicQos::default()
    };
    let mut foreign =
        MapPublisher::new(&bus, topics::POINT_MAP, point_map_len(64, 512), &qos).unwrap();
    let mut loan = foreign.loan().unwrap();
    *loan.header_mut() = FrameHeader::new(1_000_000, 1, 32, 512, POINT_MAP_PLANES as u32); // half the rows it carries
    foreign.send(loan).unwrap();
    let got = tap
        .collect(Duration::from_secs(60), |h| {
            h.last()
                .is_some_and(|h| h.stats[Stage::Infer.index()].rejected >= 1)
        })
        .unwrap();
    let last = got.last().unwrap();
    assert_eq!(last.stats[Stage::Infer.index()].rejected, 1);
    assert!(
        last.stats[Stage::Detect.index()].rejected >= 1,
        "detect's point_map subscriber counts it too"
    );
    assert!(infer.alive());
}

#[test]
fn each_service_stops_cleanly_on_ctrl_c() {
    let _serial = serial();
    let p = unique_prefix("sigint");
    let base = ["--config", "config/pipeline.toml", "--prefix", p.as_str()];
    for name in ["detect", "infer", "ingest"] {
        let mut proc = Proc::start(name, &base).unwrap();
        std::thread::sleep(Duration::from_millis(700));
        assert!(proc.alive(), "{name} died early");
        proc.signal(SIGINT);
        let status = proc.wait_timeout(Duration::from_secs(10));
        assert!(
            status.is_some_and(|s| s.success()),
            "{name}: {status:?} after SIGINT"
        );
    }
    assert!(services_with_prefix(&p).unwrap().is_empty());
}

#[test]
fn ctrl_c_on_the_launcher_stops_everything_and_leaves_no_shared_memory() {
    let _serial = serial();
    let p = unique_prefix("launch");
    let mut launcher = Proc::start(
        "cli",
        &[
            "launch",
            "config/pipeline.toml",
            "--prefix",
            &p,
            "--rate",
            "4",
        ],
    )
    .unwrap();
    {
        let mut tap = Tap::new(&p).unwrap();
        tap.collect(Duration::from_secs(60), |h| h.len() >= 2)
            .unwrap();
    }
    launcher.signal(SIGINT);
    let status = launcher.wait_timeout(Duration::from_secs(20));
    assert!(status.is_some_and(|s| s.success()), "launcher: {status:?}");
    let children: Vec<String> = std::fs::read_dir("/proc")
        .unwrap()
        .flatten()
        .filter_map(|e| std::fs::read(e.path().join("cmdline")).ok())
        .map(|c| String::from_utf8_lossy(&c).replace('\0', " "))
        .filter(|c| c.contains(&p))
        .collect();
    assert!(children.is_empty(), "left running: {children:?}");
    let left = services_with_prefix(&p).unwrap();
    assert!(left.is_empty(), "services left: {left:?}");
}

#[test]
fn the_python_consumer_runs_beside_the_pipeline() {
    let _serial = serial();
    // The venv with the pinned PyPI packages; skipped only outside CI.
    let Some(python) = velofcn_tests::python::consumer_python().unwrap() else {
        return;
    };
    let p = unique_prefix("python");
    let mut tap = Tap::new(&p).unwrap();
    let _pipeline = start_pipeline(&p, SLOW).unwrap();
    let before = tap
        .collect(Duration::from_secs(60), |h| h.len() >= 2)
        .unwrap();
    let script = root().join("crates/velofcn-msgs/examples/python/detections_consumer.py");
    let out = std::process::Command::new(&python)
        .arg(&script)
        .args(["--prefix", &p, "--frames", "3", "--timeout", "60"])
        .output()
        .unwrap();
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "python consumer failed: {text} {}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert_eq!(
        text.lines().filter(|l| l.starts_with("frame ")).count(),
        3,
        "{text}"
    );
    // The pipeline went on undisturbed while the consumer came and went: no stage lost a
    // frame and none restarted (the tap's own queue may overflow meanwhile; it is not the
    // pipeline).
    let after = tap
        .collect(Duration::from_secs(60), |h| h.len() >= 2)
        .unwrap();
    let (first, last) = (before[0], *after.last().unwrap());
    assert!(last.seq > first.seq);
    for st in Stage::ALL {
        assert_eq!(
            last.stats[st.index()].pid,
            first.stats[st.index()].pid,
            "{st:?} restarted"
        );
    }
    assert_eq!(unaccounted(&first, &last), 0);
}
