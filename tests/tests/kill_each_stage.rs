//! kill -9 of each stage under `velofcn launch`, with a consumer of the last topic and
//! `velofcn profile` attached: the launcher restarts the stage, frames flow again, the other
//! stages keep running (same pids), every frame lost over the restart is counted with its
//! reason, the stale shared memory of the killed process does not block its successor (and is
//! gone when the launcher stops), and a restart of ingest is counted as a resync.
//! Each test runs under its own service prefix; every process is killed on drop.

use std::path::PathBuf;
use std::time::{Duration, Instant};

use velofcn_ipc::{Bus, ObjectSubscriber, TopicQos, Waiter, services_with_prefix};
use velofcn_msgs::{FrameHeader, Stage, Tracks, topics};
use velofcn_tests::*;
use velofcn_trace::LatencyRecorder;
use velofcn_trace::process::signal;

/// One frame of the tracks topic as the consumer saw it.
#[derive(Clone, Copy)]
struct Seen {
    header: FrameHeader,
    /// The smallest and the largest track id of the frame (none: no track).
    ids: Option<(u64, u64)>,
}

/// A consumer of `velofcn/tracks` that reads the payloads in place and keeps the accounting
/// of `velofcn profile` (its [`LatencyRecorder`]).
struct Consumer {
    _bus: Bus,
    sub: ObjectSubscriber<Tracks>,
    waiter: Waiter,
    seen: Vec<Seen>,
    profile: LatencyRecorder,
}

impl Consumer {
    fn new(prefix: &str) -> Self {
        let bus = Bus::new("velofcn_test_consumer", prefix).unwrap();
        let sub =
            ObjectSubscriber::<Tracks>::new(&bus, topics::TRACKS, &TopicQos::default()).unwrap();
        Self {
            _bus: bus,
            sub,
            waiter: Waiter::new().unwrap(),
            seen: Vec::new(),
            profile: LatencyRecorder::new(),
        }
    }

    /// Receives until `until(all frames so far)` or the timeout (a panic naming `what`).
    fn until(&mut self, what: &str, timeout: Duration, until: impl Fn(&[Seen]) -> bool) {
        let end = Instant::now() + timeout;
        let mut woke = [false];
        while Instant::now() < end {
            self.waiter
                .wait_into(&[&self.sub], Duration::from_millis(100), &mut woke)
                .unwrap();
            while let Some(s) = self.sub.receive().unwrap() {
                let ids = s.payload().as_slice().iter().map(|t| t.id);
                let ids = ids.clone().min().zip(ids.max());
                self.profile
                    .record(s.header(), velofcn_trace::monotonic_ns());
                self.seen.push(Seen {
                    header: *s.header(),
                    ids,
                });
            }
            if until(&self.seen) {
                return;
            }
        }
        panic!(
            "{what}: timeout after {} frames: seqs {:?}",
            self.seen.len(),
            self.seen.iter().map(|s| s.header.seq).collect::<Vec<_>>()
        );
    }
}

/// `velofcn launch` (3 Hz, the shipped config but for a 1 s restart delay) and `velofcn profile` beside it, under `prefix`.
struct Pipeline {
    launcher: Proc,
    profile: Proc,
    json: PathBuf,
    prefix: String,
}

impl Pipeline {
    fn start(prefix: &str) -> Self {
        let json = std::env::temp_dir().join(format!(
            "velofcn-kill-{}.json",
            prefix.trim_end_matches('/')
        ));
        let _ = std::fs::remove_file(&json);
        let profile = Proc::start(
            "cli",
            &[
                "profile",
                "--prefix",
                prefix,
                "--interval",
                "0",
                "--json",
                json.to_str().unwrap(),
            ],
        )
        .unwrap();
        // The shipped config, with a restart that waits a second: frames are lost over it.
        let config = json.with_extension("toml");
        let text = std::fs::read_to_string(root().join("config/pipeline.toml")).unwrap();
        let text = text.replace("\nrestart_delay_ms = 200 ", "\nrestart_delay_ms = 1000 ");
        assert!(text.contains("restart_delay_ms = 1000"));
        std::fs::write(&config, text).unwrap();
        let launcher = Proc::start(
            "cli",
            &[
                "launch",
                config.to_str().unwrap(),
                "--prefix",
                prefix,
                "--rate",
                "3",
            ],
        )
        .unwrap();
        Self {
            launcher,
            profile,
            json,
            prefix: prefix.into(),
        }
    }

