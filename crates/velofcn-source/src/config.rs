//! The `[source]` table of the pipeline config; unknown keys are rejected.

use std::path::PathBuf;

use serde::Deserialize;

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

#[cfg(test)]
mod tests {
    use super::*;
    use std::path::Path;

    #[test]
    fn velodyne_sources_parse_from_toml_and_from_specs() {
        let c: SourceConfig = toml::from_str(
            "kind = \"pcap\"\npcap = \"a.pcap\"\ncalib = \"c.yaml\"\npace = \"max\"\n",
        )
        .unwrap();
        assert_eq!(c.kind, SourceKind::Pcap);
        assert_eq!(c.pcap.as_deref(), Some(Path::new("a.pcap")));
        assert_eq!(c.calib.as_deref(), Some(Path::new("c.yaml")));
        assert_eq!(c.pace, PcapPace::Max);
        assert!(toml::from_str::<SourceConfig>("pace = \"fast\"\n").is_err());
        assert!(toml::from_str::<SourceConfig>("rate = 5\n").is_err());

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
}
