//! `velofcn-bridge-tap`: a Zenoh subscriber of the bridge's keys, for tests and the latency
//! benchmark. It connects as a client to `--endpoint` (loopback by default; multicast scouting
//! off), prints each message as a JSON line with `--print`, and at the end one summary line:
//! frames, sequence gaps, and the latency from detect's publish (`frame.stamps.detect.end_ns`) and
//! from the sensor stamp to receipt, p50 / p99 / max in ms (one CLOCK_MONOTONIC: the same host).
//!
//! `velofcn-bridge-tap --endpoint tcp/127.0.0.1:7447 --prefix P --frames 300 [--tracks] [--print]`

use std::sync::mpsc;
use std::time::{Duration, Instant};

use anyhow::{Context, Result, bail};
use clap::Parser;
use hdrhistogram::Histogram;
use velofcn_bridge::session::{SessionSpec, key_name};
use velofcn_bridge::wire::{DetectionsMsg, WIRE_SCHEMA};
use velofcn_trace::monotonic_ns;
use zenoh::Wait;

/// Subscribe to a velofcn bridge over Zenoh and measure its latency.
#[derive(Debug, Parser)]
struct Args {
    /// The bridge's (or a router's) endpoint.
    #[arg(long, default_value = "tcp/127.0.0.1:7447")]
    endpoint: String,
    /// Be a peer listening on this endpoint instead of a client of --endpoint (for a bridge whose
    /// `[bridge] connect` names it).
    #[arg(long)]
    listen: Option<String>,
    /// The pipeline's service prefix (`[ipc] prefix` / `--prefix`).
    #[arg(long, default_value = "")]
    prefix: String,
    /// Stop after N detections messages (0: until the timeout).
    #[arg(long, default_value_t = 0)]
    frames: u64,
    /// Give up after S seconds (exit status 1 if fewer than --frames came).
    #[arg(long, default_value_t = 60.0)]
    timeout: f64,
    /// Also subscribe to the tracks (printed with --print; not counted as frames).
    #[arg(long)]
    tracks: bool,
    /// Also subscribe to the points.
    #[arg(long)]
    points: bool,
    /// Print each message: {"key": ..., "received_ns": ..., "message": {...}}.
    #[arg(long)]
    print: bool,
}

fn ms(h: &Histogram<u64>, q: f64) -> f64 {
    h.value_at_quantile(q) as f64 / 1e3
}

fn main() -> Result<()> {
    let a = Args::parse();
    let deadline = Instant::now() + Duration::from_secs_f64(a.timeout.max(0.0));
    let spec = match &a.listen {
        None => SessionSpec::client_of(&a.endpoint),
        Some(l) => SessionSpec {
            mode: velofcn_config::ZenohMode::Peer,
            listen: vec![l.clone()],
            connect: Vec::new(),
            multicast_scouting: false,
            gossip: false,
        },
    };
    let via = a.listen.as_ref().map_or(&a.endpoint, |l| l);
    // The bridge may not be listening yet: retry until the deadline.
    let session = loop {
        match spec.open() {
            Ok(s) => break s,
            Err(e) if Instant::now() >= deadline => return Err(e.into()),
            Err(_) => std::thread::sleep(Duration::from_millis(200)),
        }
    };
    let (tx, rx) = mpsc::channel::<(u64, String, Vec<u8>)>();
    let mut leaves = vec!["detections"];
    leaves.extend(a.tracks.then_some("tracks"));
    leaves.extend(a.points.then_some("points"));
    let mut subs = Vec::new();
    for leaf in leaves {
        let key = key_name(&a.prefix, leaf);
        let tx = tx.clone();
        let sub = session
            .declare_subscriber(key.clone())
            .callback(move |s| {
                // Stamped on receipt, in Zenoh's thread, before any queue.
                let now = monotonic_ns();
                let _ = tx.send((now, leaf.to_string(), s.payload().to_bytes().into_owned()));
            })
            .wait()
            .map_err(|e| anyhow::anyhow!("subscribing to {key}: {e}"))?;
        subs.push(sub);
    }
    // A peer connects nowhere: the bridge connects to it.
    eprintln!(
        "velofcn-bridge-tap: subscribed to {} via {via}",
        key_name(&a.prefix, "*")
    );
    if a.print {
        println!("{{\"ready\":true}}");
    }
    let mut detect_hist = Histogram::<u64>::new_with_bounds(1, 60_000_000, 3)?;
    let mut sensor_hist = detect_hist.clone();
    let (mut frames, mut gaps, mut last_seq) = (0u64, 0u64, None::<u64>);
    while a.frames == 0 || frames < a.frames {
        let left = deadline.saturating_duration_since(Instant::now());
        if left.is_zero() {
            break;
        }
        let Ok((received_ns, key, bytes)) = rx.recv_timeout(left.min(Duration::from_millis(200)))
        else {
            continue;
        };
        if a.print {
            let text = String::from_utf8_lossy(&bytes);
            println!("{{\"key\":\"{key}\",\"received_ns\":{received_ns},\"message\":{text}}}");
        }
        if key != "detections" {
            continue;
        }
        let m: DetectionsMsg = serde_json::from_slice(&bytes).context("a malformed message")?;
        if m.schema != WIRE_SCHEMA {
            eprintln!("skipping a message of schema {}", m.schema);
            continue;
        }
        let f = m.frame;
        match last_seq {
            Some(l) if f.seq > l => gaps += f.seq - l - 1,
            _ => {}
        }
        last_seq = Some(f.seq);
        frames += 1;
        let us =
            |from: u64| (from != 0 && received_ns >= from).then(|| (received_ns - from) / 1000);
        if let Some(v) = us(f.stamps.detect.end_ns) {
            detect_hist.saturating_record(v.max(1));
        }
        if let Some(v) = us(f.sensor_stamp_ns) {
            sensor_hist.saturating_record(v.max(1));
        }
    }
    drop(subs);
    let summary = serde_json::json!({ "summary": {
        "frames": frames,
        "gaps": gaps,
        "detect_to_receipt_ms": { "p50": ms(&detect_hist, 0.5), "p99": ms(&detect_hist, 0.99), "max": detect_hist.max() as f64 / 1e3 },
        "sensor_to_receipt_ms": { "p50": ms(&sensor_hist, 0.5), "p99": ms(&sensor_hist, 0.99), "max": sensor_hist.max() as f64 / 1e3 },
    }});
    println!("{summary}");
    if a.frames > 0 && frames < a.frames {
        bail!("timeout: {frames} of {} frames", a.frames);
    }
    Ok(())
}
