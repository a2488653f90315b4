//! `velofcn decode`: Velodyne packets (a pcap capture or a live UDP port) to KITTI-style `.bin` scans.

use std::io::Write;
use std::path::PathBuf;
use std::time::Duration;

use anyhow::{Context, bail};
use clap::ValueEnum;
use indicatif::{ProgressBar, ProgressStyle};
use velofcn_velodyne::{
    Calibration, DecoderConfig, Pace, PcapSource, ReturnMode, Scan, ScanSource, UdpSource,
};

/// Decode Velodyne packets into one KITTI `.bin` per scan (float32 x y z reflectance; x forward, y left, z up, m).
///
/// Fails when the packets' model (from their factory bytes) has another laser count than the calibration, and
/// when no scan is written.
#[derive(clap::Args, Debug)]
#[command(
    after_help = "Examples:\n  velofcn decode --source pcap:drive.pcap --calib VLP16db.yaml --out scans/\n  \
velofcn decode --source udp://0.0.0.0:2368 --calib 64e_s3.xml --out live/ --max-scans 100"
)]
pub struct Args {
    /// Where packets come from: `pcap:FILE` (a capture) or `udp://ADDR:PORT` (a live sensor; port 2368 by
    /// default, e.g. `udp://0.0.0.0:2368`).
    #[arg(long)]
    pub source: String,
    /// Calibration: ros-drivers YAML (`*.yaml`) or Velodyne db.xml (`*.xml`, HDL-64E).
    #[arg(long)]
    pub calib: PathBuf,
    /// Output folder; scans are written as 000000.bin, 000001.bin, ...
    #[arg(long)]
    pub out: PathBuf,
    /// pcap replay speed: `max` (as fast as possible) or `recorded` (the capture's own pace).
    #[arg(long, value_enum, default_value_t = PaceArg::Max)]
    pub pace: PaceArg,
    /// Write only full turns (skip the partial first and last scan of a capture).
    #[arg(long)]
    pub full_only: bool,
    /// Stop after this many scans written.
    #[arg(long)]
    pub max_scans: Option<u64>,
    /// UDP only: stop when no datagram arrives for this many seconds.
    #[arg(long, default_value_t = 5.0)]
    pub idle_timeout: f64,
    /// Drop points nearer than this (m).
    #[arg(long, default_value_t = 0.0)]
    pub min_range: f32,
    /// Drop points farther than this (m).
    #[arg(long, default_value_t = 250.0)]
    pub max_range: f32,
    /// Return mode of HDL-64E packets (their status bytes do not carry it).
    #[arg(long, value_enum, default_value_t = ModeArg::Strongest)]
    pub hdl64_return_mode: ModeArg,
}

/// Replay speed.
#[derive(Clone, Copy, Debug, ValueEnum)]
pub enum PaceArg {
    /// As fast as possible.
    Max,
    /// At the recorded pace.
    Recorded,
}

/// Return mode.
#[derive(Clone, Copy, Debug, ValueEnum)]
pub enum ModeArg {
    /// Strongest return.
    Strongest,
    /// Last return.
    Last,
    /// Both returns.
    Dual,
}

/// Writes `scan` as KITTI float32 records (x, y, z, reflectance in 0..1) into `buf` and then `path`.
fn write_bin(scan: &Scan, path: &std::path::Path, buf: &mut Vec<u8>) -> anyhow::Result<()> {
    buf.clear();
    for p in &scan.points {
        for v in [p.x, p.y, p.z, (p.intensity / 255.0).clamp(0.0, 1.0)] {
            buf.extend_from_slice(&v.to_le_bytes());
        }
    }
    let mut f =
        std::fs::File::create(path).with_context(|| format!("create {}", path.display()))?;
    f.write_all(buf)
        .with_context(|| format!("write {}", path.display()))?;
    Ok(())
}

