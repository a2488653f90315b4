//! `velofcn launch` and a stage that keeps dying at start (the real binary and the real stages):
//! the launcher logs the stage's own error, pauses longer after each failed start, gives up
//! after `[launch] max_failed_starts` of them with exit status 3, never spins, and leaves no
//! process or shared memory behind; a stage that ran fine before it died starts the count afresh.

use std::io::{BufRead, BufReader};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, ExitStatus, Stdio};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use velofcn_trace::process::{SIGINT, SIGKILL, signal};

#[path = "support/stages.rs"]
mod stages;
use stages::{bin_dir, repo};

fn temp_dir(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("velofcn-restart-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

/// The shipped config with `[launch]` replaced by `launch` (and `[model]` by `model` if given),
/// written into `dir`.
fn config(dir: &Path, launch: &str, model: Option<&str>) -> PathBuf {
    let text = std::fs::read_to_string(repo().join("config/pipeline.toml")).unwrap();
    let start = text.find("[launch]").unwrap();
    let end = start + text[start..].find("\n[tracing]").unwrap();
    let mut text = format!("{}[launch]\n{launch}\n{}", &text[..start], &text[end..]);
    if let Some(m) = model {
        text = text.replace(
            "path = \"models/velofcn-sim.safetensors\"",
            &format!("path = {m:?}"),
        );
    }
    let path = dir.join("pipeline.toml");
    std::fs::write(&path, text).unwrap();
    path
}

/// A running `velofcn launch`, its stderr collected line by line (ANSI colours removed).
struct Launch {
    child: Child,
    log: Arc<Mutex<Vec<String>>>,
    reader: Option<std::thread::JoinHandle<()>>,
    started: Instant,
    prefix: String,
}

impl Launch {
    fn start(config: &Path, prefix: &str, extra: &[&str]) -> Self {
        bin_dir();
        let mut child = Command::new(env!("CARGO_BIN_EXE_velofcn"))
            .current_dir(repo())
            .arg("launch")
            .arg(config)
            .args(["--prefix", prefix])
            .args(extra)
            // the launcher's own events at info, the stages' at warn; a stage's error report
            // comes with its backtrace, which the launcher must see past
            .env("RUST_LOG", "warn,velofcn::launch=info")
            .env("RUST_BACKTRACE", "1")
            .stdout(Stdio::null())
            .stderr(Stdio::piped())
            .spawn()
            .unwrap();
        let log = Arc::new(Mutex::new(Vec::new()));
        let sink = Arc::clone(&log);
        let stderr = child.stderr.take().unwrap();
        let reader = std::thread::spawn(move || {
            for line in BufReader::new(stderr).lines().map_while(Result::ok) {
                sink.lock().unwrap().push(strip_ansi(&line));
            }
        });
        Self {
            child,
            log,
            reader: Some(reader),
            started: Instant::now(),
            prefix: prefix.into(),
        }
    }

    fn lines(&self) -> Vec<String> {
        self.log.lock().unwrap().clone()
    }

    /// The launcher's own CPU time so far (user + system, its threads, not its children).
    fn cpu(&self) -> Option<Duration> {
        let stat = std::fs::read_to_string(format!("/proc/{}/stat", self.child.id())).ok()?;
        // the fields after the command name (in parentheses): state is field 3, utime 14, stime 15
        let rest = &stat[stat.rfind(')')? + 2..];
        let f: Vec<&str> = rest.split_whitespace().collect();
        let ticks: u64 = f[11].parse::<u64>().ok()? + f[12].parse::<u64>().ok()?;
        Some(Duration::from_secs_f64(ticks as f64 / CLOCK_TICKS_PER_S))
    }

    /// Waits for the exit (killing it after `timeout`); returns the status, the wall time and
    /// the launcher's CPU time as last sampled (at most 50 ms before the exit).
    fn wait(&mut self, timeout: Duration) -> (ExitStatus, Duration, Duration) {
        let mut cpu = Duration::ZERO;
        loop {
            if let Some(s) = self.child.try_wait().unwrap() {
                if let Some(r) = self.reader.take() {
                    r.join().unwrap();
                }
                return (s, self.started.elapsed(), cpu);
            }
            if self.started.elapsed() > timeout {
                let _ = self.child.kill();
                panic!(
                    "launch still running after {timeout:?}:\n{}",
                    self.lines().join("\n")
                );
            }
            if let Some(c) = self.cpu() {
                cpu = c;
            }
            std::thread::sleep(Duration::from_millis(50));
        }
    }

    /// Waits until a log line holds every one of `parts`; returns it.
    fn wait_for(&self, parts: &[&str], timeout: Duration) -> String {
        let end = Instant::now() + timeout;
        while Instant::now() < end {
            if let Some(l) = self
                .lines()
                .into_iter()
                .find(|l| parts.iter().all(|p| l.contains(p)))
            {
                return l;
            }
            std::thread::sleep(Duration::from_millis(50));
        }
        panic!("no log line with {parts:?}:\n{}", self.lines().join("\n"));
    }

    /// No process of this launch is left, nor any of its shared memory.
    fn assert_clean(&self) {
        let left: Vec<String> = std::fs::read_dir("/proc")
            .unwrap()
            .flatten()
            .filter_map(|e| std::fs::read(e.path().join("cmdline")).ok())
            .map(|c| String::from_utf8_lossy(&c).replace('\0', " "))
            .filter(|c| c.contains(&self.prefix))
            .collect();
        assert!(left.is_empty(), "left running: {left:?}");
        let services = velofcn_ipc::services_with_prefix(&self.prefix).unwrap();
        assert!(services.is_empty(), "services left: {services:?}");
    }
}

impl Drop for Launch {
    fn drop(&mut self) {
        if matches!(self.child.try_wait(), Ok(None)) {
            signal(self.child.id(), SIGINT);
            std::thread::sleep(Duration::from_secs(4));
            let _ = self.child.kill();
            let _ = self.child.wait();
        }
    }
}

/// Clock ticks per second of /proc's CPU times (USER_HZ, 100 on Linux).
const CLOCK_TICKS_PER_S: f64 = 100.0;

fn strip_ansi(s: &str) -> String {
    let mut out = String::new();
    let mut chars = s.chars();
    while let Some(c) = chars.next() {
        if c == '\u{1b}' {
            for c in chars.by_ref() {
                if c.is_ascii_alphabetic() {
                    break;
                }
            }
        } else {
            out.push(c);
        }
    }
    out
}

/// Seconds of the day of a log line's timestamp (`2026-01-01T13:09:03.464633Z ...`).
fn stamp(line: &str) -> f64 {
    let t = line.split_whitespace().next().unwrap();
    let t = t.split('T').nth(1).unwrap().trim_end_matches('Z');
    let f: Vec<f64> = t.split(':').map(|x| x.parse().unwrap()).collect();
    f[0] * 3600.0 + f[1] * 60.0 + f[2]
}

/// `key=value` of a log line, as a number.
fn field(line: &str, key: &str) -> u64 {
    let at = line.find(&format!("{key}=")).unwrap() + key.len() + 1;
    line[at..]
        .split(|c: char| !c.is_ascii_digit())
        .next()
        .unwrap()
        .parse()
        .unwrap()
}

const LAUNCH: &str = "restart = \"always\"\nmax_restarts = 10\nrestart_delay_ms = 100\n\
restart_delay_max_ms = 5000\nmax_failed_starts = 4\nhealthy_after_ms = 5000\nstop_timeout_ms = 3000";

/// Runs the launcher with ingest dying at each start of `cause` (its flags); checks everything
/// the issue asks of a crash loop, with `message` the stage's own error.
fn crash_loop(name: &str, cause: &[&str], message: &str) {
    let dir = temp_dir(name);
    let cfg = config(&dir, LAUNCH, None);
    let prefix = format!("velofcn_restart_{name}_{}/", std::process::id());
    let mut l = Launch::start(&cfg, &prefix, cause);
    let (status, wall, cpu) = l.wait(Duration::from_secs(60));
    let log = l.lines();
    let text = log.join("\n");
    assert_eq!(status.code(), Some(3), "{text}");
    assert!(wall < Duration::from_secs(30), "{wall:?}\n{text}");
    let ingest = |what: &str| -> Vec<&String> {
        log.iter()
            .filter(|l| l.contains(what) && l.contains("process=\"ingest\""))
            .collect()
    };
    let (started, died, paused) = (
        ingest(" started"),
        ingest("process died: "),
        ingest("restarting after a pause"),
    );
    // four starts, each death logged with the stage's own message, then the give-up
    assert_eq!(started.len(), 4, "{text}");
    assert_eq!(died.len(), 4, "{text}");
    assert!(died.iter().all(|l| l.contains(message)), "{text}");
    assert_eq!(
        died.iter()
            .map(|l| field(l, "failed_starts"))
            .collect::<Vec<_>>(),
        [1, 2, 3, 4]
    );
    let last = log.last().unwrap();
    assert!(
        last.starts_with("Error: ingest died")
            && last.contains("failed 4 starts in a row")
            && last.contains(message),
        "{text}"
    );
    // the pauses double, and the launcher waits them out between a death and the next start
    let delays: Vec<u64> = paused.iter().map(|l| field(l, "delay_ms")).collect();
    assert_eq!(delays, [100, 200, 400], "{text}");
    let gaps: Vec<f64> = (0..3)
        .map(|k| stamp(started[k + 1]) - stamp(died[k]))
        .collect();
    for (g, d) in gaps.iter().zip(&delays) {
        let d = *d as f64 / 1000.0;
        assert!(*g >= d - 0.002 && *g < d + 1.0, "gaps {gaps:?}\n{text}");
    }
    assert!(gaps[0] < gaps[1] && gaps[1] < gaps[2], "gaps {gaps:?}");
    // no busy loop: the launcher slept through the pauses
    assert!(
        cpu.as_secs_f64() < 0.3 * wall.as_secs_f64(),
        "launcher used {cpu:?} of CPU in {wall:?}"
    );
    eprintln!("{name}: exit 3 after {wall:?}, gaps {gaps:?} s, launcher CPU {cpu:?}");
    l.assert_clean();
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn an_unreadable_kitti_folder_is_a_crash_loop_that_gives_up() {
    let missing = std::env::temp_dir().join("velofcn-restart-no-such-kitti");
    crash_loop(
        "nokitti",
        &["--kitti", missing.to_str().unwrap()],
        &format!("{}: no such file or directory", missing.display()),
    );
}

#[test]
fn a_corrupt_kitti_scan_is_a_crash_loop_that_gives_up() {
    let dir = temp_dir("corrupt-kitti");
    for sub in ["velodyne", "calib"] {
        std::fs::create_dir_all(dir.join(sub)).unwrap();
    }
    let scan = dir.join("velodyne/000000.bin");
    std::fs::write(&scan, b"not a scan").unwrap();
    crash_loop(
        "corruptbin",
        &["--kitti", dir.to_str().unwrap()],
        &format!("{}: 10 bytes is not a multiple of 16", scan.display()),
    );
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_calibration_of_another_sensor_is_a_crash_loop_that_gives_up() {
    let fixtures = repo().join("crates/velofcn-velodyne/fixtures");
    let pcap = fixtures.join("pcap/mrpt_sample_velodyne_vlp16_gps.pcap");
    let calib = fixtures.join("calibration/rosdrivers_64e_s3-xiesc.yaml");
    crash_loop(
        "badcalib",
        &[
            "--source",
            &format!("pcap:{}", pcap.display()),
            "--calib",
            calib.to_str().unwrap(),
        ],
        "the packets are from a VLP-16 (16 lasers) but the calibration has 64 lasers",
    );
}

/// A missing or corrupt model never reaches a stage: launch checks it first and exits 1 at once.
#[test]
fn a_missing_or_corrupt_model_fails_before_any_stage_starts() {
    let dir = temp_dir("model");
    let corrupt = dir.join("corrupt.safetensors");
    std::fs::write(&corrupt, b"not a model").unwrap();
    let missing = dir.join("missing.safetensors");
    for (model, message) in [
        (&missing, format!("{missing:?}: no such file")),
        (&corrupt, format!("model {}: ", corrupt.display())),
    ] {
        let cfg = config(&dir, LAUNCH, Some(model.to_str().unwrap()));
        let prefix = format!("velofcn_restart_model_{}/", std::process::id());
        let mut l = Launch::start(&cfg, &prefix, &[]);
        let (status, wall, _) = l.wait(Duration::from_secs(30));
        let text = l.lines().join("\n");
        assert_eq!(status.code(), Some(1), "{text}");
        assert!(wall < Duration::from_secs(10), "{wall:?}");
        assert!(text.contains(&message), "{text}");
        assert!(!text.contains(" started"), "a stage started: {text}");
        l.assert_clean();
    }
    let _ = std::fs::remove_dir_all(&dir);
}

/// A stage that ran longer than `healthy_after_ms` before it died did not fail to start: it is
/// restarted after the first pause, however often that happens, and launch does not give up.
#[test]
fn a_stage_that_ran_fine_before_it_died_restarts_after_the_first_pause() {
    let dir = temp_dir("healthy");
    let launch = LAUNCH
        .replace("max_failed_starts = 4", "max_failed_starts = 2")
        .replace("healthy_after_ms = 5000", "healthy_after_ms = 1000");
    let cfg = config(&dir, &launch, None);
    let prefix = format!("velofcn_restart_healthy_{}/", std::process::id());
    let mut l = Launch::start(&cfg, &prefix, &["--rate", "2"]);
    for generation in 0..3 {
        let line = l.wait_for(
            &[
                " started",
                "process=\"ingest\"",
                &format!("generation={generation}"),
            ],
            Duration::from_secs(30),
        );
        std::thread::sleep(Duration::from_millis(1500));
        signal(field(&line, "pid") as u32, SIGKILL);
    }
    l.wait_for(
        &[" started", "process=\"ingest\"", "generation=3"],
        Duration::from_secs(30),
    );
    let log = l.lines();
    let died: Vec<&String> = log
        .iter()
        .filter(|l| l.contains("process died") && l.contains("process=\"ingest\""))
        .collect();
    assert_eq!(died.len(), 3, "{}", log.join("\n"));
    assert!(died.iter().all(|l| field(l, "failed_starts") == 0));
    let delays: Vec<u64> = log
        .iter()
        .filter(|l| l.contains("restarting after a pause"))
        .map(|l| field(l, "delay_ms"))
        .collect();
    assert_eq!(delays, [100, 100, 100]);
    signal(l.child.id(), SIGINT);
    let (status, _, _) = l.wait(Duration::from_secs(30));
    assert!(status.success(), "{status:?}");
    l.assert_clean();
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn launch_help_documents_the_restart_policy_and_the_exit_statuses() {
    let out = Command::new(env!("CARGO_BIN_EXE_velofcn"))
        .args(["launch", "--help"])
        .output()
        .unwrap();
    let help = String::from_utf8_lossy(&out.stdout);
    for want in [
        "Exit status:",
        "3  a stage failed `max_failed_starts` starts in a row",
        "4  a stage died under",
        "restart_delay_max_ms",
        "healthy_after_ms",
    ] {
        assert!(help.contains(want), "{want:?} not in {help}");
    }
}
