//! `velofcn launch [config]`: starts ingest, infer and detect (and the Zenoh bridge when
//! `[bridge] enabled = true`) as separate processes, forwards
//! Ctrl-C, and restarts a process that dies (policy in `[launch]`): after a pause that doubles
//! with each failed start, giving up after `max_failed_starts` of them in a row, each death
//! logged with the stage's own last error (its stderr is forwarded and its tail kept).

use std::path::{Path, PathBuf};
use std::process::{Child, Command, ExitStatus, Stdio};
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use anyhow::{Context, Result, bail};
use velofcn_config::{Overrides, PipelineConfig, RestartPolicy};
use velofcn_trace::process::{SIGINT, signal};

pub use crate::launch_restart::{EXIT_CRASH_LOOP, EXIT_GAVE_UP, GaveUp};
use crate::launch_restart::{StderrTail, restart_delay};

/// Start the pipeline's three processes (and the Zenoh bridge when `[bridge] enabled = true`) and
/// supervise them.
#[derive(Debug, Clone, clap::Args)]
#[command(
    after_help = "The model (`[model] path`, or --model) must be a trained model: a missing or corrupt file is \
an error. To run on untrained weights (detections are not meaningful), set `untrained = true` in the config's \
[model] table.

A process that dies is restarted (`[launch] restart = \"always\"`), its own last error in the log. A run shorter \
than `healthy_after_ms` is a failed start: the pause before the next start doubles from `restart_delay_ms` up to \
`restart_delay_max_ms`, and after `max_failed_starts` failed starts in a row launch gives up. A process that ran \
longer is restarted after `restart_delay_ms`.

Exit status:
  0  stopped by Ctrl-C or SIGTERM, or ingest finished its frames (`--frames`)
  1  an error before the stages run (config, model, a missing service binary)
  2  a command-line error
  3  a stage failed `max_failed_starts` starts in a row (a crash loop)
  4  a stage died under `restart = \"never\"` or past `max_restarts`"
)]
pub struct Args {
    /// Pipeline config (the working folder's, else the installation's).
    #[arg(default_value = "config/pipeline.toml")]
    pub config: PathBuf,
    /// Values that replace the config's, passed on to every stage.
    #[command(flatten)]
    pub overrides: Overrides,
    /// Directory of the service binaries (default: beside this executable).
    #[arg(long)]
    pub bin_dir: Option<PathBuf>,
}

/// The three stages, in start order (consumers first, so that no early frame meets no subscriber).
pub const STAGES: [&str; 3] = ["detect", "infer", "ingest"];

/// The Zenoh bridge (`velofcn-bridge`), started before the stages when `[bridge] enabled = true`
/// and supervised like them.
pub const BRIDGE: &str = "bridge";

/// The processes `config` asks for, in start order.
pub fn processes(config: &PipelineConfig) -> Vec<&'static str> {
    let bridge = config.bridge.enabled.then_some(BRIDGE);
    bridge.into_iter().chain(STAGES).collect()
}

struct Proc {
    name: &'static str,
    child: Option<Child>,
    generation: u32,
    restarts: u32,
    finished: bool,
    /// When the running child started.
    started: Instant,
    /// Failed starts in a row (runs shorter than `healthy_after_ms`).
    failed_starts: u32,
    /// When the dead process is due to start again.
    restart_at: Option<Instant>,
    /// The running child's stderr.
    stderr: Option<StderrTail>,
}

/// A running pipeline.
pub struct Launcher {
    procs: Vec<Proc>,
    bin_dir: PathBuf,
    args: Vec<String>,
    config: PipelineConfig,
}

/// Loads the model once, so that a corrupt file stops the launch here, named, instead of failing
/// infer at each restart. Skipped under `[model] untrained = true`.
fn check_model(c: &PipelineConfig) -> Result<()> {
    let m = &c.model;
    if m.untrained {
        tracing::warn!(path = %m.path.display(), "[model] untrained = true: infer may run untrained weights (detections are not meaningful)");
        return Ok(());
    }
    // velofcn_fcn's message names the file only for read errors, and repeats its cause: one line here.
    match velofcn_fcn::Fcn::load(&m.path) {
        Ok(_) => Ok(()),
        Err(e @ velofcn_fcn::Error::Io { .. }) => bail!("model: {e}"),
        Err(e) => bail!("model {}: {e}", m.path.display()),
    }
}

