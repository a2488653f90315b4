//! The four scan sources behind one type.

use std::path::PathBuf;
use std::time::{Duration, Instant};

use velofcn_velodyne::{Calibration, ClockStats, Pace, PcapSource, ScanSource, UdpSource};

use crate::{PcapPace, SourceConfig, SourceError, SourceKind};

/// How long a UDP source waits for a datagram before [`Source::next`] returns [`Next::Idle`],
/// so that the caller can look at its stop flag.
const UDP_TIMEOUT: Duration = Duration::from_millis(100);

/// An open scan source. Its scans are `[x, y, z, intensity]` points in the lidar frame (metres,
/// intensity 0..1), handed out one whole scan at a time from a buffer that is reused, so that
/// reading allocates nothing once the buffer has grown to a scan's size (KITTI files excepted:
/// each is read into a new vector).
pub enum Source {
    /// The simulator's 10 Hz sequence stream.
    Sim {
        /// The sequence.
        seq: Box<velofcn_sim::SequenceSim>,
        /// The frame it renders into.
        frame: Box<velofcn_sim::SimFrame>,
    },
    /// A KITTI tree, in the order of its ids.
    Kitti {
        /// The tree.
        dataset: velofcn_kitti::Dataset,
        /// Index of the next scan.
        next: usize,
        /// Start again after the last scan.
        repeat: bool,
        /// The last scan read.
        points: Vec<[f32; 4]>,
    },
    /// A Velodyne pcap capture.
    Pcap {
        /// The decoder over the capture.
        source: Box<PcapSource>,
        /// The capture (reopened to repeat it).
        path: PathBuf,
        /// The sensor's calibration.
        calib: Box<Calibration>,
        /// Replay pace.
        pace: Pace,
        /// Start again after the capture's end.
        repeat: bool,
        /// The last full turn.
        points: Vec<[f32; 4]>,
        /// When its last point was fired (see [`Source::fired_at`]).
        fired_at: Option<Instant>,
    },
    /// A live Velodyne sensor.
    Udp {
        /// The socket's decoder.
        source: Box<UdpSource>,
        /// The last full turn.
        points: Vec<[f32; 4]>,
        /// When its last point was fired (see [`Source::fired_at`]).
        fired_at: Option<Instant>,
    },
}

impl std::fmt::Debug for Source {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.kind())
    }
}

/// What [`Source::next`] gave.
#[derive(Debug)]
pub enum Next<'a> {
    /// A whole scan.
    Scan(&'a [[f32; 4]]),
    /// Nothing yet (a live source's read timeout passed): ask again.
    Idle,
    /// The end of a source that does not repeat.
    End,
}

/// The next full turn of `source` as `[x, y, z, intensity / 255]` in `points` (reused), and
/// when its last point was fired in `fired_at`. Scans that are not a whole turn (a stream's
/// first and last) are recycled unused. `false`: the source gave no full scan (the end of a
/// capture, or a live source's timeout).
fn velodyne_scan(
    source: &mut dyn ScanSource,
    points: &mut Vec<[f32; 4]>,
    fired_at: &mut Option<Instant>,
) -> Result<bool, SourceError> {
    while let Some(scan) = source.next_scan()? {
        if !scan.full {
            source.recycle(scan);
            continue;
        }
        points.clear();
        points.extend(
            scan.points
                .iter()
                .map(|p| [p.x, p.y, p.z, p.intensity * (1.0 / 255.0)]),
        );
        *fired_at = scan.fired_at;
        source.recycle(scan);
        return Ok(true);
    }
    Ok(false)
}

fn velodyne_calib(c: &SourceConfig, kind: &'static str) -> Result<Calibration, SourceError> {
    let path = c.calib.as_ref().ok_or(SourceError::Missing {
        kind,
        needs: "a Velodyne source needs source.calib (or --calib FILE)",
    })?;
    Ok(Calibration::load(path)?)
}

