//! The pipeline's TOML config (`config/pipeline.toml`); unknown keys are rejected.

use std::path::{Path, PathBuf};

use serde::Deserialize;
use velofcn_detect::{DetectConfig, TrackerConfig};
use velofcn_geom::ProjectorConfig;
use velofcn_ipc::TopicQos;

/// Where ingest reads scans.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize, Default)]
#[serde(rename_all = "lowercase")]
pub enum SourceKind {
    /// The simulator as a 10 Hz sequence stream.
    #[default]
    Sim,
    /// A KITTI tree (`velodyne/*.bin`), replayed in order.
    Kitti,
    /// A pcap capture of Velodyne packets (`pcap`, `calib`, `pace`).
    Pcap,
    /// A live Velodyne sensor on a UDP socket (`udp`, `calib`).
    Udp,
}

/// Replay speed of a pcap source.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize, Default)]
#[serde(rename_all = "lowercase")]
pub enum PcapPace {
    /// The capture's own record timestamps.
    #[default]
    Recorded,
    /// As fast as decoding and projection go.
    Max,
}

/// `[source]`
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SourceConfig {
    /// `sim`, `kitti`, `pcap` or `udp`.
    pub kind: SourceKind,
    /// KITTI tree root (for `kitti`).
    pub kitti_dir: Option<PathBuf>,
    /// Velodyne capture (for `pcap`).
    pub pcap: Option<PathBuf>,
    /// Address the UDP socket binds (for `udp`; the sensor sends to port 2368).
    pub udp: String,
    /// Velodyne calibration, ros-drivers YAML or db.xml (for `pcap` and `udp`).
    pub calib: Option<PathBuf>,
    /// Replay speed of a `pcap` source (`rate_hz` does not apply to `pcap` and `udp`: the
    /// capture or the sensor sets the pace).
    pub pace: PcapPace,
    /// Simulator seed and sequence index.
    pub seed: u64,
    /// Simulator sequence.
    pub sequence: u64,
    /// Frames per second; 0 runs as fast as possible.
    pub rate_hz: f64,
    /// Frames to publish; 0 runs until stopped.
    pub frames: u64,
    /// Replay a KITTI tree again from its start after its last frame.
    pub repeat: bool,
}

impl Default for SourceConfig {
    fn default() -> Self {
        Self {
            kind: SourceKind::Sim,
            kitti_dir: None,
            pcap: None,
            udp: "0.0.0.0:2368".into(),
            calib: None,
            pace: PcapPace::Recorded,
            seed: 7,
            sequence: 0,
            rate_hz: 10.0,
            frames: 0,
            repeat: true,
        }
    }
}

impl SourceConfig {
    /// Applies a `--source` spec: `pcap:FILE` or `udp://ADDR:PORT`.
    pub fn apply_spec(&mut self, spec: &str) -> Result<(), String> {
        if let Some(file) = spec.strip_prefix("pcap:") {
            if file.is_empty() {
                return Err(format!("--source {spec}: no file after pcap:"));
            }
            self.kind = SourceKind::Pcap;
            self.pcap = Some(PathBuf::from(file));
        } else if let Some(addr) = spec.strip_prefix("udp://") {
            if addr.parse::<std::net::SocketAddr>().is_err() {
                return Err(format!(
                    "--source {spec}: want udp://ADDR:PORT, e.g. udp://0.0.0.0:2368"
                ));
            }
            self.kind = SourceKind::Udp;
            self.udp = addr.into();
        } else {
            return Err(format!(
                "--source {spec}: want pcap:FILE or udp://ADDR:PORT"
            ));
        }
        Ok(())
    }
}

/// `[model]`
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ModelConfig {
    /// Weights (safetensors). When the file does not exist, infer uses freshly initialised
    /// weights from `seed` and logs a warning saying so.
    pub path: PathBuf,
    /// Seed of the fallback weights.
    pub seed: u64,
}

impl Default for ModelConfig {
    fn default() -> Self {
        Self {
            path: PathBuf::from("models/velofcn-sim.safetensors"),
            seed: 1,
        }
    }
}

/// `[ipc]`: service prefix and per-topic QoS.
#[derive(Debug, Clone, PartialEq, Eq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct IpcConfig {
    /// Prefix of every service name (empty in production).
    pub prefix: String,
    /// `velofcn/point_map`.
    pub point_map: TopicQos,
    /// `velofcn/box_map`.
    pub box_map: TopicQos,
    /// `velofcn/detections`.
    pub detections: TopicQos,
    /// `velofcn/tracks`.
    pub tracks: TopicQos,
}

impl Default for IpcConfig {
    fn default() -> Self {
        let q = TopicQos::default();
        // detect holds a few point maps while it waits for the matching box map.
        Self {
            prefix: String::new(),
            point_map: TopicQos {
                buffer_size: 4,
                max_borrowed: 4,
                ..q
            },
            box_map: q,
            detections: q,
            tracks: q,
        }
    }
}

/// `[process.<name>]`: deployment of one process.
#[derive(Debug, Clone, PartialEq, Eq, Deserialize, Default)]
#[serde(deny_unknown_fields, default)]
pub struct ProcessConfig {
    /// CPUs the process is pinned to (empty: no pinning).
    pub cpus: Vec<usize>,
    /// Worker threads (infer: the FCN's GEMM threads; 0 or 1: sequential).
    pub threads: usize,
}

/// `[process]`
#[derive(Debug, Clone, PartialEq, Eq, Deserialize, Default)]
#[serde(deny_unknown_fields, default)]
pub struct Processes {
    /// ingest
    pub ingest: ProcessConfig,
    /// infer
    pub infer: ProcessConfig,
    /// detect
    pub detect: ProcessConfig,
}