    /// Stops the launcher and the profile with Ctrl-C; returns the profile's JSON report. No
    /// process and no shared memory of the pipeline is left.
    fn stop(mut self) -> String {
        self.launcher.signal(SIGINT);
        let status = self.launcher.wait_timeout(Duration::from_secs(20));
        assert!(status.is_some_and(|s| s.success()), "launcher: {status:?}");
        self.profile.signal(SIGINT);
        let status = self.profile.wait_timeout(Duration::from_secs(10));
        assert!(status.is_some_and(|s| s.success()), "profile: {status:?}");
        let left = services_with_prefix(&self.prefix).unwrap();
        // the consumer of the test still holds the tracks topic
        assert!(
            left.iter().all(|s| s.contains(topics::TRACKS)),
            "services left: {left:?}"
        );
        std::fs::read_to_string(&self.json).unwrap()
    }
}

/// A number of the profile's JSON report (`"key": 12`).
fn json_number(json: &str, key: &str) -> u64 {
    let at = json.find(&format!("\"{key}\": ")).unwrap() + key.len() + 4;
    json[at..]
        .split(|c: char| !c.is_ascii_digit())
        .next()
        .unwrap()
        .parse()
        .unwrap()
}

fn stats(s: &Seen, st: Stage) -> velofcn_msgs::StageStats {
    s.header.stats[st.index()]
}

/// Starts the pipeline, waits for 4 frames, kill -9 `victim`, waits for 4 frames of its
/// successor (generation 1), and one with a track if `tracks`. Checks that the other stages kept their pids and that the
/// successor is a new process; returns the frames, the index of the first of the successor and
/// the profile's report.
fn kill_and_resume(victim: Stage, name: &str, tracks: bool) -> (Vec<Seen>, usize, String) {
    let prefix = unique_prefix(name);
    let mut c = Consumer::new(&prefix);
    let t0 = Instant::now();
    let pipeline = Pipeline::start(&prefix);
    c.until("first frames", Duration::from_secs(60), |s| s.len() >= 4);
    let before = *c.seen.last().unwrap();
    let pid = stats(&before, victim).pid;
    assert!(signal(pid, SIGKILL), "kill -9 {victim:?} ({pid})");
    let killed = Instant::now();
    c.until(
        "frames of the restarted stage",
        Duration::from_secs(60),
        |s| {
            let new = s.iter().filter(|s| stats(s, victim).generation == 1);
            new.clone().count() >= 4 && (!tracks || new.clone().any(|s| s.ids.is_some()))
        },
    );
    let resumed = killed.elapsed();
    let frames = c.seen.clone();
    let first_new = frames
        .iter()
        .position(|s| stats(s, victim).generation == 1)
        .unwrap();
    // The successor is another process, the others never restarted.
    assert_ne!(stats(&frames[first_new], victim).pid, pid);
    assert!(!std::path::Path::new(&format!("/proc/{pid}")).exists());
    for st in Stage::ALL.into_iter().filter(|&st| st != victim) {
        let pids: Vec<u32> = frames.iter().map(|s| stats(s, st).pid).collect();
        assert!(
            pids.iter().all(|&p| p == pids[0]),
            "{st:?} changed pid: {pids:?}"
        );
        assert!(frames.iter().all(|s| stats(s, st).generation == 0));
    }
    // The consumer's (profile's) accounting of what it saw.
    let report = c.profile.report();
    assert_eq!(report.frames_seen, frames.len() as u64);
    let json = pipeline.stop();
    eprintln!(
        "{victim:?}: killed after {:?}, frames of its successor {:?} later; seqs {:?}",
        killed - t0,
        resumed,
        frames.iter().map(|s| s.header.seq).collect::<Vec<_>>()
    );
    // profile saw frames on both sides of the restart, counted as the consumer counted them
    assert!(json_number(&json, "frames_seen") >= 4, "{json}");
    (frames, first_new, json)
}

/// Every frame between two frames of the same ingest and detect processes is published by
/// detect or counted as dropped by it.
fn assert_accounted(frames: &[Seen]) {
    for w in frames.windows(2) {
        let (a, b) = (&w[0], &w[1]);
        let same = [Stage::Ingest, Stage::Detect]
            .iter()
            .all(|&st| stats(a, st).pid == stats(b, st).pid);
        if same {
            assert_eq!(
                unaccounted(&a.header, &b.header),
                0,
                "frames {} -> {}",
                a.header.seq,
                b.header.seq
            );
        }
    }
}

