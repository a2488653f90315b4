//! Transport benchmark: one-way latency of a payload between two processes, iceoryx2 zero-copy
//! against a copy through a Unix stream socket, measured in the same run.
//!
//! `velofcn-transport-bench [--iters N] [--period-us P] [--mode wait|spin|both] [--json FILE]`
//! (`--help` explains each flag).
//!
//! The parent fills each payload (in the loaned sample for iceoryx2, in a local buffer for the
//! socket), stamps CLOCK_MONOTONIC, and hands it over; the child (this binary, re-executed)
//! receives it, checks the first and last element, and records `now - stamp`. Sizes: 256 KiB
//! and 3 MiB.
//!
//! Two receive modes, the same for both transports so that the comparison stays fair:
//! - `wait`: the child sleeps until woken (iceoryx2 WaitSet / blocking `read`), as the pipeline's
//!   services do. The figure includes the kernel's wake-up of a sleeping process, which on a
//!   virtual machine with idle cores is tens of microseconds and has a long tail.
//! - `spin`: the child polls (`receive` in a loop / a non-blocking socket), which isolates the
//!   transport itself from the scheduler. The pipeline never spins; this mode is for measuring.

use std::io::{BufRead, BufReader, Read, Write};
use std::os::unix::net::{UnixListener, UnixStream};
use std::process::{Command, Stdio};
use std::time::Duration;

use anyhow::{Context, Result, bail};
use clap::{Parser, ValueEnum};
use hdrhistogram::Histogram;
use velofcn_ipc::{Bus, MapPublisher, MapSubscriber, TopicQos, Waiter};
use velofcn_msgs::FrameHeader;
use velofcn_trace::monotonic_ns;

const SIZES: [usize; 2] = [256 * 1024, 3 * 1024 * 1024];
const TOPIC: &str = "bench/transport";
const STOP: u64 = u64::MAX;

/// One-way latency of a 256 KiB and a 3 MiB payload between two processes: iceoryx2 zero-copy shared
/// memory against a copy through a Unix stream socket, measured in the same run.
///
/// Prints p50, p99 and max in microseconds per receive mode, payload size and transport, and the ratio of
/// the socket's latency to iceoryx2's. The receiving process is this binary, re-executed.
#[derive(Parser)]
#[command(name = "velofcn-transport-bench", version)]
struct Cli {
    /// Payloads sent per transport, size and mode.
    #[arg(long, value_name = "N", default_value_t = 300)]
    iters: u64,
    /// Pause between two sends, microseconds.
    #[arg(long, value_name = "P", default_value_t = 3000)]
    period_us: u64,
    /// How the receiver waits: `wait` sleeps until woken (as the pipeline's services do; includes the
    /// kernel's wake-up), `spin` polls (the transport alone), `both` runs the two in turn.
    #[arg(long, value_enum, default_value_t = Mode::Both)]
    mode: Mode,
    /// Also writes the results as JSON to this file.
    #[arg(long, value_name = "FILE")]
    json: Option<std::path::PathBuf>,
    /// Internal: run as the receiving child for transport `iox` or `uds`.
    #[arg(long, hide = true, requires_all = ["size", "target"])]
    child: Option<String>,
    /// Internal: the child's payload size in bytes.
    #[arg(long, hide = true)]
    size: Option<usize>,
    /// Internal: the child's iceoryx2 prefix or socket path.
    #[arg(long, hide = true)]
    target: Option<String>,
}

/// Receive mode.
#[derive(Clone, Copy, PartialEq, Eq, ValueEnum)]
enum Mode {
    /// Sleep until woken.
    Wait,
    /// Poll.
    Spin,
    /// `wait`, then `spin`.
    Both,
}