impl Launcher {
    /// Spawns the three processes with `config` and overrides.
    pub fn start(a: &Args) -> Result<Self> {
        let (mut config, found) = PipelineConfig::find_and_load(&a.config)?;
        let mut overrides = a.overrides.clone();
        // The stages get the paths as found here, so that they need not search again.
        overrides
            .model
            .get_or_insert_with(|| config.model.path.clone());
        overrides.apply(&mut config).map_err(anyhow::Error::msg)?;
        config.check(&found.path)?;
        check_model(&config)?;
        tracing::info!(config = %found.path.display(), from = found.from, model = %config.model.path.display(), "pipeline config");
        let config_path = std::path::absolute(&found.path).unwrap_or(found.path);
        let mut args = vec!["--config".to_string(), config_path.display().to_string()];
        args.extend(overrides.to_args());
        let bin_dir = match &a.bin_dir {
            Some(d) => d.clone(),
            None => std::env::current_exe()?
                .parent()
                .context("executable has no directory")?
                .to_path_buf(),
        };
        let mut l = Self {
            procs: processes(&config)
                .into_iter()
                .map(|n| Proc {
                    name: n,
                    child: None,
                    generation: 0,
                    restarts: 0,
                    finished: false,
                    started: Instant::now(),
                    failed_starts: 0,
                    restart_at: None,
                    stderr: None,
                })
                .collect(),
            bin_dir,
            args,
            config,
        };
        for i in 0..l.procs.len() {
            l.spawn(i)?;
        }
        Ok(l)
    }

    /// The effective config.
    pub fn config(&self) -> &PipelineConfig {
        &self.config
    }

    fn spawn(&mut self, i: usize) -> Result<()> {
        let p = &mut self.procs[i];
        let exe = self.bin_dir.join(format!("velofcn-{}", p.name));
        let mut child = Command::new(&exe)
            .args(&self.args)
            .args(["--generation", &p.generation.to_string()])
            .stderr(Stdio::piped())
            .spawn()
            .with_context(|| format!("starting {} (build it with `cargo build`)", exe.display()))?;
        p.stderr = child.stderr.take().map(StderrTail::capture);
        p.started = Instant::now();
        tracing::info!(
            process = p.name,
            pid = child.id(),
            generation = p.generation,
            "started"
        );
        p.child = Some(child);
        Ok(())
    }

    /// Pids of the running processes, by stage name.
    pub fn pids(&self) -> Vec<(&'static str, u32)> {
        self.procs
            .iter()
            .filter_map(|p| Some((p.name, p.child.as_ref()?.id())))
            .collect()
    }

