//! `velofcn-config`: the pipeline's one TOML file (`config/pipeline.toml`), shared by the three
//! services and the `velofcn` command. Every table rejects unknown keys with a message naming
//! the key and its line. [`Overrides`] are the command-line flags that replace a few values, in
//! one place for the services, `launch` and `demo`; [`locate`] finds the shipped files from any
//! working folder.
#![warn(missing_docs)]

mod locate;
mod overrides;
mod validate;

use std::path::{Path, PathBuf};

use serde::Deserialize;
use velofcn_detector::{DetectConfig, TrackerConfig};
use velofcn_geom::ProjectorConfig;
use velofcn_ipc::TopicQos;

pub use locate::{Located, locate};
pub use overrides::Overrides;
pub use velofcn_source::{PcapPace, SourceConfig, SourceKind};

/// `[model]`
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ModelConfig {
    /// Weights (safetensors). A missing file is an error ([`PipelineConfig::check`]) unless
    /// `untrained` is set.
    pub path: PathBuf,
    /// The explicit opt-in to untrained weights: with `true`, a missing `path` is no error and
    /// infer initialises the network from `seed` instead (with a warning; its detections are not
    /// meaningful). Default `false`.
    pub untrained: bool,
    /// Seed of the untrained weights.
    pub seed: u64,
}

impl Default for ModelConfig {
    fn default() -> Self {
        Self {
            path: PathBuf::from("models/velofcn-sim.safetensors"),
            untrained: false,
            seed: 1,
        }
    }
}

/// How infer computes the box map (`[infer] box_head`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize, Default)]
#[serde(rename_all = "lowercase")]
pub enum BoxHead {
    /// deconv6b only at the candidate cells (the point map's valid cells whose vehicle probability is above the
    /// background's and `[detect] objectness_threshold`), deconv5b only where those read
    /// (`velofcn_fcn::SparseInferenceContext`): the cells detect decodes equal the dense map's; every other cell
    /// of the box map's 24 box and 2 front/rear planes is NaN.
    #[default]
    Sparse,
    /// The whole box map, every cell (for consumers that read the box map themselves).
    Dense,
}

/// The arithmetic of the network's trunk (`[infer] precision`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize, Default)]
#[serde(rename_all = "lowercase")]
pub enum Precision {
    /// f32 everywhere.
    #[default]
    F32,
    /// conv2, conv3, deconv4, deconv5a, deconv5b and deconv6b in int8 (u8 activations, s8 weights, i32 sums)
    /// with the `int8_act_max` calibration (`velofcn quantize`); conv1 and deconv6a f32.
    Int8,
}

/// `[infer]`
#[derive(Debug, Clone, Copy, PartialEq, Deserialize, Default)]
#[serde(deny_unknown_fields, default)]
pub struct InferConfig {
    /// How the box map is computed. Default `sparse`.
    pub box_head: BoxHead,
    /// The trunk's arithmetic. Default `f32`.
    pub precision: Precision,
    /// With `precision = "int8"`: the largest outputs of conv1, conv2, conv3, deconv4 and deconv5b on calibration
    /// frames of the configured model, each > 0 (`velofcn quantize` prints them). Model-specific, like
    /// `[detect.confidence]`.
    pub int8_act_max: [f32; 5],
    /// Milliseconds before (and after) the next point map is due, predicted from the stream's period, during
    /// which infer keeps its cores busy instead of sleeping (0 to 50; 0, the default: off). A core that has
    /// slept most of a 100 ms frame period runs the network slower until its clock is back up; see
    /// `velofcn_service::prewarm`.
    pub prewarm_ms: u32,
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

/// `[launch]`: how `velofcn launch` restarts a process that dies.
///
/// A run shorter than `healthy_after_ms` is a failed start. After a failed start the pause
/// before the next start doubles, from `restart_delay_ms` up to `restart_delay_max_ms`; after
/// `max_failed_starts` failed starts in a row the launcher gives up (exit status 3). A process
/// that ran at least `healthy_after_ms` before it died is restarted after `restart_delay_ms`,
/// its count of failed starts back at zero.
#[derive(Debug, Clone, PartialEq, Eq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct LaunchConfig {
    /// Restart policy.
    pub restart: RestartPolicy,
    /// Restarts per process, over the launcher's life, before giving up.
    pub max_restarts: u32,
    /// Pause before a restart, milliseconds; it doubles after each failed start.
    pub restart_delay_ms: u64,
    /// The longest pause before a restart, milliseconds.
    pub restart_delay_max_ms: u64,
    /// Failed starts of one process in a row after which the launcher gives up.
    pub max_failed_starts: u32,
    /// A process that ran this long before it died did not fail to start, milliseconds.
    pub healthy_after_ms: u64,
    /// How long a stop waits for a process after SIGINT before SIGKILL, milliseconds.
    pub stop_timeout_ms: u64,
}

