//! Harness for the cross-process tests: finds (or builds) the service binaries, starts them
//! under a unique service prefix, and always kills them.
#![warn(missing_docs)]

pub mod python;

use std::path::PathBuf;
use std::process::{Child, Command, Stdio};
use std::sync::Once;
use std::sync::atomic::{AtomicU32, Ordering};
use std::time::{Duration, Instant};

use anyhow::{Context, Result, bail};
use velofcn_ipc::{Bus, ObjectSubscriber, TopicQos, Waiter};
use velofcn_msgs::{FrameHeader, Tracks, topics};

/// The workspace root.
pub fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("..")
}

/// The directory of the built binaries (`target/<profile>`), building them once if missing.
pub fn bin_dir() -> PathBuf {
    static BUILD: Once = Once::new();
    let exe = std::env::current_exe().unwrap_or_default();
    // target/<profile>/deps/<test> -> target/<profile>
    let dir = exe
        .parent()
        .and_then(|p| p.parent())
        .map(PathBuf::from)
        .unwrap_or_default();
    BUILD.call_once(|| {
        let names = [
            "velofcn",
            "velofcn-ingest",
            "velofcn-infer",
            "velofcn-detect",
            "velofcn-bridge",
            "velofcn-bridge-tap",
        ];
        if names.iter().all(|n| dir.join(n).exists()) {
            return;
        }
        let profile = if dir.ends_with("release") {
            vec!["--release"]
        } else {
            vec![]
        };
        let status = Command::new(env!("CARGO"))
            .current_dir(root())
            .args([
                "build",
                "-p",
                "velofcn-cli",
                "-p",
                "velofcn-svc-ingest",
                "-p",
                "velofcn-svc-infer",
                "-p",
                "velofcn-svc-detect",
                "-p",
                "velofcn-bridge",
            ])
            .args(profile)
            .status();
        assert!(
            status.is_ok_and(|s| s.success()),
            "building the service binaries failed"
        );
    });
    dir
}

/// A unique service prefix for one test.
pub fn unique_prefix(test: &str) -> String {
    static N: AtomicU32 = AtomicU32::new(0);
    format!(
        "velofcn_it_{}_{}_{}/",
        test,
        std::process::id(),
        N.fetch_add(1, Ordering::Relaxed)
    )
}

/// A child process that is killed when dropped.
pub struct Proc {
    /// The child.
    pub child: Child,
    /// For messages.
    pub name: String,
}

impl Proc {
    /// Starts `velofcn-<name>` (or `velofcn` for "cli") with the shipped config and `args`.
    pub fn start(name: &str, args: &[&str]) -> Result<Self> {
        let exe = if name == "cli" {
            bin_dir().join("velofcn")
        } else {
            bin_dir().join(format!("velofcn-{name}"))
        };
        let log = std::env::var("VELOFCN_TEST_LOG").is_ok();
        let child = Command::new(&exe)
            .current_dir(root())
            .args(args)
            .env(
                "RUST_LOG",
                std::env::var("RUST_LOG").unwrap_or_else(|_| "warn".into()),
            )
            .stdout(if log { Stdio::inherit() } else { Stdio::null() })
            .stderr(if log { Stdio::inherit() } else { Stdio::null() })
            .spawn()
            .with_context(|| format!("starting {}", exe.display()))?;
        Ok(Self {
            child,
            name: name.into(),
        })
    }

    /// Process id.
    pub fn pid(&self) -> u32 {
        self.child.id()
    }

    /// Whether it is still running.
    pub fn alive(&mut self) -> bool {
        matches!(self.child.try_wait(), Ok(None))
    }

    /// Sends `sig`.
    pub fn signal(&self, sig: i32) {
        velofcn_trace::process::signal(self.child.id(), sig);
    }

    /// Waits up to `timeout` for the exit; `None` if still running.
    pub fn wait_timeout(&mut self, timeout: Duration) -> Option<std::process::ExitStatus> {
        let end = Instant::now() + timeout;
        while Instant::now() < end {
            if let Ok(Some(s)) = self.child.try_wait() {
                return Some(s);
            }
            std::thread::sleep(Duration::from_millis(20));
        }
        None
    }
}

