//! Flow control of an unpaced file source (`[source] rate_hz = 0` with the simulator or a KITTI tree).
//!
//! Unpaced, ingest reads KITTI files at about 250 maps a second while infer takes about 60; infer skips to the
//! newest map (counting the others), and detect joins a box map only while its point map is among the few it
//! holds (`[ipc.point_map] max_borrowed`), so most box maps arrive after their point map is gone and detect
//! published 6.6 frames/s in one such run. With [`Credit`] ingest publishes map `seq` only once detect's
//! detections of frame `seq - AHEAD` (or a later one) are out, so `--rate 0` runs at what the slowest stage
//! sustains (infer, in a release build; detect may be the slower one in a debug build). A source
//! with its own pace (a Velodyne capture or sensor) is never held back. Ingest waits up to [`FIRST_PATIENCE`]
//! for the first detections (infer loads the model meanwhile), and once they have come, up to [`PATIENCE`] for
//! the next; after that (infer or detect not running) it runs unpaced until they come again.

use std::time::{Duration, Instant};

use anyhow::Result;
use velofcn_config::PipelineConfig;
use velofcn_ipc::{Bus, ObjectSubscriber, Waiter};
use velofcn_msgs::{Detections, topics};

/// Point maps ingest may publish beyond detect's last detections: one in infer, one queued for it.
pub const AHEAD: u64 = 2;

/// How long ingest waits for the next detections before it publishes anyway.
pub const PATIENCE: Duration = Duration::from_secs(2);

/// How long ingest waits for the first detections.
pub const FIRST_PATIENCE: Duration = Duration::from_secs(10);

/// Whether map `seq` may go out when `done` is the newest detections' sequence number (none yet: the first
/// `AHEAD` maps may).
pub fn may_publish(seq: u64, done: Option<u64>) -> bool {
    match done {
        Some(d) => seq <= d.saturating_add(AHEAD),
        None => seq < AHEAD,
    }
}

/// The detections ingest watches (their headers only; each sample is released at once).
#[derive(Debug)]
pub struct Credit {
    detections: ObjectSubscriber<Detections>,
    waiter: Waiter,
    done: Option<u64>,
    /// When the last detections came (or the watch opened).
    last_news: Instant,
}

impl Credit {
    /// Subscribes to `velofcn/detections`.
    pub fn open(bus: &Bus, c: &PipelineConfig) -> Result<Self> {
        Ok(Self {
            detections: ObjectSubscriber::<Detections>::new(
                bus,
                topics::DETECTIONS,
                &c.ipc.detections,
            )?,
            waiter: Waiter::new()?,
            done: None,
            last_news: Instant::now(),
        })
    }

    /// Waits until map `seq` may be published ([`may_publish`]), no detections have come for [`PATIENCE`]
    /// ([`FIRST_PATIENCE`] before the first), or `stopping` says so.
    pub fn wait(&mut self, seq: u64, stopping: impl Fn() -> bool) -> Result<()> {
        loop {
            while let Some(b) = self.detections.receive()? {
                let s = b.header().seq;
                self.done = Some(self.done.map_or(s, |d| d.max(s)));
                self.last_news = Instant::now();
            }
            let quiet = self.last_news.elapsed();
            let patience = if self.done.is_some() {
                PATIENCE
            } else {
                FIRST_PATIENCE
            };
            if may_publish(seq, self.done) || quiet >= patience || stopping() {
                return Ok(());
            }
            let left = patience.saturating_sub(quiet);
            self.waiter.wait_into(
                &[&self.detections],
                left.min(Duration::from_millis(50)),
                &mut [false],
            )?;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ingest_stays_at_most_ahead_maps_beyond_the_last_detections() {
        assert!(may_publish(0, None) && may_publish(AHEAD - 1, None));
        assert!(!may_publish(AHEAD, None));
        assert!(may_publish(7 + AHEAD, Some(7)));
        assert!(!may_publish(8 + AHEAD, Some(7)));
        // Detections newer than the map asked about always allow it.
        assert!(may_publish(3, Some(9)));
        assert!(may_publish(u64::MAX, Some(u64::MAX)));
    }
}
