//! Process setup shared by the three services: CLI overrides, Ctrl-C, CPU affinity, tracing.

use std::path::PathBuf;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};

use anyhow::{Context, Result};
use clap::Parser;

use crate::config::{PipelineConfig, ProcessConfig};

/// Command line of every service: one TOML config, then overrides.
#[derive(Debug, Clone, Parser)]
pub struct ServiceArgs {
    /// Pipeline config (TOML; unknown keys are rejected).
    #[arg(long, default_value = "config/pipeline.toml")]
    pub config: PathBuf,
    /// Override `ipc.prefix` (service-name prefix).
    #[arg(long)]
    pub prefix: Option<String>,
    /// Override `source.frames` (ingest).
    #[arg(long)]
    pub frames: Option<u64>,
    /// Override `source.rate_hz` (ingest; 0 = as fast as possible).
    #[arg(long)]
    pub rate: Option<f64>,
    /// Override `source.kind` with a KITTI tree (ingest).
    #[arg(long)]
    pub kitti: Option<PathBuf>,
    /// Override `source` with a Velodyne source (ingest): `pcap:FILE` or `udp://ADDR:PORT`.
    #[arg(long)]
    pub source: Option<String>,
    /// Override `source.calib`: the Velodyne calibration (ingest; YAML or db.xml).
    #[arg(long)]
    pub calib: Option<PathBuf>,
    /// Override `model.path` (infer).
    #[arg(long)]
    pub model: Option<PathBuf>,
    /// Override `tracing.chrome_dir`: write a Chrome/Perfetto trace there.
    #[arg(long)]
    pub chrome_dir: Option<PathBuf>,
    /// Override this process's thread count.
    #[arg(long)]
    pub threads: Option<usize>,
    /// Restart generation (set by the launcher).
    #[arg(long, default_value_t = 0)]
    pub generation: u32,
}

impl ServiceArgs {
    /// Loads the config and applies the overrides.
    pub fn load(&self) -> Result<PipelineConfig> {
        let mut c = PipelineConfig::load(&self.config)?;
        if let Some(p) = &self.prefix {
            c.ipc.prefix = p.clone();
        }
        if let Some(f) = self.frames {
            c.source.frames = f;
        }
        if let Some(r) = self.rate {
            c.source.rate_hz = r;
        }
        if let Some(k) = &self.kitti {
            c.source.kind = crate::config::SourceKind::Kitti;
            c.source.kitti_dir = Some(k.clone());
        }
        if let Some(s) = &self.source {
            c.source.apply_spec(s).map_err(anyhow::Error::msg)?;
        }
        if let Some(k) = &self.calib {
            c.source.calib = Some(k.clone());
        }
        if let Some(m) = &self.model {
            c.model.path = m.clone();
        }
        if let Some(d) = &self.chrome_dir {
            c.tracing.chrome_dir = Some(d.clone());
        }
        Ok(c)
    }
}

/// Installs the Ctrl-C / SIGTERM handler (ctrlc is the only owner of these signals; iceoryx2's
/// handling is disabled in [`velofcn_ipc::Bus`]). The flag turns true on the first signal.
pub fn stop_flag() -> Result<Arc<AtomicBool>> {
    let stop = Arc::new(AtomicBool::new(false));
    let s = stop.clone();
    ctrlc::set_handler(move || s.store(true, Ordering::SeqCst))
        .context("installing the Ctrl-C handler")?;
    Ok(stop)
}

/// Pins the calling process to `cpus` (Linux `sched_setaffinity`); empty does nothing.
pub fn apply_affinity(cpus: &[usize]) -> Result<()> {
    if cpus.is_empty() {
        return Ok(());
    }
    // cpu_set_t: 1024 bits.
    let mut set = [0u64; 16];
    for &c in cpus {
        anyhow::ensure!(c < 1024, "cpu {c} out of range");
        set[c / 64] |= 1 << (c % 64);
    }
    unsafe extern "C" {
        fn sched_setaffinity(pid: i32, size: usize, mask: *const u64) -> i32;
    }
    // SAFETY: `set` is a valid 128-byte cpu_set_t; pid 0 is the calling thread's process.
    let rc = unsafe { sched_setaffinity(0, size_of_val(&set), set.as_ptr()) };
    anyhow::ensure!(
        rc == 0,
        "sched_setaffinity({cpus:?}) failed: {}",
        std::io::Error::last_os_error()
    );
    Ok(())
}

/// Everything a stage loop needs from its process.
#[derive(Debug)]
pub struct StageEnv {
    /// The config after overrides.
    pub config: PipelineConfig,
    /// Set by Ctrl-C.
    pub stop: Arc<AtomicBool>,
    /// Restart generation.
    pub generation: u32,
    /// Keeps the tracing (and Chrome trace) alive.
    pub _trace: velofcn_trace::TraceGuard,
}

/// Parses the command line, loads the config, sets up tracing, Ctrl-C and affinity.
pub fn setup(name: &str, pick: fn(&PipelineConfig) -> &ProcessConfig) -> Result<(StageEnv, usize)> {
    let args = ServiceArgs::parse();
    let config = args.load()?;
    let trace = velofcn_trace::init_tracing(name, config.tracing.chrome_dir.as_deref())?;
    let p = pick(&config).clone();
    apply_affinity(&p.cpus)?;
    let threads = args.threads.unwrap_or(p.threads).max(1);
    let stop = stop_flag()?;
    tracing::info!(service = name, pid = std::process::id(), generation = args.generation, cpus = ?p.cpus, threads, prefix = %config.ipc.prefix, "starting");
    Ok((
        StageEnv {
            config,
            stop,
            generation: args.generation,
            _trace: trace,
        },
        threads,
    ))
}

/// Whether the stop flag is set.
pub fn stopping(stop: &AtomicBool) -> bool {
    stop.load(Ordering::Relaxed)
}