#[test]
fn kill_9_ingest_under_launch_resumes_and_the_resync_is_counted() {
    let _serial = serial();
    let (frames, first_new, json) = kill_and_resume(Stage::Ingest, "kill_ingest", false);
    assert_accounted(&frames);
    let (last_old, new) = (&frames[first_new - 1], &frames[first_new]);
    // The new ingest numbers its frames from 0 again: the consumer (and profile) count one resync.
    assert!(new.header.seq < last_old.header.seq);
    let mut rec = LatencyRecorder::new();
    for s in &frames {
        rec.record(&s.header, 0);
    }
    assert_eq!(rec.report().resyncs, 1);
    assert_eq!(json_number(&json, "resyncs"), 1, "{json}");
    // Detect (alive throughout) published every frame it handled between the two to the
    // consumer, and the new ingest's frames before the first one seen are counted: skipped as
    // stale by infer, or unjoined with their point maps by detect.
    let d = |s: &Seen| stats(s, Stage::Detect);
    let i = |s: &Seen| stats(s, Stage::Infer);
    assert_eq!(
        d(new).published - d(last_old).published,
        1,
        "the consumer saw every frame detect published"
    );
    let counted =
        (d(new).dropped_in - d(last_old).dropped_in) + (i(new).dropped_in - i(last_old).dropped_in);
    eprintln!(
        "ingest restart: the new ingest's first frame seen is {}, {counted} counted as dropped",
        new.header.seq
    );
    assert!(
        counted >= new.header.seq,
        "the new ingest's frames before {} are not all counted ({counted})",
        new.header.seq
    );
}

#[test]
fn kill_9_infer_under_launch_resumes_and_detect_counts_the_lost_frames() {
    let _serial = serial();
    let (frames, first_new, json) = kill_and_resume(Stage::Infer, "kill_infer", false);
    assert_accounted(&frames);
    let (last_old, new) = (&frames[first_new - 1], &frames[first_new]);
    // detect counted the frames ingest published while infer was down as a gap of box maps
    assert_eq!(unaccounted(&last_old.header, &new.header), 0);
    assert_eq!(
        unaccounted(&frames[0].header, &frames.last().unwrap().header),
        0
    );
    eprintln!(
        "infer restart: {} frames lost, all counted by detect",
        new.header.seq - last_old.header.seq - 1
    );
    assert_eq!(json_number(&json, "resyncs"), 0, "{json}");
}

#[test]
fn kill_9_detect_under_launch_resumes_and_its_tracks_restart_from_1() {
    let _serial = serial();
    let (frames, first_new, json) = kill_and_resume(Stage::Detect, "kill_detect", true);
    assert_accounted(&frames);
    let (last_old, new) = (&frames[first_new - 1], &frames[first_new]);
    assert_eq!(json_number(&json, "resyncs"), 0, "{json}");
    // The frames lost over the restart: those infer skipped or could not deliver (no
    // subscriber), those the new detect dropped before its first frame (unjoined, gaps), and
    // the rest, lost in the killed process: in its queue or sent to its dead subscriber port
    // before infer's cleanup removed it (at most the queue, and about a second at 3 Hz).
    let lost = new.header.seq - last_old.header.seq - 1;
    let i = |s: &Seen| stats(s, Stage::Infer);
    let skipped = i(new).dropped_in - i(last_old).dropped_in;
    let rejected = i(new).rejected - i(last_old).rejected;
    let undelivered = i(new).dropped_out - i(last_old).dropped_out;
    // infer handled every frame ingest published
    assert_eq!(
        i(new).published - i(last_old).published + skipped + rejected,
        new.header.seq - last_old.header.seq
    );
    let nd = stats(new, Stage::Detect);
    let by_new_detect = nd.dropped_in + nd.published - 1;
    let in_killed = lost as i64 - (skipped + rejected + undelivered + by_new_detect) as i64;
    let qos = TopicQos::default();
    let bound = (qos.buffer_size + qos.max_borrowed + 1) as i64 + 6;
    eprintln!(
        "detect restart: lost {lost} = skipped {skipped} + rejected {rejected} + undelivered \
         {undelivered} + dropped by the new detect {by_new_detect} + in the killed detect {in_killed}"
    );
    assert!(
        (0..=bound).contains(&in_killed),
        "{in_killed} frames unaccounted (at most {bound} can die with the process)"
    );
    // Track ids: the new detect's tracker starts afresh, from 1.
    let new_ids = frames[first_new..].iter().find_map(|s| s.ids);
    assert_eq!(
        new_ids.map(|i| i.0),
        Some(1),
        "the new detect's first track"
    );
    let old_max = frames[..first_new]
        .iter()
        .filter_map(|s| s.ids)
        .map(|i| i.1)
        .max();
    eprintln!("track ids: before the kill up to {old_max:?}, after it from {new_ids:?}");
}