impl Default for LaunchConfig {
    fn default() -> Self {
        Self {
            restart: RestartPolicy::Always,
            max_restarts: 10,
            restart_delay_ms: 200,
            restart_delay_max_ms: 5000,
            max_failed_starts: 5,
            healthy_after_ms: 5000,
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

/// The Zenoh session mode of the bridge (`[bridge] mode`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize, Default)]
#[serde(rename_all = "lowercase")]
pub enum ZenohMode {
    /// A peer: listens on `listen` and connects to `connect`; other peers or a router reach it.
    #[default]
    Peer,
    /// A client of the router(s) in `connect`; listens on nothing.
    Client,
}

/// `[bridge]`: `velofcn-bridge`, detections and tracks from iceoryx2 to Zenoh (started by
/// `velofcn launch` when `enabled`). The default is loopback only: a peer listening on
/// `tcp/127.0.0.1:7447`, no multicast scouting, no gossip. Endpoints are `tcp/HOST:PORT` (the only
/// transport built in).
#[derive(Debug, Clone, PartialEq, Eq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct BridgeConfig {
    /// Whether `velofcn launch` starts the bridge. Default `false`.
    pub enabled: bool,
    /// Zenoh mode.
    pub mode: ZenohMode,
    /// Endpoints the session listens on (exactly these: none in client mode).
    pub listen: Vec<String>,
    /// Endpoints of routers or peers to connect to (retried while unreachable).
    pub connect: Vec<String>,
    /// Zenoh's UDP multicast scouting (224.0.0.224:7446, on the LAN). Default `false`.
    pub multicast_scouting: bool,
    /// Zenoh's gossip scouting (peers tell each other the locators they know). Default `false`.
    pub gossip: bool,
    /// Also publish a decimated point map on `velofcn/<prefix>/points`. Default `false`.
    pub points: bool,
    /// Points: every `points_stride`-th valid cell of the point map.
    pub points_stride: u32,
    /// How often the bridge logs its counters, milliseconds.
    pub stats_interval_ms: u64,
}

impl Default for BridgeConfig {
    fn default() -> Self {
        Self {
            enabled: false,
            mode: ZenohMode::Peer,
            listen: vec!["tcp/127.0.0.1:7447".into()],
            connect: Vec::new(),
            multicast_scouting: false,
            gossip: false,
            points: false,
            points_stride: 4,
            stats_interval_ms: 10_000,
        }
    }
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
    /// The network's evaluation.
    pub infer: InferConfig,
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
    /// The Zenoh bridge.
    pub bridge: BridgeConfig,
}

/// A config that could not be loaded.
#[derive(Debug, thiserror::Error)]
pub enum ConfigError {
    /// The file exists neither in the working folder nor beside the installation.
    #[error("{0}: no such file in the working folder or beside the velofcn executable")]
    NotFound(PathBuf),
    /// The file could not be read.
    #[error("{path}: {error}")]
    Read {
        /// The file.
        path: PathBuf,
        /// The OS error (in the message, not a second cause: a chain would print it twice).
        error: std::io::Error,
    },
    /// A value is out of its range.
    #[error("{path}: {setting}: {reason}")]
    Invalid {
        /// The file.
        path: PathBuf,
        /// `[table] key = value`.
        setting: String,
        /// The range it must be in.
        reason: String,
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
    /// `[model] path` (or `--model`) names no file and `[model] untrained` is not set.
    #[error(
        "{config}: [model] path = {model:?}: no such file (set `--model FILE`, or `[model] untrained = true` \
         to run on untrained weights)"
    )]
    ModelNotFound {
        /// The config file.
        config: PathBuf,
        /// The model path, after overrides.
        model: PathBuf,
    },
}

impl PipelineConfig {
    /// The objectness threshold of the sparse box head (`[detect] objectness_threshold`) when `[infer]
    /// box_head = "sparse"`, `None` for the dense one: the argument of `velofcn_fcn::BoxHeadContext::new`.
    pub fn sparse_box_head(&self) -> Option<f32> {
        (self.infer.box_head == BoxHead::Sparse).then_some(self.detect.objectness_threshold)
    }