    /// Checks the processes once: reports a death (with the stage's last error), schedules its
    /// restart per policy, and starts a process whose pause is over. Never sleeps. Returns
    /// `false` when the pipeline is over (ingest finished its frames); an error ([`GaveUp`])
    /// when a process died under `restart = "never"`, past `max_restarts` or after
    /// `max_failed_starts` failed starts in a row.
    pub fn poll(&mut self) -> Result<bool> {
        let policy = self.config.launch.clone();
        for i in 0..self.procs.len() {
            if self.procs[i]
                .restart_at
                .is_some_and(|t| Instant::now() >= t)
            {
                self.procs[i].restart_at = None;
                self.spawn(i)?;
                continue;
            }
            let status: Option<ExitStatus> = match self.procs[i].child.as_mut() {
                Some(c) => c.try_wait()?,
                None => None,
            };
            let Some(status) = status else { continue };
            let p = &mut self.procs[i];
            p.child = None;
            let error = p.stderr.take().and_then(|mut t| {
                t.finish(Duration::from_millis(500));
                t.last_error()
            });
            if status.success() {
                tracing::info!(process = p.name, "exited normally");
                p.finished = true;
                if p.name == "ingest" {
                    return Ok(false);
                }
                continue;
            }
            let ran = p.started.elapsed();
            if ran >= Duration::from_millis(policy.healthy_after_ms) {
                p.failed_starts = 0;
            } else {
                p.failed_starts += 1;
            }
            let error = error.unwrap_or_else(|| "(nothing on its stderr)".into());
            tracing::error!(
                process = p.name,
                %status,
                ran_ms = ran.as_millis() as u64,
                failed_starts = p.failed_starts,
                restarts = p.restarts,
                "process died: {error}"
            );
            let give_up = |code, why: String| {
                Err(GaveUp {
                    code,
                    message: format!(
                        "{} died ({status}); {why}; its last error: {}",
                        p.name,
                        error.strip_prefix("Error: ").unwrap_or(&error)
                    ),
                }
                .into())
            };
            if policy.restart == RestartPolicy::Never {
                return give_up(EXIT_GAVE_UP, "restart = \"never\"".into());
            }
            if p.failed_starts >= policy.max_failed_starts {
                return give_up(
                    EXIT_CRASH_LOOP,
                    format!(
                        "it failed {} starts in a row (each ran under healthy_after_ms = {}), launch gives up",
                        p.failed_starts, policy.healthy_after_ms
                    ),
                );
            }
            if p.restarts >= policy.max_restarts {
                return give_up(
                    EXIT_GAVE_UP,
                    format!(
                        "max_restarts = {} reached, launch gives up",
                        policy.max_restarts
                    ),
                );
            }
            let delay = restart_delay(&policy, p.failed_starts);
            p.restarts += 1;
            p.generation += 1;
            p.restart_at = Some(Instant::now() + delay);
            tracing::warn!(
                process = p.name,
                delay_ms = delay.as_millis() as u64,
                generation = p.generation,
                "restarting after a pause"
            );
        }
        Ok(true)
    }

    /// Supervises until `stop` is set or the pipeline is over, then stops every process.
    pub fn supervise(&mut self, stop: &AtomicBool) -> Result<()> {
        let r = loop {
            if stop.load(Ordering::SeqCst) {
                break Ok(());
            }
            match self.poll() {
                Ok(true) => std::thread::sleep(Duration::from_millis(50)),
                Ok(false) => {
                    // Let the last frames drain through infer and detect.
                    std::thread::sleep(Duration::from_millis(1000));
                    break Ok(());
                }
                Err(e) => break Err(e),
            }
        };
        self.stop();
        r
    }

    /// Sends SIGINT to every process, waits `stop_timeout_ms`, then SIGKILLs what is left.
    pub fn stop(&mut self) {
        for p in &self.procs {
            if let Some(c) = &p.child {
                signal(c.id(), SIGINT);
            }
        }
        let deadline = Instant::now() + Duration::from_millis(self.config.launch.stop_timeout_ms);
        for p in &mut self.procs {
            p.restart_at = None;
            p.stderr = None;
            if let Some(mut c) = p.child.take() {
                loop {
                    match c.try_wait() {
                        Ok(Some(s)) => {
                            tracing::info!(process = p.name, %s, "stopped");
                            break;
                        }
                        Ok(None) if Instant::now() < deadline => {
                            std::thread::sleep(Duration::from_millis(20))
                        }
                        _ => {
                            tracing::warn!(process = p.name, "did not stop in time: killed");
                            let _ = c.kill();
                            let _ = c.wait();
                            break;
                        }
                    }
                }
            }
        }
    }
}

impl Drop for Launcher {
    fn drop(&mut self) {
        self.stop();
    }
}

/// `velofcn launch`.
pub fn run(a: Args) -> Result<()> {
    let stop = velofcn_trace::stop_flag()?;
    let mut l = Launcher::start(&a)?;
    tracing::info!(pids = ?l.pids(), config = %Path::new(&a.config).display(), "pipeline running; Ctrl-C stops it");
    l.supervise(&stop)
}
