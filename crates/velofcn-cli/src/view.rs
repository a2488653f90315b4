//! `velofcn view`: the live view of a running pipeline over the Foxglove WebSocket protocol.

use std::net::SocketAddr;
use std::path::PathBuf;
use std::time::{Duration, Instant};

use anyhow::Result;
use velofcn_foxglove::LiveView;

use crate::foxglove_tap::{FrameTap, Until, clock_now, load_config};

/// Serve a running pipeline live to Foxglove over its WebSocket protocol.
///
/// Starts the Foxglove SDK's WebSocket server on ADDR (subprotocol `foxglove.sdk.v1`), subscribes to the
/// point map, detections and tracks topics of a running pipeline, joins them by sequence number and sends
/// each frame on the channels that `velofcn record` writes: `/velofcn/points`, `/velofcn/detections`,
/// `/velofcn/tracks`, `/tf`, `/velofcn/latency`. In Foxglove: Open connection, Foxglove WebSocket, the URL
/// printed, then import the layout `docs/foxglove-layout.json` (see `docs/foxglove.md`).
///
/// The server binds 127.0.0.1 by default, reachable from this host only; give another address (for example
/// `0.0.0.0:8765`) to serve the network. Frames nobody subscribed to are not encoded. Ctrl-C stops.
#[derive(Debug, Clone, clap::Args)]
#[command(
    after_help = "Example:\n  velofcn demo --prefix demo/ --frames 3000 &\n  \
velofcn view --prefix demo/          (then open ws://127.0.0.1:8765 in Foxglove)"
)]
pub struct Args {
    /// Address to serve on (port 0: any free port, printed).
    #[arg(long, default_value = "127.0.0.1:8765")]
    pub addr: SocketAddr,
    /// Service-name prefix of the pipeline (overrides the config's `ipc.prefix`).
    #[arg(long)]
    pub prefix: Option<String>,
    /// Pipeline config (for the prefix and the topics' QoS).
    #[arg(long, default_value = "config/pipeline.toml")]
    pub config: PathBuf,
    /// Stop after this many frames (0: until Ctrl-C or --duration).
    #[arg(long, default_value_t = 0)]
    pub frames: u64,
    /// Stop after this many seconds (0: no limit).
    #[arg(long, default_value_t = 0.0)]
    pub duration: f64,
    /// Seconds between status lines on stderr (0: none).
    #[arg(long, default_value_t = 10.0)]
    pub interval: f64,
}

/// `velofcn view`.
pub fn run(a: Args) -> Result<()> {
    let stop = velofcn_trace::stop_flag()?;
    let c = load_config(&a.config, a.prefix.as_deref())?;
    let mut view = LiveView::start(a.addr)?;
    let mut tap = FrameTap::new(&c, "velofcn_view")?;
    // One line on stdout, for a person to open and for scripts to read the port from.
    println!("serving {}", view.url());
    eprintln!(
        "Foxglove: Open connection > Foxglove WebSocket > {} (pipeline prefix {:?}; Ctrl-C stops)",
        view.url(),
        c.ipc.prefix
    );
    let clock = clock_now();
    let until = Until::starting_now(&stop, a.frames, a.duration);
    let interval = Duration::from_secs_f64(a.interval.max(0.0));
    let mut last = Instant::now();
    let mut sent = 0u64;
    while !until.done(sent) {
        sent += tap.poll(Duration::from_millis(100), |f| view.send(f, &clock))?;
        if !interval.is_zero() && last.elapsed() >= interval {
            eprintln!(
                "{sent} frames, {} clients, {} incomplete frames skipped",
                view.clients(),
                tap.incomplete()
            );
            last = Instant::now();
        }
    }
    eprintln!("stopping after {sent} frames");
    view.stop();
    Ok(())
}