    /// The int8 trunk's calibration maxima when `[infer] precision = "int8"`, `None` for f32: with
    /// `velofcn_fcn::Int8Calibration`, the argument of `BoxHeadContext::set_int8`.
    pub fn int8_act_max(&self) -> Option<[f32; 5]> {
        (self.infer.precision == Precision::Int8).then_some(self.infer.int8_act_max)
    }
    /// Reads, parses and validates `path`.
    pub fn load(path: &Path) -> Result<Self, ConfigError> {
        let text = std::fs::read_to_string(path).map_err(|error| ConfigError::Read {
            path: path.into(),
            error,
        })?;
        let c = Self::parse(&text).map_err(|message| ConfigError::Parse {
            path: path.into(),
            message,
        })?;
        c.validate(path)?;
        Ok(c)
    }

    /// Checks every value's range (the error names `file`, the table, the key and the value).
    /// [`PipelineConfig::load`] runs it, and [`PipelineConfig::check`] again after overrides.
    pub fn validate(&self, file: &Path) -> Result<(), ConfigError> {
        validate::validate(self, file)
    }

    /// Loads the config at `path` wherever [`locate`] finds it (the working folder, else the
    /// installation), then points a relative `model.path` that the working folder lacks at
    /// the installation's copy. Returns the config and where the file was found.
    pub fn find_and_load(path: &Path) -> Result<(Self, Located), ConfigError> {
        let found = locate(path).ok_or_else(|| ConfigError::NotFound(path.into()))?;
        let mut c = Self::load(&found.path)?;
        if let Some(model) = locate(&c.model.path) {
            c.model.path = model.path;
        }
        Ok((c, found))
    }

