//! Fault tests on the real processes: kill -9 and restart, a stalled consumer, a foreign
//! publisher with inconsistent dimensions, Ctrl-C on each service and on the launcher.
//! Each test runs under its own service prefix; every process is killed on drop.

use std::time::Duration;

use velofcn_ipc::{
    Bus, MapPublisher, MapSubscriber, ObjectSubscriber, TopicQos, services_with_prefix,
};
use velofcn_msgs::{FrameHeader, POINT_MAP_PLANES, Stage, Tracks, point_map_len, topics};
use velofcn_tests::*;

const SLOW: &[&str] = &["--rate", "4"]; // slow enough that a debug build keeps up on 2 cores

fn seqs(h: &[FrameHeader]) -> Vec<u64> {
    h.iter().map(|h| h.seq).collect()
}

#[test]
fn kill_9_infer_then_restart_resumes_and_counts_the_lost_frames() {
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
    // The only gap in the sequence is where infer was down.
    let s = seqs(&all);
    let gaps: Vec<(u64, u64)> = s
        .windows(2)
        .filter(|w| w[1] != w[0] + 1)
        .map(|w| (w[0], w[1]))
        .collect();
    assert_eq!(gaps.len(), 1, "one stretch lost, got {gaps:?} in {s:?}");
    let (a, b) = gaps[0];
    let last_old = all
        .iter()
        .rfind(|h| h.stats[Stage::Infer.index()].generation == 0)
        .unwrap()
        .seq;
    let first_new = all
        .iter()
        .find(|h| h.stats[Stage::Infer.index()].generation == 1)
        .unwrap()
        .seq;
    assert_eq!(
        (a, b),
        (last_old, first_new),
        "the gap is exactly the downtime"
    );
    // Every lost frame is counted by detect (box_map sequence gap).
    let lost = b - a - 1;
    let d0 = all.iter().find(|h| h.seq == a).unwrap().stats[Stage::Detect.index()].dropped_in;
    let d1 = all.iter().find(|h| h.seq == b).unwrap().stats[Stage::Detect.index()].dropped_in;
    assert_eq!(
        d1 - d0,
        lost,
        "detect counted {} of {lost} lost frames",
        d1 - d0
    );
    assert!(lost >= 3, "infer was down 1.5 s at 4 Hz, lost {lost}");
}

#[test]
fn a_consumer_that_stops_reading_does_not_stall_the_pipeline() {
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
    let s = seqs(&got);
    assert!(
        s.windows(2).all(|w| w[1] == w[0] + 1),
        "frames lost while a consumer stalled: {s:?}"
    );
}

#[test]
fn an_inconsistent_foreign_sample_is_rejected_and_counted() {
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
