//! `velofcn profile`: subscribes to the last topic (`velofcn/tracks`) and reports latency per
//! stage, per transport gap and end to end, frames seen and dropped, and CPU per process.

use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use anyhow::Result;
use velofcn_config::PipelineConfig;
use velofcn_ipc::{Bus, ObjectSubscriber, TopicQos, Waiter};
use velofcn_msgs::{FrameHeader, Tracks, topics};
use velofcn_trace::{LatencyRecorder, LatencyReport, monotonic_ns};

/// Report the pipeline's latencies.
#[derive(Debug, Clone, clap::Args)]
pub struct Args {
    /// Pipeline config (for the prefix and QoS).
    #[arg(long, default_value = "config/pipeline.toml")]
    pub config: PathBuf,
    /// Service-name prefix (overrides `ipc.prefix`).
    #[arg(long)]
    pub prefix: Option<String>,
    /// Seconds between periodic reports (0: only at exit).
    #[arg(long, default_value_t = 5.0)]
    pub interval: f64,
    /// Stop after this many frames (0: until Ctrl-C).
    #[arg(long, default_value_t = 0)]
    pub frames: u64,
    /// Stop after this many seconds (0: until Ctrl-C).
    #[arg(long, default_value_t = 0.0)]
    pub duration: f64,
    /// Write the final report as JSON here.
    #[arg(long)]
    pub json: Option<PathBuf>,
}

/// Receives frames of the tracks topic until `stop`, `frames` or `duration`; calls `each`
/// for every frame and `periodic` every `interval` seconds.
#[allow(clippy::too_many_arguments)]
pub fn consume(
    bus: &Bus,
    qos: &TopicQos,
    stop: &AtomicBool,
    frames: u64,
    duration: Duration,
    interval: Duration,
    mut each: impl FnMut(&FrameHeader, &Tracks),
    mut periodic: impl FnMut(),
) -> Result<()> {
    let mut sub = ObjectSubscriber::<Tracks>::new(bus, topics::TRACKS, qos)?;
    let waiter = Waiter::new()?;
    let mut woke = [false];
    let (t0, mut last) = (Instant::now(), Instant::now());
    let mut n = 0u64;
    while !stop.load(Ordering::SeqCst)
        && (duration.is_zero() || t0.elapsed() < duration)
        && (frames == 0 || n < frames)
    {
        waiter.wait_into(&[&sub], Duration::from_millis(100), &mut woke)?;
        while let Some(s) = sub.receive()? {
            each(s.header(), s.payload());
            n += 1;
        }
        if !interval.is_zero() && last.elapsed() >= interval {
            periodic();
            last = Instant::now();
        }
    }
    Ok(())
}

/// Prints the report, and writes it as JSON when asked.
pub fn finish(report: &LatencyReport, json: Option<&PathBuf>) -> Result<()> {
    println!("{report}");
    if let Some(p) = json {
        std::fs::write(p, serde_json::to_string_pretty(report)?)?;
        eprintln!("report written to {}", p.display());
    }
    Ok(())
}

/// `velofcn profile`.
pub fn run(a: Args) -> Result<()> {
    let stop = velofcn_trace::stop_flag()?;
    let (mut c, _) = PipelineConfig::find_and_load(&a.config)?;
    if let Some(p) = &a.prefix {
        c.ipc.prefix = p.clone();
    }
    let bus = Bus::new("velofcn_profile", &c.ipc.prefix)?;
    let rec = std::cell::RefCell::new(LatencyRecorder::new());
    consume(
        &bus,
        &c.ipc.tracks,
        &stop,
        a.frames,
        Duration::from_secs_f64(a.duration.max(0.0)),
        Duration::from_secs_f64(a.interval.max(0.0)),
        |h, _| rec.borrow_mut().record(h, monotonic_ns()),
        || println!("{}", rec.borrow().report()),
    )?;
    finish(&rec.borrow().report(), a.json.as_ref())
}