fn main() -> Result<()> {
    let cli = Cli::parse();
    if let Some(kind) = &cli.child {
        let size = cli.size.context("--size")?;
        let target = cli.target.as_deref().context("--target")?;
        return child(kind, size, target, cli.mode == Mode::Spin);
    }
    let iters = cli.iters;
    let period = Duration::from_micros(cli.period_us);
    let modes: &[&str] = match cli.mode {
        Mode::Both => &["wait", "spin"],
        Mode::Wait => &["wait"],
        Mode::Spin => &["spin"],
    };
    let mut rows = Vec::new();
    for &mode in modes {
        for size in SIZES {
            let iox = run_iox(size, iters, period, mode)?;
            let uds = run_uds(size, iters, period, mode)?;
            rows.push((mode, size, iox, uds));
        }
    }
    println!(
        "{:<5} {:<10} {:<10} {:>7} {:>9} {:>9} {:>9}",
        "mode", "payload", "transport", "n", "p50 us", "p99 us", "max us"
    );
    let mut json = Vec::new();
    for (mode, size, iox, uds) in &rows {
        for (name, r) in [("iceoryx2", iox), ("uds-copy", uds)] {
            println!(
                "{:<5} {:<10} {:<10} {:>7} {:>9.1} {:>9.1} {:>9.1}",
                mode,
                human(*size),
                name,
                r[0],
                r[1],
                r[2],
                r[3]
            );
        }
        println!(
            "{:<5} {:<10} ratio uds/iceoryx2: p50 {:.1}x  p99 {:.1}x",
            mode,
            human(*size),
            uds[1] / iox[1],
            uds[2] / iox[2]
        );
        json.push(serde_json_line(mode, *size, iox, uds));
    }
    if let Some(path) = &cli.json {
        std::fs::write(path, format!("[{}]\n", json.join(",")))?;
    }
    Ok(())
}

fn human(size: usize) -> String {
    if size >= 1 << 20 {
        format!("{} MiB", size >> 20)
    } else {
        format!("{} KiB", size >> 10)
    }
}

fn serde_json_line(mode: &str, size: usize, iox: &[f64; 4], uds: &[f64; 4]) -> String {
    format!(
        "{{\"mode\":\"{mode}\",\"bytes\":{size},\"iceoryx2\":{{\"n\":{},\"p50_us\":{:.2},\"p99_us\":{:.2},\"max_us\":{:.2}}},\"uds\":{{\"n\":{},\"p50_us\":{:.2},\"p99_us\":{:.2},\"max_us\":{:.2}}}}}",
        iox[0], iox[1], iox[2], iox[3], uds[0], uds[1], uds[2], uds[3]
    )
}

/// Starts the child and waits for its "ready" line; returns the child and its stdout reader.
fn spawn_child(
    kind: &str,
    size: usize,
    target: &str,
    mode: &str,
) -> Result<(std::process::Child, BufReader<std::process::ChildStdout>)> {
    let mut child = Command::new(std::env::current_exe()?)
        .args([
            "--child",
            kind,
            "--size",
            &size.to_string(),
            "--target",
            target,
            "--mode",
            mode,
        ])
        .stdout(Stdio::piped())
        .spawn()?;
    let mut out = BufReader::new(child.stdout.take().context("child stdout")?);
    let mut line = String::new();
    out.read_line(&mut line)?;
    if line.trim() != "ready" {
        bail!("child said {line:?}");
    }
    Ok((child, out))
}

fn finish(
    mut child: std::process::Child,
    mut out: BufReader<std::process::ChildStdout>,
) -> Result<[f64; 4]> {
    let mut line = String::new();
    out.read_line(&mut line)?;
    child.wait()?;
    let v: Vec<f64> = line
        .split_whitespace()
        .map(|s| s.parse())
        .collect::<Result<_, _>>()?;
    if v.len() != 4 {
        bail!("child result {line:?}");
    }
    Ok([v[0], v[1], v[2], v[3]])
}

fn run_iox(size: usize, iters: u64, period: Duration, mode: &str) -> Result<[f64; 4]> {
    let prefix = format!("velofcn_bench_{}/", std::process::id());
    let qos = TopicQos {
        max_subscribers: 1,
        max_publishers: 1,
        buffer_size: 4,
        ..TopicQos::default()
    };
    let bus = Bus::new("bench_pub", &prefix)?;
    let len = size / 4;
    let mut publisher = MapPublisher::new(&bus, TOPIC, len, &qos)?;
    let (child, out) = spawn_child("iox", size, &prefix, mode)?;
    for seq in 0..=iters {
        let seq = if seq == iters { STOP } else { seq };
        let mut loan = publisher.loan()?;
        let (h, data) = loan.parts_mut();
        data[0] = seq as f32;
        data[len - 1] = seq as f32;
        *h = FrameHeader::new(seq, 0, (len / 1024) as u32, 1024, 1);
        h.sensor_stamp_ns = monotonic_ns();
        publisher.send(loan)?;
        std::thread::sleep(period);
    }
    finish(child, out)
}