impl Source {
    /// Opens the source that `c` describes.
    pub fn open(c: &SourceConfig) -> Result<Self, SourceError> {
        Ok(match c.kind {
            SourceKind::Sim => {
                let sim = velofcn_sim::Simulator::new(velofcn_sim::SimConfig::default(), c.seed)?;
                Source::Sim {
                    seq: Box::new(sim.sequence(c.sequence)),
                    frame: Box::default(),
                }
            }
            SourceKind::Kitti => {
                let dir = c.kitti_dir.as_ref().ok_or(SourceError::Missing {
                    kind: "kitti",
                    needs: "needs source.kitti_dir (or --kitti DIR)",
                })?;
                let dataset = velofcn_kitti::Dataset::open(dir)?;
                if dataset.is_empty() {
                    return Err(SourceError::Empty(dir.clone()));
                }
                Source::Kitti {
                    dataset,
                    next: 0,
                    repeat: c.repeat,
                    points: Vec::new(),
                }
            }
            SourceKind::Pcap => {
                let path = c.pcap.clone().ok_or(SourceError::Missing {
                    kind: "pcap",
                    needs: "needs source.pcap (or --source pcap:FILE)",
                })?;
                let calib = velodyne_calib(c, "pcap")?;
                let pace = match c.pace {
                    PcapPace::Recorded => Pace::Recorded,
                    PcapPace::Max => Pace::Max,
                };
                Source::Pcap {
                    source: Box::new(PcapSource::open(&path, &calib, pace)?),
                    path,
                    calib: Box::new(calib),
                    pace,
                    repeat: c.repeat,
                    points: Vec::new(),
                    fired_at: None,
                }
            }
            SourceKind::Udp => {
                let calib = velodyne_calib(c, "udp")?;
                let mut source = UdpSource::bind(c.udp.as_str(), &calib)?;
                source.set_timeout(Some(UDP_TIMEOUT))?;
                tracing::info!(addr = %source.local_addr(), "listening for Velodyne packets");
                Source::Udp {
                    source: Box::new(source),
                    points: Vec::new(),
                    fired_at: None,
                }
            }
        })
    }

