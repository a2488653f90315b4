//! Process setup shared by the three services: the command line, the config, tracing, Ctrl-C
//! and CPU pinning.

use std::path::PathBuf;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};

use anyhow::Result;
use clap::{CommandFactory, FromArgMatches, Parser};
use velofcn_config::{Overrides, PipelineConfig, ProcessConfig};

/// Command line of every service: one TOML config, then overrides.
#[derive(Debug, Clone, Parser)]
pub struct ServiceArgs {
    /// Pipeline config (TOML; unknown keys are rejected). Found in the working folder, else
    /// beside the installation.
    #[arg(long, default_value = "config/pipeline.toml")]
    pub config: PathBuf,
    /// Values that replace the config's.
    #[command(flatten)]
    pub overrides: Overrides,
    /// This process's worker threads (replaces `process.<name>.threads`).
    #[arg(long)]
    pub threads: Option<usize>,
    /// Restart generation (set by the launcher; shows in each frame's stage stats).
    #[arg(long, default_value_t = 0)]
    pub generation: u32,
}

impl ServiceArgs {
    /// Parses the process's command line, with `about` as the help's description.
    pub fn parse_for(name: &'static str, about: &'static str) -> Self {
        let cmd = Self::command()
            .name(name)
            .bin_name(name)
            .about(about)
            .after_help(
                "Normally started by `velofcn launch` (or `velofcn demo`), which passes the same \
                 config and overrides to all three stages. Logs go to stderr under RUST_LOG.",
            );
        let m = cmd.get_matches();
        Self::from_arg_matches(&m).unwrap_or_else(|e| e.exit())
    }

    /// Loads the config, applies the overrides and checks the result ([`PipelineConfig::check`]).
    pub fn load(&self) -> Result<PipelineConfig> {
        let (mut c, found) = PipelineConfig::find_and_load(&self.config)?;
        self.overrides.apply(&mut c).map_err(anyhow::Error::msg)?;
        c.check(&found.path)?;
        tracing::debug!(config = %found.path.display(), from = found.from, "config loaded");
        Ok(c)
    }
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
    /// Worker threads for this process.
    pub threads: usize,
    /// Keeps the tracing (and Chrome trace) alive.
    pub _trace: velofcn_trace::TraceGuard,
}

impl StageEnv {
    /// Whether Ctrl-C (or SIGTERM) came.
    pub fn stopping(&self) -> bool {
        self.stop.load(Ordering::Relaxed)
    }
}

/// Parses the command line, loads the config, sets up tracing, Ctrl-C and the CPU pinning of
/// `[process.<name>]`.
pub fn setup(
    name: &'static str,
    about: &'static str,
    pick: fn(&PipelineConfig) -> &ProcessConfig,
) -> Result<StageEnv> {
    let args = ServiceArgs::parse_for(name, about);
    let config = args.load()?;
    let trace = velofcn_trace::init_tracing(name, config.tracing.chrome_dir.as_deref())?;
    let p = pick(&config).clone();
    velofcn_trace::pin_to_cpus(&p.cpus)?;
    let threads = args.threads.unwrap_or(p.threads).max(1);
    let stop = velofcn_trace::stop_flag()?;
    tracing::info!(service = name, pid = std::process::id(), generation = args.generation, cpus = ?p.cpus, threads, prefix = %config.ipc.prefix, "starting");
    Ok(StageEnv {
        config,
        stop,
        generation: args.generation,
        threads,
        _trace: trace,
    })
}
