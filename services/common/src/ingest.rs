//! ingest: reads scans (the simulator stream, a KITTI tree, a Velodyne pcap capture or a live
//! sensor) and projects each (eq. 1) straight into a loaned `velofcn/point_map` sample.
//! Simulator and KITTI scans are paced at `source.rate_hz`; Velodyne scans come at the
//! capture's or the sensor's pace, one full turn per frame.

use std::time::{Duration, Instant};

use anyhow::Result;
use velofcn_config::PipelineConfig;
use velofcn_geom::Projector;
use velofcn_ipc::Bus;
use velofcn_msgs::{FrameHeader, POINT_MAP_PLANES, Stage};
use velofcn_source::Source;
use velofcn_trace::monotonic_ns;

use crate::credit::Credit;
use crate::ports::MapOutput;
use crate::runtime::StageEnv;
use crate::stage::{InCounts, InFrame, Input, Next, Task, Verdict, serve};

/// The projection of eq. (1): a scan in, a point map out.
#[derive(Debug)]
pub struct Ingest {
    projector: Projector,
}

impl Task for Ingest {
    const STAGE: Stage = Stage::Ingest;
    type In<'a> = &'a [[f32; 4]];
    type Out<'a> = &'a mut [f32];

    fn new(config: &PipelineConfig, _threads: usize) -> Result<Self> {
        Ok(Self {
            projector: Projector::new(config.projection)?,
        })
    }

    /// Projects `points` into `map` (every cell written; see [`Projector::project_into`]).
    fn process(&mut self, points: &[[f32; 4]], map: &mut [f32]) -> Result<Verdict> {
        let stats = self.projector.project_into(points, map)?;
        tracing::debug!(points = stats.points, kept = stats.kept, "projected");
        Ok(Verdict::Publish)
    }
}

/// Scans from a [`Source`], numbered from 0, paced at `source.rate_hz` where the source
/// does not set its own pace, up to `source.frames` (0: no limit).
#[derive(Debug)]
pub struct Scans {
    source: Source,
    period: Option<Duration>,
    next_tick: Instant,
    seq: u64,
    frames: u64,
    dims: (u32, u32),
    /// An unpaced file source's flow control (`credit`); `None` for a paced or self-paced source.
    credit: Option<Credit>,
}

impl Scans {
    /// Opens the config's source.
    pub fn open(c: &PipelineConfig) -> Result<Self> {
        let source = Source::open(&c.source)?;
        let period = (source.paced() && c.source.rate_hz > 0.0)
            .then(|| Duration::from_secs_f64(1.0 / c.source.rate_hz));
        Ok(Self {
            source,
            period,
            next_tick: Instant::now(),
            seq: 0,
            frames: c.source.frames,
            dims: (c.projection.rows as u32, c.projection.cols as u32),
            credit: None,
        })
    }

    /// With `[source] rate_hz = 0` and a source without a pace of its own (the simulator, KITTI), holds each
    /// map back until detect is at most [`crate::credit::AHEAD`] maps behind (see [`crate::credit`]).
    pub fn with_credit(mut self, bus: &Bus, c: &PipelineConfig) -> Result<Self> {
        if self.source.paced() && self.period.is_none() {
            self.credit = Some(Credit::open(bus, c)?);
        }
        Ok(self)
    }

    /// Sleeps until the next frame is due, waking early on Ctrl-C; a source that is behind
    /// does not burst to catch up.
    fn pace(&mut self, env: &StageEnv) {
        let now = Instant::now();
        if self.next_tick <= now {
            self.next_tick = now;
            return;
        }
        while !env.stopping() {
            let now = Instant::now();
            if now >= self.next_tick {
                break;
            }
            std::thread::sleep((self.next_tick - now).min(Duration::from_millis(50)));
        }
    }
}

impl Input for Scans {
    type Frame<'a> = &'a [[f32; 4]];

    fn next(&mut self, env: &StageEnv, _: Duration) -> Result<Next<&[[f32; 4]]>> {
        if self.frames != 0 && self.seq >= self.frames {
            return Ok(Next::End);
        }
        if let Some(p) = self.period {
            self.pace(env);
            self.next_tick += p;
        }
        if let Some(credit) = &mut self.credit {
            credit.wait(self.seq, || env.stopping())?;
        }
        self.read()
    }

    fn counts(&self) -> InCounts {
        InCounts {
            received: self.seq,
            ..InCounts::default()
        }
    }
}

impl Scans {
    /// Reads the next scan (once it is due) and stamps it.
    fn read(&mut self) -> Result<Next<&[[f32; 4]]>> {
        let seq = self.seq;
        match self.source.next(seq)? {
            velofcn_source::Next::Scan(_) => {}
            velofcn_source::Next::Idle => return Ok(Next::Idle),
            velofcn_source::Next::End => return Ok(Next::End),
        }
        self.seq += 1;
        let (now_instant, now_ns) = (Instant::now(), monotonic_ns());
        let sensor_ns = sensor_stamp_ns(self.source.fired_at(), now_instant, now_ns);
        let points = self.source.last_scan();
        let (rows, cols) = self.dims;
        Ok(Next::Frame(InFrame {
            frame: points,
            header: FrameHeader::new(seq, sensor_ns, rows, cols, POINT_MAP_PLANES as u32),
            start_ns: now_ns,
            counts: InCounts {
                received: seq + 1,
                ..InCounts::default()
            },
        }))
    }
}