fn run_uds(size: usize, iters: u64, period: Duration, mode: &str) -> Result<[f64; 4]> {
    let path = std::env::temp_dir().join(format!("velofcn_bench_{}.sock", std::process::id()));
    let _ = std::fs::remove_file(&path);
    let listener = UnixListener::bind(&path)?;
    let (child, out) = spawn_child("uds", size, path.to_str().context("path")?, mode)?;
    let (mut stream, _) = listener.accept()?;
    let mut buf = vec![0u8; 16 + size];
    for seq in 0..=iters {
        let seq = if seq == iters { STOP } else { seq };
        let v = (seq as f32).to_le_bytes();
        buf[16..20].copy_from_slice(&v);
        buf[16 + size - 4..].copy_from_slice(&v);
        buf[0..8].copy_from_slice(&seq.to_le_bytes());
        buf[8..16].copy_from_slice(&monotonic_ns().to_le_bytes());
        stream.write_all(&buf)?;
        std::thread::sleep(period);
    }
    let r = finish(child, out);
    let _ = std::fs::remove_file(&path);
    r
}

/// `read_exact` that also works on a non-blocking socket, by retrying on `WouldBlock` (spinning).
fn read_full(stream: &mut UnixStream, buf: &mut [u8]) -> Result<()> {
    let mut at = 0;
    while at < buf.len() {
        match stream.read(&mut buf[at..]) {
            Ok(0) => bail!("socket closed after {at} of {} bytes", buf.len()),
            Ok(n) => at += n,
            Err(e) if e.kind() == std::io::ErrorKind::WouldBlock => std::hint::spin_loop(),
            Err(e) if e.kind() == std::io::ErrorKind::Interrupted => {}
            Err(e) => return Err(e.into()),
        }
    }
    Ok(())
}

fn child(kind: &str, size: usize, target: &str, spin: bool) -> Result<()> {
    let mut hist = Histogram::<u64>::new_with_bounds(1, 10_000_000_000, 3)?;
    let mut stdout = std::io::stdout();
    let record = |hist: &mut Histogram<u64>, stamp: u64| {
        hist.saturating_record(monotonic_ns().saturating_sub(stamp).max(1));
    };
    match kind {
        "iox" => {
            let qos = TopicQos {
                max_subscribers: 1,
                max_publishers: 1,
                buffer_size: 4,
                ..TopicQos::default()
            };
            let bus = Bus::new("bench_sub", target)?;
            let mut sub = MapSubscriber::new(&bus, TOPIC, 1, &qos)?;
            let waiter = Waiter::new()?;
            let mut woke = [false];
            writeln!(stdout, "ready")?;
            stdout.flush()?;
            let mut last_sample = std::time::Instant::now();
            'outer: loop {
                if spin {
                    woke[0] = last_sample.elapsed() < Duration::from_secs(5);
                } else {
                    waiter.wait_into(&[&sub], Duration::from_secs(5), &mut woke)?;
                }
                while let Some(s) = sub.receive()? {
                    let (h, d) = (s.header(), s.data());
                    let stamp = h.sensor_stamp_ns;
                    if d[0] != h.seq as f32 || d[d.len() - 1] != h.seq as f32 {
                        bail!("payload mismatch at seq {}", h.seq);
                    }
                    if h.seq == STOP {
                        break 'outer;
                    }
                    record(&mut hist, stamp);
                    last_sample = std::time::Instant::now();
                }
                if !woke[0] {
                    bail!("no sample within 5 s");
                }
            }
        }
        "uds" => {
            let mut stream = UnixStream::connect(target)?;
            stream.set_nonblocking(spin)?;
            writeln!(stdout, "ready")?;
            stdout.flush()?;
            let mut buf = vec![0u8; 16 + size];
            loop {
                read_full(&mut stream, &mut buf)?;
                let seq = u64::from_le_bytes(buf[0..8].try_into()?);
                let stamp = u64::from_le_bytes(buf[8..16].try_into()?);
                let first = f32::from_le_bytes(buf[16..20].try_into()?);
                let last = f32::from_le_bytes(buf[16 + size - 4..].try_into()?);
                if first != seq as f32 || last != seq as f32 {
                    bail!("payload mismatch at seq {seq}");
                }
                if seq == STOP {
                    break;
                }
                record(&mut hist, stamp);
            }
        }
        k => bail!("unknown child kind {k}"),
    }
    let us = |q: f64| hist.value_at_quantile(q) as f64 / 1000.0;
    writeln!(
        stdout,
        "{} {} {} {}",
        hist.len(),
        us(0.5),
        us(0.99),
        hist.max() as f64 / 1000.0
    )?;
    Ok(())
}