impl Drop for Proc {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

/// SIGINT
pub const SIGINT: i32 = 2;
/// SIGKILL
pub const SIGKILL: i32 = 9;

/// Pipelines of one test binary run one at a time: on a 2-core machine several debug-build
/// pipelines at once would measure the scheduler, not the pipeline.
pub fn serial() -> std::sync::MutexGuard<'static, ()> {
    static LOCK: std::sync::Mutex<()> = std::sync::Mutex::new(());
    LOCK.lock().unwrap_or_else(|e| e.into_inner())
}

/// Every frame between two headers of the last topic is either published by detect or
/// counted as dropped by it: `published + dropped_in` grows exactly as the sequence does.
pub fn unaccounted(first: &FrameHeader, last: &FrameHeader) -> i64 {
    let d = velofcn_msgs::Stage::Detect.index();
    let (a, b) = (first.stats[d], last.stats[d]);
    (last.seq - first.seq) as i64
        - ((b.published - a.published) + (b.dropped_in - a.dropped_in)) as i64
}

/// Starts detect, infer and ingest (in that order) under `prefix` with extra ingest args.
pub fn start_pipeline(prefix: &str, ingest_args: &[&str]) -> Result<(Proc, Proc, Proc)> {
    let base = ["--config", "config/pipeline.toml", "--prefix", prefix];
    let detect = Proc::start("detect", &base)?;
    let infer = Proc::start("infer", &base)?;
    let mut a: Vec<&str> = base.to_vec();
    a.extend_from_slice(ingest_args);
    let ingest = Proc::start("ingest", &a)?;
    Ok((detect, infer, ingest))
}

/// A subscriber on the tracks topic of `prefix`.
pub struct Tap {
    _bus: Bus,
    sub: ObjectSubscriber<Tracks>,
    waiter: Waiter,
}

impl Tap {
    /// Subscribes (the service is created if the pipeline is not up yet).
    pub fn new(prefix: &str) -> Result<Self> {
        let bus = Bus::new("velofcn_test_tap", prefix)?;
        let qos = TopicQos::default();
        let sub = ObjectSubscriber::<Tracks>::new(&bus, topics::TRACKS, &qos)?;
        Ok(Self {
            _bus: bus,
            sub,
            waiter: Waiter::new()?,
        })
    }

    /// Collects frame headers until `until` returns true or `timeout` passes (error).
    pub fn collect(
        &mut self,
        timeout: Duration,
        mut until: impl FnMut(&[FrameHeader]) -> bool,
    ) -> Result<Vec<FrameHeader>> {
        let mut out = Vec::new();
        let end = Instant::now() + timeout;
        let mut woke = [false];
        while Instant::now() < end {
            self.waiter
                .wait_into(&[&self.sub], Duration::from_millis(100), &mut woke)?;
            while let Some(s) = self.sub.receive()? {
                out.push(*s.header());
            }
            if until(&out) {
                return Ok(out);
            }
        }
        bail!("timeout after {} frames", out.len())
    }
}

/// Checks a service binary's command line: `--help` says what the stage does (`purpose`) and explains `--config`, and a missing config file is an error
/// that names the file. Each service package calls this from its own integration test, which also makes
/// `cargo test --workspace` build the binary that the cross-process tests start.
pub fn check_service_cli(exe: &str, purpose: &str) {
    let out = Command::new(exe).arg("--help").output();
    let out = out.unwrap_or_else(|e| panic!("{exe}: {e}"));
    assert!(out.status.success());
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(text.contains("--config"), "{text}");
    assert!(
        text.contains(purpose),
        "{exe} --help does not say {purpose:?}: {text}"
    );
    let missing = "/nonexistent/velofcn.toml";
    let out = Command::new(exe).args(["--config", missing]).output();
    let out = out.unwrap_or_else(|e| panic!("{exe}: {e}"));
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains(missing), "{err}");
}