    /// The kind, as the config spells it.
    pub fn kind(&self) -> &'static str {
        match self {
            Source::Sim { .. } => "sim",
            Source::Kitti { .. } => "kitti",
            Source::Pcap { .. } => "pcap",
            Source::Udp { .. } => "udp",
        }
    }

    /// Whether the caller paces the frames (at `source.rate_hz`): the simulator and KITTI
    /// trees. Velodyne sources come at the capture's or the sensor's own pace.
    pub fn paced(&self) -> bool {
        matches!(self, Source::Sim { .. } | Source::Kitti { .. })
    }

    /// When the last point of the scan [`Source::next`] gave last was fired, on the host's
    /// monotonic clock (CLOCK_MONOTONIC on Linux): for a Velodyne source, the packets' own
    /// timestamps mapped onto it (`velofcn_velodyne::clock`; a pcap replay maps them onto the
    /// replay clock, which at `pace = "max"` runs ahead of the host's). `None` for the
    /// simulator and KITTI trees, which have no sensor time.
    pub fn fired_at(&self) -> Option<Instant> {
        match self {
            Source::Pcap { fired_at, .. } | Source::Udp { fired_at, .. } => *fired_at,
            Source::Sim { .. } | Source::Kitti { .. } => None,
        }
    }

    /// The points of the scan [`Source::next`] gave last (empty before the first), for a caller
    /// that also wants [`Source::fired_at`] while it holds them.
    pub fn last_scan(&self) -> &[[f32; 4]] {
        match self {
            Source::Sim { frame, .. } => &frame.points,
            Source::Kitti { points, .. }
            | Source::Pcap { points, .. }
            | Source::Udp { points, .. } => points,
        }
    }

    /// The sensor-to-host clock mapping's counters (hour wraps, jumps, PPS status, offset) of a
    /// Velodyne source.
    pub fn clock(&self) -> Option<ClockStats> {
        match self {
            Source::Pcap { source, .. } => source.clock(),
            Source::Udp { source, .. } => source.clock(),
            Source::Sim { .. } | Source::Kitti { .. } => None,
        }
    }

    /// The next scan; `k` is the frame index (the simulator renders frame `k` of its sequence,
    /// so the same seed gives the same frames).
    pub fn next(&mut self, k: u64) -> Result<Next<'_>, SourceError> {
        match self {
            Source::Sim { seq, frame } => {
                seq.frame_into(k, frame);
                Ok(Next::Scan(&frame.points))
            }
            Source::Kitti {
                dataset,
                next,
                repeat,
                points,
            } => {
                if *next >= dataset.len() {
                    if !*repeat {
                        return Ok(Next::End);
                    }
                    *next = 0;
                }
                let path = dataset.velodyne_path(&dataset.ids()[*next]);
                *next += 1;
                *points = velofcn_kitti::read_velodyne(path)?;
                Ok(Next::Scan(points))
            }
            Source::Pcap {
                source,
                path,
                calib,
                pace,
                repeat,
                points,
                fired_at,
            } => {
                if velodyne_scan(source.as_mut(), points, fired_at)? {
                    return Ok(Next::Scan(points));
                }
                tracing::info!(path = %path.display(), stats = ?source.stats(), clock = ?source.clock(), "end of capture");
                if !*repeat {
                    return Ok(Next::End);
                }
                **source = PcapSource::open(&*path, calib, *pace)?;
                // A capture with no full turn ends here rather than looping without a frame.
                Ok(if velodyne_scan(source.as_mut(), points, fired_at)? {
                    Next::Scan(points)
                } else {
                    Next::End
                })
            }
            Source::Udp {
                source,
                points,
                fired_at,
            } => Ok(if velodyne_scan(source.as_mut(), points, fired_at)? {
                Next::Scan(points)
            } else {
                Next::Idle
            }),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn fixture(rel: &str) -> PathBuf {
        PathBuf::from(env!("CARGO_MANIFEST_DIR"))
            .join("../velofcn-velodyne/fixtures")
            .join(rel)
    }

    #[test]
    fn the_simulator_gives_the_same_scan_for_the_same_frame() {
        let mut a = Source::open(&SourceConfig::default()).unwrap();
        let mut b = Source::open(&SourceConfig::default()).unwrap();
        let Next::Scan(p) = a.next(3).unwrap() else {
            panic!("no scan")
        };
        let p = p.to_vec();
        let Next::Scan(q) = b.next(3).unwrap() else {
            panic!("no scan")
        };
        assert_eq!(p, q);
        assert!(a.paced() && a.kind() == "sim");
        assert_eq!((a.fired_at(), a.clock()), (None, None));
    }

    #[test]
    fn a_pcap_source_gives_full_turns_then_ends_or_repeats() {
        let mut c = SourceConfig {
            kind: SourceKind::Pcap,
            pcap: Some(fixture("pcap/mrpt_sample_velodyne_vlp16_gps.pcap")),
            calib: Some(fixture("calibration/rosdrivers_VLP16db.yaml")),
            pace: PcapPace::Max,
            repeat: false,
            ..SourceConfig::default()
        };
        let mut s = Source::open(&c).unwrap();
        assert!(!s.paced());
        assert_eq!(s.fired_at(), None);
        let mut turns = 0;
        let mut last_fired = None;
        while let Next::Scan(p) = s.next(turns).unwrap() {
            assert!(
                p.len() > 1000,
                "a VLP-16 turn has ~29k points, got {}",
                p.len()
            );
            assert!(p.iter().all(|q| (0.0..=1.0).contains(&q[3])));
            let n = p.len();
            assert_eq!(s.last_scan().len(), n);
            let fired = s.fired_at().expect("a Velodyne scan has a sensor time");
            assert!(last_fired.is_none_or(|l| fired > l), "stamps go forward");
            last_fired = Some(fired);
            turns += 1;
        }
        assert!(turns >= 3, "{turns} turns");
        let clock = s.clock().unwrap();
        assert_eq!((clock.jumps, clock.hour_wraps), (0, 0), "{clock:?}");
        assert_eq!(clock.pps_status, Some(2), "the capture's GPS is PPS-locked");
        c.repeat = true;
        let mut s = Source::open(&c).unwrap();
        for k in 0..turns + 2 {
            assert!(matches!(s.next(k).unwrap(), Next::Scan(_)), "turn {k}");
        }
    }

    #[test]
    fn missing_settings_name_the_key() {
        for kind in [SourceKind::Kitti, SourceKind::Pcap, SourceKind::Udp] {
            let c = SourceConfig {
                kind,
                ..SourceConfig::default()
            };
            let e = Source::open(&c).unwrap_err().to_string();
            assert!(e.contains("source."), "{e}");
        }
        let dir = std::env::temp_dir().join(format!("velofcn_src_{}", std::process::id()));
        std::fs::create_dir_all(dir.join("velodyne")).unwrap();
        std::fs::create_dir_all(dir.join("calib")).unwrap();
        let c = SourceConfig {
            kind: SourceKind::Kitti,
            kitti_dir: Some(dir.clone()),
            ..SourceConfig::default()
        };
        let e = Source::open(&c).unwrap_err();
        std::fs::remove_dir_all(&dir).ok();
        assert!(e.to_string().contains("no velodyne scans"), "{e}");
    }
}