    /// Checks the loaded config after overrides: every value's range ([`PipelineConfig::validate`]),
    /// and the model file must exist unless `[model] untrained = true`. `file` is the config file,
    /// for the message.
    pub fn check(&self, file: &Path) -> Result<(), ConfigError> {
        self.validate(file)?;
        if !self.model.untrained && !self.model.path.is_file() {
            return Err(ConfigError::ModelNotFound {
                config: file.into(),
                model: self.model.path.clone(),
            });
        }
        Ok(())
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
    fn velodyne_sources_parse_from_toml() {
        let c = PipelineConfig::parse(
            "[source]\nkind = \"pcap\"\npcap = \"a.pcap\"\ncalib = \"c.yaml\"\npace = \"max\"\n",
        )
        .unwrap();
        assert_eq!(c.source.kind, SourceKind::Pcap);
        assert_eq!(c.source.pace, velofcn_source::PcapPace::Max);
        assert!(PipelineConfig::parse("[source]\npace = \"fast\"\n").is_err());
    }

    #[test]
    fn a_missing_model_is_an_error_unless_untrained_is_set() {
        let file = Path::new("config/pipeline.toml");
        let mut c = PipelineConfig::parse("[model]\npath = \"models/typo.safetensors\"\n").unwrap();
        let e = c.check(file).unwrap_err().to_string();
        assert!(
            e.starts_with(
                "config/pipeline.toml: [model] path = \"models/typo.safetensors\": no such file"
            ) && e.contains("untrained = true"),
            "{e}"
        );
        c.model.untrained = true;
        c.check(file).unwrap();
        let c = PipelineConfig::parse("[model]\npath = \"x\"\nuntrained = true\n").unwrap();
        assert!(c.model.untrained);
        // the shipped config names the shipped model
        let shipped = concat!(env!("CARGO_MANIFEST_DIR"), "/../../config/pipeline.toml");
        let mut c = PipelineConfig::load(Path::new(shipped)).unwrap();
        c.model.path = Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("../..")
            .join(&c.model.path);
        c.check(Path::new(shipped)).unwrap();
    }

    #[test]
    fn values_out_of_range_are_named_with_file_table_and_key() {
        let file = Path::new("config/pipeline.toml");
        let bad = |text: &str| {
            PipelineConfig::parse(text)
                .unwrap()
                .validate(file)
                .unwrap_err()
                .to_string()
        };
        assert_eq!(
            bad("[detect]\nobjectness_threshold = 2.0\n"),
            "config/pipeline.toml: [detect] objectness_threshold = 2.0: must be in [0, 1]"
        );
        assert_eq!(
            bad("[detect]\ndelta = -1.0\n"),
            "config/pipeline.toml: [detect] delta = -1.0: must be in [0.001, 1000]"
        );
        assert_eq!(
            bad("[detect.fit]\npasses = 9\n"),
            "config/pipeline.toml: [detect.fit] passes = 9: must be in [1, 5]"
        );
        assert_eq!(
            bad("[detect.size_gate]\nmin_width = 3.0\n"),
            "config/pipeline.toml: [detect.size_gate] max_width = 2.2: must be >= min_width = 3.0"
        );
        assert_eq!(
            bad("[detect.rank]\nmax_bev_iou = 1.5\n"),
            "config/pipeline.toml: [detect.rank] max_bev_iou = 1.5: must be in [0, 1]"
        );
        assert_eq!(
            bad("[detect.confidence]\nscore = [1.0, 2.0]\nconfidence = [0.5, 0.4]\n"),
            "config/pipeline.toml: [detect.confidence] confidence = [0.5, 0.4]: must be \
             non-decreasing (the calibration is monotone)"
        );
        assert_eq!(
            bad("[detect.confidence]\nscore = [2.0, 1.0]\nconfidence = [0.1, 0.4]\n"),
            "config/pipeline.toml: [detect.confidence] score = [2.0, 1.0]: must be strictly increasing"
        );
        assert_eq!(
            bad("[detect.confidence]\nscore = [1.0, 2.0]\nconfidence = [0.1]\n"),
            "config/pipeline.toml: [detect.confidence] confidence = [0.1]: needs one value per score \
             (2 scores)"
        );
        assert!(
            bad("[source]\nrate_hz = -5.0\n")
                .starts_with("config/pipeline.toml: [source] rate_hz = -5.0: ")
        );
        assert!(
            bad("[tracker]\nmin_iou = 2.0\n")
                .starts_with("config/pipeline.toml: [tracker] min_iou = 2.0: ")
        );
        let projection = "[projection]\ndelta_theta_deg = 0.17578125\ndelta_phi_deg = 0.425\nazimuth_fov_deg = [-45.0, 45.0]\nelevation_range_deg = [-25.0, 2.2]\ncols = 512\n";
        assert!(
            bad(&format!("{projection}rows = 32\n"))
                .starts_with("config/pipeline.toml: [projection] rows, cols = (32, 512): ")
        );
        assert!(
            bad(&format!(
                "{}rows = 64\n",
                projection.replace("0.425", "0.0")
            ))
            .starts_with("config/pipeline.toml: [projection] delta_phi_deg = 0.0: ")
        );
        assert!(
            bad("[ipc.box_map]\nbuffer_size = 0\n")
                .starts_with("config/pipeline.toml: [ipc.box_map] buffer_size = 0: ")
        );
        assert_eq!(
            bad("[launch]\nrestart_delay_ms = 0\n"),
            "config/pipeline.toml: [launch] restart_delay_ms = 0: must be in [10, 60000]"
        );
        assert_eq!(
            bad("[launch]\nrestart_delay_ms = 1000\nrestart_delay_max_ms = 500\n"),
            "config/pipeline.toml: [launch] restart_delay_max_ms = 500: must be in [restart_delay_ms = 1000, 600000]"
        );
        assert_eq!(
            bad("[launch]\nmax_failed_starts = 0\n"),
            "config/pipeline.toml: [launch] max_failed_starts = 0: must be in [1, 1000]"
        );
        assert!(
            bad("[process.infer]\ncpus = [100000]\n")
                .starts_with("config/pipeline.toml: [process.infer] cpus = [100000]: ")
        );
        // load validates, naming the file it read
        let dir = std::env::temp_dir().join(format!("velofcn_config_range_{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("p.toml");
        std::fs::write(&path, "[detect]\nobjectness_threshold = 2.0\n").unwrap();
        let e = PipelineConfig::load(&path).unwrap_err().to_string();
        assert!(
            e.starts_with(&format!(
                "{}: [detect] objectness_threshold",
                path.display()
            )),
            "{e}"
        );
        // a read error is one cause, printed once
        let e = PipelineConfig::load(&dir.join("none.toml")).unwrap_err();
        assert!(std::error::Error::source(&e).is_none(), "{e}");
        std::fs::remove_dir_all(&dir).ok();
        PipelineConfig::default().validate(file).unwrap();
    }

    #[test]
    fn int8_precision_parses_and_needs_positive_maxima() {
        let file = Path::new("config/pipeline.toml");
        let c = PipelineConfig::parse(
            "[infer]\nprecision = \"int8\"\nint8_act_max = [2.5, 3.0, 8.0, 9.5, 4.0]\n",
        )
        .unwrap();
        c.validate(file).unwrap();
        assert_eq!(c.int8_act_max(), Some([2.5, 3.0, 8.0, 9.5, 4.0]));
        assert_eq!(PipelineConfig::default().int8_act_max(), None);
        // The maxima are read only with int8; missing ones are zeros, an error then.
        let f32s =
            PipelineConfig::parse("[infer]\nint8_act_max = [0.0, 0.0, 0.0, 0.0, 0.0]\n").unwrap();
        f32s.validate(file).unwrap();
        let e = PipelineConfig::parse("[infer]\nprecision = \"int8\"\n")
            .unwrap()
            .validate(file)
            .unwrap_err()
            .to_string();
        assert_eq!(
            e,
            "config/pipeline.toml: [infer] int8_act_max = 0.0: must be a finite number > 0"
        );
        assert!(PipelineConfig::parse("[infer]\nprecision = \"int4\"\n").is_err());
        assert!(PipelineConfig::parse("[infer]\nint8_act_max = [1.0, 2.0]\n").is_err());
    }

    #[test]
    fn bridge_table_parses_and_is_checked() {
        let file = Path::new("config/pipeline.toml");
        let c = PipelineConfig::parse(
            "[bridge]\nenabled = true\nmode = \"client\"\nlisten = []\nconnect = [\"tcp/10.0.0.2:7447\"]\n",
        )
        .unwrap();
        assert!(c.bridge.enabled && c.bridge.mode == ZenohMode::Client);
        c.validate(file).unwrap();
        assert!(PipelineConfig::parse("[bridge]\nmode = \"router\"\n").is_err());
        let e = PipelineConfig::parse("[bridge]\nscouting = true\n").unwrap_err();
        assert!(e.contains("scouting"), "{e}");
        let bad = |text: &str| {
            PipelineConfig::parse(text)
                .unwrap()
                .validate(file)
                .unwrap_err()
                .to_string()
        };
        assert_eq!(
            bad("[bridge]\nlisten = [\"udp/127.0.0.1:7447\"]\n"),
            "config/pipeline.toml: [bridge] listen = \"udp/127.0.0.1:7447\": must be tcp/HOST:PORT"
        );
        assert_eq!(
            bad("[bridge]\nconnect = [\"tcp/127.0.0.1:99999\"]\n"),
            "config/pipeline.toml: [bridge] connect = \"tcp/127.0.0.1:99999\": must be tcp/HOST:PORT"
        );
        assert!(
            bad("[bridge]\nmode = \"client\"\nlisten = []\n")
                .starts_with("config/pipeline.toml: [bridge] connect = []: ")
        );
        assert!(
            bad("[bridge]\nmode = \"client\"\nconnect = [\"tcp/a:1\"]\n")
                .starts_with("config/pipeline.toml: [bridge] listen = [\"tcp/127.0.0.1:7447\"]: ")
        );
        assert!(
            bad("[bridge]\nlisten = []\n")
                .starts_with("config/pipeline.toml: [bridge] listen = []: ")
        );
        assert_eq!(
            bad("[bridge]\npoints_stride = 0\n"),
            "config/pipeline.toml: [bridge] points_stride = 0: must be in [1, 1024]"
        );
        assert_eq!(
            bad("[bridge]\nstats_interval_ms = 5\n"),
            "config/pipeline.toml: [bridge] stats_interval_ms = 5: must be in [100, 3600000]"
        );
    }

    #[test]
    fn empty_config_is_the_default() {
        assert_eq!(
            PipelineConfig::parse("").unwrap(),
            PipelineConfig::default()
        );
    }
}
