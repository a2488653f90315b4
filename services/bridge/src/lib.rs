//! `velofcn-bridge`: detections and tracks from iceoryx2 to Zenoh, for consumers on other hosts.
//!
//! The bridge subscribes to `velofcn/detections` and `velofcn/tracks` (and, with `[bridge]
//! points`, `velofcn/point_map`) through velofcn-ipc, encodes each sample as one JSON object
//! ([`wire`]) and publishes it on `velofcn/<prefix>/detections`, `velofcn/<prefix>/tracks` and
//! `velofcn/<prefix>/points` ([`session::Keys`]). The Zenoh session comes from `[bridge]`
//! ([`session::SessionSpec`]): by default a peer listening on `tcp/127.0.0.1:7447` only, with
//! multicast scouting and gossip off. Every sample read is published or counted as undelivered
//! ([`counts`]); the bridge never holds up detect ([`bridge`]).
#![warn(missing_docs)]

pub mod bridge;
pub mod counts;
pub mod session;
pub mod wire;

use std::path::PathBuf;
use std::time::Duration;

use anyhow::Result;
use clap::{CommandFactory, FromArgMatches, Parser};
use velofcn_ipc::Bus;
use velofcn_service::runtime::ServiceArgs;

/// `velofcn-bridge`'s command line: the services' own, plus `--stats-file`.
#[derive(Debug, Clone, Parser)]
pub struct BridgeArgs {
    /// `--config`, the overrides (`--prefix`, ...), `--generation`, as every service takes.
    #[command(flatten)]
    pub service: ServiceArgs,
    /// Also write the counters as JSON to FILE every `[bridge] stats_interval_ms` and at exit.
    #[arg(long, value_name = "FILE")]
    pub stats_file: Option<PathBuf>,
}

const ABOUT: &str = "velofcn's Zenoh bridge: reads velofcn/detections and velofcn/tracks from \
iceoryx2 and publishes them as JSON on Zenoh keys velofcn/<prefix>/detections and \
velofcn/<prefix>/tracks (and, with [bridge] points = true, a decimated point map on \
velofcn/<prefix>/points). The session is [bridge] of the config: by default a peer listening on \
tcp/127.0.0.1:7447 only, multicast scouting off.";

/// `velofcn-bridge`'s main.
pub fn main() -> Result<()> {
    let name = "velofcn-bridge";
    let cmd = BridgeArgs::command()
        .name(name)
        .bin_name(name)
        .about(ABOUT)
        .after_help(
            "Normally started by `velofcn launch` when the config's [bridge] enabled = true. Logs go \
             to stderr under RUST_LOG; the counters are logged every [bridge] stats_interval_ms.",
        );
    let args = BridgeArgs::from_arg_matches(&cmd.get_matches()).unwrap_or_else(|e| e.exit());
    let config = args.service.load()?;
    let _trace = velofcn_trace::init_tracing(name, config.tracing.chrome_dir.as_deref())?;
    let stop = velofcn_trace::stop_flag()?;
    tracing::info!(service = name, pid = std::process::id(), generation = args.service.generation, prefix = %config.ipc.prefix, "starting");
    let bus = Bus::new("velofcn_bridge", &config.ipc.prefix)?;
    let mut bridge = bridge::Bridge::new(&bus, &config)?;
    let every = Duration::from_millis(config.bridge.stats_interval_ms);
    bridge.run(
        &bus,
        || stop.load(std::sync::atomic::Ordering::Relaxed),
        every,
        args.stats_file.as_deref(),
    )?;
    Ok(())
}