/// The frame's sensor stamp (CLOCK_MONOTONIC ns), given the clocks read together now: for a
/// Velodyne source, when the last point of the turn was fired (the packets' own timestamps mapped
/// onto the host's clock by `velofcn_velodyne::clock`, `std::time::Instant` being CLOCK_MONOTONIC),
/// never later than now (a pcap replayed at `pace = "max"` runs ahead of the host); for the
/// simulator and KITTI, which have no sensor time, when the whole scan was in the host's hands.
fn sensor_stamp_ns(fired_at: Option<Instant>, now_instant: Instant, now_ns: u64) -> u64 {
    match fired_at {
        Some(f) => {
            let ago = now_instant.saturating_duration_since(f).as_nanos();
            now_ns.saturating_sub(u64::try_from(ago).unwrap_or(u64::MAX))
        }
        None => now_ns,
    }
}

const ABOUT: &str = "velofcn's ingest stage: reads scans (the simulator, a KITTI tree, a Velodyne \
pcap or live UDP, per [source]), projects each into the front-view point map of eq. (1) and \
publishes it in place on velofcn/point_map.";

/// `velofcn-ingest`'s main.
pub fn main() -> Result<()> {
    let open = |bus: &Bus, c: &PipelineConfig| {
        let scans = Scans::open(c)?.with_credit(bus, c)?;
        Ok((scans, MapOutput::point_map(bus, c)?))
    };
    serve(
        "velofcn-ingest",
        ABOUT,
        |c| &c.process.ingest,
        open,
        |t: &mut Ingest, points, loan| t.process(points, loan.payload_mut()),
    )
}

#[cfg(test)]
mod tests {
    use super::*;
    use velofcn_msgs::point_map_len;

    #[test]
    fn a_scan_becomes_the_projectors_point_map() {
        let c = PipelineConfig::default();
        let mut ingest = Ingest::new(&c, 1).unwrap();
        let scan = velofcn_sim::Simulator::new(velofcn_sim::SimConfig::default(), 3)
            .unwrap()
            .frame(0)
            .points;
        // The loan holds an older frame's values: every cell must be overwritten.
        let mut map = vec![f32::NAN; point_map_len(c.projection.rows, c.projection.cols)];
        assert_eq!(ingest.process(&scan, &mut map).unwrap(), Verdict::Publish);
        let (want, stats) = Projector::new(c.projection).unwrap().project(&scan);
        assert_eq!(map, want.data);
        assert!(stats.kept > 10_000, "{stats:?}");
    }

    #[test]
    fn the_sensor_stamp_is_the_last_fired_point_never_the_future() {
        let (now_i, now) = (Instant::now(), monotonic_ns());
        assert_eq!(sensor_stamp_ns(None, now_i, now), now);
        let fired = now_i - Duration::from_millis(30);
        assert_eq!(sensor_stamp_ns(Some(fired), now_i, now), now - 30_000_000);
        let ahead = now_i + Duration::from_millis(5);
        assert_eq!(sensor_stamp_ns(Some(ahead), now_i, now), now);
        // std's Instant is CLOCK_MONOTONIC: the conversion agrees with the clock read later
        let later = Instant::now();
        let stamp = sensor_stamp_ns(Some(later), Instant::now(), monotonic_ns());
        assert!(stamp <= monotonic_ns() && monotonic_ns() - stamp < 50_000_000);
    }

    #[test]
    fn a_velodyne_capture_is_stamped_with_its_packets_times() {
        let fixtures = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("../../crates/velofcn-velodyne/fixtures");
        let mut c = PipelineConfig::default();
        c.source.kind = velofcn_source::SourceKind::Pcap;
        c.source.pcap = Some(fixtures.join("pcap/nebula_vlp16.pcap"));
        c.source.calib = Some(fixtures.join("calibration/rosdrivers_VLP16db.yaml"));
        c.source.repeat = false;
        let mut scans = Scans::open(&c).unwrap();
        let mut stamps = Vec::new();
        while let Next::Frame(f) = scans.read().unwrap() {
            // recorded pace: the turn's last point was fired up to a packet before the record that closed
            // it was due, and before the frame was handed on
            assert!(f.header.sensor_stamp_ns <= f.start_ns);
            assert!(f.start_ns - f.header.sensor_stamp_ns < 300_000_000);
            stamps.push(f.header.sensor_stamp_ns);
        }
        assert_eq!(stamps.len(), 3, "three full turns");
        for w in stamps.windows(2) {
            let turn = w[1] - w[0];
            assert!((90_000_000..110_000_000).contains(&turn), "{turn}");
        }
    }

    #[test]
    fn a_map_of_the_wrong_size_is_an_error() {
        let mut ingest = Ingest::new(&PipelineConfig::default(), 1).unwrap();
        assert!(
            ingest
                .process(&[[1.0, 0.0, 0.0, 0.5]], &mut [0.0; 7])
                .is_err()
        );
    }
}