/// What the launcher does when a process dies.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize, Default)]
#[serde(rename_all = "kebab-case")]
pub enum RestartPolicy {
    /// Restart it (up to `max_restarts`).
    #[default]
    Always,
    /// Report it and stop the pipeline.
    Never,
}

/// `[launch]`
#[derive(Debug, Clone, PartialEq, Eq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct LaunchConfig {
    /// Restart policy.
    pub restart: RestartPolicy,
    /// Restarts per process before giving up.
    pub max_restarts: u32,
    /// Pause before a restart, milliseconds.
    pub restart_delay_ms: u64,
    /// How long a stop waits for a process after SIGINT before SIGKILL, milliseconds.
    pub stop_timeout_ms: u64,
}

impl Default for LaunchConfig {
    fn default() -> Self {
        Self {
            restart: RestartPolicy::Always,
            max_restarts: 10,
            restart_delay_ms: 200,
            stop_timeout_ms: 3000,
        }
    }
}

/// `[tracing]`
#[derive(Debug, Clone, PartialEq, Eq, Deserialize, Default)]
#[serde(deny_unknown_fields, default)]
pub struct TracingConfig {
    /// Directory for one Chrome/Perfetto trace per process (none: no trace).
    pub chrome_dir: Option<PathBuf>,
}

/// The whole pipeline config.
#[derive(Debug, Clone, PartialEq, Deserialize, Default)]
#[serde(deny_unknown_fields, default)]
pub struct PipelineConfig {
    /// Scan source and pacing.
    pub source: SourceConfig,
    /// Front-view projection (eq. 1).
    pub projection: ProjectorConfig,
    /// FCN weights.
    pub model: ModelConfig,
    /// Candidate decoding and NMS.
    pub detect: DetectConfig,
    /// Tracker.
    pub tracker: TrackerConfig,
    /// Topics.
    pub ipc: IpcConfig,
    /// Per-process deployment.
    pub process: Processes,
    /// Launcher behaviour.
    pub launch: LaunchConfig,
    /// Tracing.
    pub tracing: TracingConfig,
}

/// A config that could not be loaded.
#[derive(Debug, thiserror::Error)]
pub enum ConfigError {
    /// The file could not be read.
    #[error("{path}: {source}")]
    Read {
        /// The file.
        path: PathBuf,
        /// The OS error.
        source: std::io::Error,
    },
    /// The TOML is malformed, has an unknown key or a wrong type (the message names the key
    /// and the line).
    #[error("{path}: {message}")]
    Parse {
        /// The file.
        path: PathBuf,
        /// toml's message.
        message: String,
    },
}

impl PipelineConfig {
    /// Reads and parses `path`.
    pub fn load(path: &Path) -> Result<Self, ConfigError> {
        let text = std::fs::read_to_string(path).map_err(|source| ConfigError::Read {
            path: path.into(),
            source,
        })?;
        Self::parse(&text).map_err(|message| ConfigError::Parse {
            path: path.into(),
            message,
        })
    }

    /// Parses TOML text.
    pub fn parse(text: &str) -> Result<Self, String> {
        toml::from_str(text).map_err(|e| e.to_string())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn shipped_config_parses() {
        let path = concat!(env!("CARGO_MANIFEST_DIR"), "/../../config/pipeline.toml");
        let c = PipelineConfig::load(Path::new(path)).unwrap();
        assert_eq!(c.projection.rows, 64);
        assert_eq!(c.source.rate_hz, 10.0);
        assert_eq!(c.detect, DetectConfig::pipeline());
    }

    #[test]
    fn unknown_key_is_rejected_by_name() {
        let e = PipelineConfig::parse("[source]\nrate = 5\n").unwrap_err();
        assert!(e.contains("rate"), "{e}");
        let e = PipelineConfig::parse("[ipc.box_map]\nbuffer = 5\n").unwrap_err();
        assert!(e.contains("buffer"), "{e}");
    }

    #[test]
    fn velodyne_sources_parse_from_toml_and_from_specs() {
        let c = PipelineConfig::parse(
            "[source]\nkind = \"pcap\"\npcap = \"a.pcap\"\ncalib = \"c.yaml\"\npace = \"max\"\n",
        )
        .unwrap();
        assert_eq!(c.source.kind, SourceKind::Pcap);
        assert_eq!(c.source.pcap.as_deref(), Some(Path::new("a.pcap")));
        assert_eq!(c.source.calib.as_deref(), Some(Path::new("c.yaml")));
        assert_eq!(c.source.pace, PcapPace::Max);
        assert!(PipelineConfig::parse("[source]\npace = \"fast\"\n").is_err());

        let mut s = SourceConfig::default();
        s.apply_spec("udp://127.0.0.1:2369").unwrap();
        assert_eq!(
            (s.kind, s.udp.as_str()),
            (SourceKind::Udp, "127.0.0.1:2369")
        );
        s.apply_spec("pcap:/x/y.pcap").unwrap();
        assert_eq!(s.kind, SourceKind::Pcap);
        assert_eq!(s.pcap.as_deref(), Some(Path::new("/x/y.pcap")));
        for bad in [
            "udp://nohost",
            "udp://1.2.3.4",
            "pcap:",
            "tcp://1.2.3.4:5",
            "x.pcap",
        ] {
            assert!(s.apply_spec(bad).is_err(), "{bad}");
        }
    }

    #[test]
    fn empty_config_is_the_default() {
        assert_eq!(
            PipelineConfig::parse("").unwrap(),
            PipelineConfig::default()
        );
    }
}
