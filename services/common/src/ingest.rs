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
        })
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
        let seq = self.seq;
        let points = match self.source.next(seq)? {
            velofcn_source::Next::Scan(points) => points,
            velofcn_source::Next::Idle => return Ok(Next::Idle),
            velofcn_source::Next::End => return Ok(Next::End),
        };
        self.seq += 1;
        // The sensor stamp: when the whole scan is in the host's hands.
        let sensor_ns = monotonic_ns();
        let (rows, cols) = self.dims;
        Ok(Next::Frame(InFrame {
            frame: points,
            header: FrameHeader::new(seq, sensor_ns, rows, cols, POINT_MAP_PLANES as u32),
            start_ns: sensor_ns,
            counts: InCounts {
                received: seq + 1,
                ..InCounts::default()
            },
        }))
    }

    fn counts(&self) -> InCounts {
        InCounts {
            received: self.seq,
            ..InCounts::default()
        }
    }
}

const ABOUT: &str = "velofcn's ingest stage: reads scans (the simulator, a KITTI tree, a Velodyne \
pcap or live UDP, per [source]), projects each into the front-view point map of eq. (1) and \
publishes it in place on velofcn/point_map.";

/// `velofcn-ingest`'s main.
pub fn main() -> Result<()> {
    let open = |bus: &Bus, c: &PipelineConfig| Ok((Scans::open(c)?, MapOutput::point_map(bus, c)?));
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
    fn a_map_of_the_wrong_size_is_an_error() {
        let mut ingest = Ingest::new(&PipelineConfig::default(), 1).unwrap();
        assert!(
            ingest
                .process(&[[1.0, 0.0, 0.0, 0.5]], &mut [0.0; 7])
                .is_err()
        );
    }
}