/// Runs the subcommand.
pub fn run(args: Args) -> anyhow::Result<()> {
    let calib = Calibration::load(&args.calib)?;
    let config = DecoderConfig {
        min_range: args.min_range,
        max_range: args.max_range,
        hdl64_return_mode: match args.hdl64_return_mode {
            ModeArg::Strongest => ReturnMode::Strongest,
            ModeArg::Last => ReturnMode::Last,
            ModeArg::Dual => ReturnMode::Dual,
        },
        ..DecoderConfig::default()
    };
    std::fs::create_dir_all(&args.out).with_context(|| format!("create {}", args.out.display()))?;
    if let Some(file) = args.source.strip_prefix("pcap:") {
        let pace = match args.pace {
            PaceArg::Max => Pace::Max,
            PaceArg::Recorded => Pace::Recorded,
        };
        let len = std::fs::metadata(file)
            .with_context(|| format!("stat {file}"))?
            .len();
        let bar = ProgressBar::new(len);
        bar.set_style(
            ProgressStyle::with_template(
                "{bar:40} {bytes}/{total_bytes} {msg} [{elapsed_precise}]",
            )
            .map_err(|e| anyhow::anyhow!("{e}"))?,
        );
        let source = PcapSource::with_config(
            file,
            &calib,
            pace,
            config,
            Some(velofcn_velodyne::DATA_PORT),
        )?;
        pump(source, &args, bar, |s: &PcapSource| Some(s.bytes_read()))
    } else if let Some(addr) = args.source.strip_prefix("udp://") {
        let addr = if addr.contains(':') {
            addr.to_string()
        } else {
            format!("{addr}:{}", velofcn_velodyne::DATA_PORT)
        };
        let mut udp = UdpSource::with_config(addr.as_str(), &calib, config)?;
        udp.set_timeout(Some(Duration::from_secs_f64(args.idle_timeout.max(0.001))))?;
        eprintln!("listening on {}", udp.local_addr());
        let bar = ProgressBar::new_spinner();
        pump(udp, &args, bar, |_: &UdpSource| None)
    } else {
        bail!(
            "--source must be pcap:FILE or udp://ADDR:PORT, got `{}`",
            args.source
        );
    }
}

/// Drains `source` into `.bin` files, showing progress (`position` gives the bar's position, if any).
fn pump<S: ScanSource>(
    mut source: S,
    args: &Args,
    bar: ProgressBar,
    position: impl Fn(&S) -> Option<u64>,
) -> anyhow::Result<()> {
    let mut written = 0u64;
    let mut buf = Vec::new();
    let what = || {
        format!(
            "decoding {} with the calibration {}",
            args.source,
            args.calib.display()
        )
    };
    while let Some(scan) = source.next_scan().with_context(what)? {
        if !args.full_only || scan.full {
            let path = args.out.join(format!("{written:06}.bin"));
            write_bin(&scan, &path, &mut buf)?;
            written += 1;
        }
        source.recycle(scan);
        let s = source.stats();
        bar.set_message(format!(
            "{written} scans, {} packets, {} skipped",
            s.data_packets,
            s.skipped()
        ));
        match position(&source) {
            Some(p) => bar.set_position(p),
            None => bar.tick(),
        }
        if args.max_scans.is_some_and(|m| written >= m) {
            break;
        }
    }
    bar.finish();
    let s = source.stats();
    eprintln!(
        "{written} scans written to {}; {} data packets, {} position packets ({} with GPS NMEA), {} points; skipped: {} truncated, {} foreign, {} bad header, {} unsupported model, {} calibration mismatch",
        args.out.display(),
        s.data_packets,
        s.position_packets,
        s.nmea_sentences,
        s.points,
        s.truncated,
        s.foreign,
        s.bad_header,
        s.unsupported_model,
        s.calibration_mismatch
    );
    if s.data_packets == 0 && s.unsupported_model > 0 {
        bail!(
            "no packet decoded: the capture holds an unsupported model (VLS-128 or unknown product id)"
        );
    }
    if written == 0 {
        bail!(
            "{}: no scan written ({} data packets decoded of {} frames)",
            what(),
            s.data_packets,
            s.frames
        );
    }
    Ok(())
}
