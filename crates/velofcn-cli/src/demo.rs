//! `velofcn demo [--frames N]`: runs the three-process pipeline on simulated scans for N frames,
//! prints the detections as they arrive, and ends with the latency table.

use std::path::PathBuf;
use std::sync::atomic::Ordering;
use std::time::Duration;

use anyhow::Result;
use velofcn_config::{Overrides, PipelineConfig};
use velofcn_ipc::{Bus, ObjectSubscriber, Waiter};
use velofcn_msgs::{Detections, topics};
use velofcn_trace::{LatencyRecorder, monotonic_ns};

use crate::launch::{Args as LaunchArgs, Launcher};

/// Run the pipeline on simulated scans and print what it detects.
#[derive(Debug, Clone, clap::Args)]
pub struct Args {
    /// Frames to run.
    #[arg(long, default_value_t = 50)]
    pub frames: u64,
    /// Pipeline config.
    #[arg(long, default_value = "config/pipeline.toml")]
    pub config: PathBuf,
    /// Ingest rate in Hz (0: as fast as possible; default: the config's).
    #[arg(long)]
    pub rate: Option<f64>,
    /// Write the latency report as JSON here.
    #[arg(long)]
    pub json: Option<PathBuf>,
    /// The iceoryx2 service-name prefix of the run's topics (`PREFIX` + `velofcn/...`), so that a consumer
    /// (`velofcn profile --prefix`, the C, C++ or Python examples) can attach to it [default:
    /// `velofcn_demo_PID/`, unique to the run].
    #[arg(long)]
    pub prefix: Option<String>,
}

/// `velofcn demo`.
pub fn run(a: Args) -> Result<()> {
    let stop = velofcn_trace::stop_flag()?;
    let prefix = a
        .prefix
        .clone()
        .unwrap_or_else(|| format!("velofcn_demo_{}/", std::process::id()));
    let la = LaunchArgs {
        config: a.config.clone(),
        overrides: Overrides {
            prefix: Some(prefix.clone()),
            frames: Some(a.frames),
            rate: a.rate,
            ..Overrides::default()
        },
        bin_dir: None,
    };
    let (cfg, found) = PipelineConfig::find_and_load(&a.config)?;
    eprintln!(
        "config {} (from the {}), model {}, service prefix {prefix:?}",
        found.path.display(),
        found.from,
        cfg.model.path.display()
    );
    // Subscribe before the pipeline starts so that frame 0 is seen.
    let bus = Bus::new("velofcn_demo", &prefix)?;
    let mut sub =
        ObjectSubscriber::<Detections>::new(&bus, topics::DETECTIONS, &cfg.ipc.detections)?;
    let mut launcher = Launcher::start(&la)?;
    let rate = launcher.config().source.rate_hz;
    let budget = Duration::from_secs_f64(
        if rate > 0.0 {
            a.frames as f64 / rate
        } else {
            a.frames as f64
        } + 60.0,
    );
    let t0 = std::time::Instant::now();
    let waiter = Waiter::new()?;
    let mut woke = [false];
    let mut rec = LatencyRecorder::new();
    let mut last_seq = None;
    println!(
        "{:>5} {:>4}  detections (x y z m, l w h m, yaw rad, score)",
        "frame", "n"
    );
    'run: while !stop.load(Ordering::SeqCst) && t0.elapsed() < budget {
        waiter.wait_into(&[&sub], Duration::from_millis(100), &mut woke)?;
        while let Some(s) = sub.receive()? {
            let (h, d) = (s.header(), s.payload());
            rec.record(h, monotonic_ns());
            let mut line = format!("{:>5} {:>4} ", h.seq, d.as_slice().len());
            for b in d.as_slice().iter().take(4) {
                line.push_str(&format!(
                    " [{:.1} {:.1} {:.1}, {:.1} {:.1} {:.1}, {:.2}, {:.2}]",
                    b.x, b.y, b.z, b.length, b.width, b.height, b.yaw, b.score
                ));
            }
            if d.as_slice().len() > 4 {
                line.push_str(" ...");
            }
            println!("{line}");
            last_seq = Some(h.seq);
            if h.seq + 1 >= a.frames {
                break 'run;
            }
        }
        if !launcher.poll()? && last_seq.is_some_and(|s| s + 1 >= a.frames) {
            break;
        }
    }
    launcher.stop();
    println!();
    crate::profile::finish(&rec.report(), a.json.as_ref())
}
