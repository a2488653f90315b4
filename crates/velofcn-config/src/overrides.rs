//! The command-line flags that replace values of the pipeline config: one definition for the
//! three services, `velofcn launch` and `velofcn demo`.

use std::path::PathBuf;

use crate::{PipelineConfig, SourceKind};

/// Values given on the command line that replace the config's. Each flag names its key.
#[derive(Debug, Clone, Default, PartialEq, clap::Args)]
pub struct Overrides {
    /// Replace `ipc.prefix`: the service-name prefix (lets several pipelines share a host).
    #[arg(long)]
    pub prefix: Option<String>,
    /// Replace `source.frames`: frames for ingest to publish (0: until stopped).
    #[arg(long)]
    pub frames: Option<u64>,
    /// Replace `source.rate_hz`: ingest's frame rate in Hz (0: as fast as possible).
    #[arg(long)]
    pub rate: Option<f64>,
    /// Replace `source` with a KITTI tree (its `velodyne/*.bin`, in order).
    #[arg(long, value_name = "DIR")]
    pub kitti: Option<PathBuf>,
    /// Replace `source` with a Velodyne source: `pcap:FILE` or `udp://ADDR:PORT`.
    #[arg(long, value_name = "SPEC")]
    pub source: Option<String>,
    /// Replace `source.calib`: the Velodyne calibration (ros-drivers YAML or db.xml).
    #[arg(long, value_name = "FILE")]
    pub calib: Option<PathBuf>,
    /// Replace `model.path`: the network's weights (safetensors). A missing or corrupt file is an
    /// error; `[model] untrained = true` in the config opts in to untrained weights instead.
    #[arg(long, value_name = "FILE")]
    pub model: Option<PathBuf>,
    /// Replace `tracing.chrome_dir`: write one Chrome/Perfetto trace per process there.
    #[arg(long, value_name = "DIR")]
    pub chrome_dir: Option<PathBuf>,
}

impl Overrides {
    /// Writes the given values into `c`. Fails only on a malformed `--source`.
    pub fn apply(&self, c: &mut PipelineConfig) -> Result<(), String> {
        if let Some(p) = &self.prefix {
            c.ipc.prefix = p.clone();
        }
        if let Some(f) = self.frames {
            c.source.frames = f;
        }
        if let Some(r) = self.rate {
            c.source.rate_hz = r;
        }
        if let Some(k) = &self.kitti {
            c.source.kind = SourceKind::Kitti;
            c.source.kitti_dir = Some(k.clone());
        }
        if let Some(s) = &self.source {
            c.source.apply_spec(s)?;
        }
        if let Some(k) = &self.calib {
            c.source.calib = Some(k.clone());
        }
        if let Some(m) = &self.model {
            c.model.path = m.clone();
        }
        if let Some(d) = &self.chrome_dir {
            c.tracing.chrome_dir = Some(d.clone());
        }
        Ok(())
    }

    /// The same overrides as command-line arguments, for a launcher to hand its children.
    pub fn to_args(&self) -> Vec<String> {
        let mut a = Vec::new();
        let mut push = |flag: &str, v: Option<String>| {
            if let Some(v) = v {
                a.extend([flag.to_string(), v]);
            }
        };
        let path = |p: &Option<PathBuf>| p.as_ref().map(|p| p.display().to_string());
        push("--prefix", self.prefix.clone());
        push("--frames", self.frames.map(|f| f.to_string()));
        push("--rate", self.rate.map(|r| r.to_string()));
        push("--kitti", path(&self.kitti));
        push("--source", self.source.clone());
        push("--calib", path(&self.calib));
        push("--model", path(&self.model));
        push("--chrome-dir", path(&self.chrome_dir));
        a
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use clap::Parser;

    #[derive(Debug, Parser)]
    struct Cli {
        #[command(flatten)]
        o: Overrides,
    }

    #[test]
    fn overrides_round_trip_through_arguments() {
        let o = Overrides {
            prefix: Some("p/".into()),
            frames: Some(7),
            rate: Some(2.5),
            kitti: None,
            source: Some("udp://127.0.0.1:2369".into()),
            calib: Some("c.yaml".into()),
            model: Some("m.safetensors".into()),
            chrome_dir: Some("/tmp/t".into()),
        };
        let mut argv = vec!["x".to_string()];
        argv.extend(o.to_args());
        assert_eq!(Cli::parse_from(argv).o, o);
        let mut c = PipelineConfig::default();
        o.apply(&mut c).unwrap();
        assert_eq!(c.ipc.prefix, "p/");
        assert_eq!((c.source.frames, c.source.rate_hz), (7, 2.5));
        assert_eq!(c.source.kind, SourceKind::Udp);
        assert_eq!(c.model.path, PathBuf::from("m.safetensors"));
        assert_eq!(Overrides::default().to_args(), Vec::<String>::new());
        let bad = Overrides {
            source: Some("tcp://x".into()),
            ..Overrides::default()
        };
        assert!(bad.apply(&mut c).is_err());
    }
}
