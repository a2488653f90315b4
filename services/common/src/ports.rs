//! The stages' inputs and outputs over iceoryx2: the newest point map (infer), a box map joined
//! with its point map (detect), a map publisher (ingest, infer) and the detections and tracks
//! publishers (detect).

use std::collections::VecDeque;
use std::time::{Duration, Instant};

use anyhow::Result;
use velofcn_config::PipelineConfig;
use velofcn_ipc::{
    Bus, IpcError, MapLoan, MapPublisher, MapSample, MapSubscriber, ObjectLoan, ObjectPublisher,
    Waiter,
};
use velofcn_msgs::{
    BOX_MAP_PLANES, Detections, FrameHeader, POINT_MAP_PLANES, Tracks, box_map_len, point_map_len,
    topics,
};
use velofcn_trace::monotonic_ns;

use crate::prewarm::{Prewarm, spin_once};
use crate::runtime::StageEnv;
use crate::stage::{InCounts, InFrame, Input, Next, OutCounts, Output};

/// What `take` finds queued; if nothing, waits once (`wait`, bounded by its timeout) and takes again.
fn take_or_wait<Q, F>(
    q: &mut Q,
    mut take: impl FnMut(&mut Q) -> Result<Option<F>, IpcError>,
    wait: impl Fn(&Q) -> Result<(), IpcError>,
) -> Result<Option<F>, IpcError> {
    if let Some(f) = take(q)? {
        return Ok(Some(f));
    }
    wait(q)?;
    take(q)
}

/// A frame received now (its header from `header`), or [`Next::Idle`] if none came.
fn taken<F>(frame: Option<F>, header: impl Fn(&F) -> FrameHeader, counts: InCounts) -> Next<F> {
    match frame {
        Some(frame) => Next::Frame(InFrame {
            header: header(&frame),
            start_ns: monotonic_ns(),
            counts,
            frame,
        }),
        None => Next::Idle,
    }
}

/// The newest point map (infer's input). Older queued maps are skipped, not inferred: their
/// sequence numbers are counted as dropped.
#[derive(Debug)]
pub struct NewestPointMap {
    sub: MapSubscriber,
    waiter: Waiter,
    skipped: u64,
    /// `[infer] prewarm_ms`: busy cores around the next map's due time.
    prewarm: Prewarm,
}

impl NewestPointMap {
    /// Subscribes to `velofcn/point_map`.
    pub fn open(bus: &Bus, c: &PipelineConfig) -> Result<Self> {
        Ok(Self {
            sub: MapSubscriber::new(bus, topics::POINT_MAP, POINT_MAP_PLANES, &c.ipc.point_map)?,
            waiter: Waiter::new()?,
            skipped: 0,
            prewarm: Prewarm::new(Duration::from_millis(c.infer.prewarm_ms.into()))?,
        })
    }

    /// The newest map, with the cores kept busy over `[start, end)`: waits until `start` (or `timeout`), then
    /// spins on the subscriber until `end`, then waits as usual.
    fn prewarmed(
        &mut self,
        start: Instant,
        end: Instant,
        timeout: Duration,
    ) -> Result<Option<MapSample>, IpcError> {
        if let Some(f) = self.drain()? {
            return Ok(Some(f));
        }
        let now = Instant::now();
        if now < start {
            self.waiter
                .wait_into(&[&self.sub], (start - now).min(timeout), &mut [false])?;
            if let Some(f) = self.drain()? {
                return Ok(Some(f));
            }
            if Instant::now() < start {
                return Ok(None);
            }
        }
        if Instant::now() < end {
            self.prewarm.spinning(end);
            while Instant::now() < end {
                if let Some(f) = self.drain()? {
                    return Ok(Some(f));
                }
                spin_once();
            }
            self.prewarm.stop();
        }
        self.newest_or_wait(timeout)
    }

    /// The newest map now, or the first to arrive within `timeout`.
    fn newest_or_wait(&mut self, timeout: Duration) -> Result<Option<MapSample>, IpcError> {
        take_or_wait(self, Self::drain, |s| {
            s.waiter.wait_into(&[&s.sub], timeout, &mut [false])
        })
    }

    fn drain(&mut self) -> Result<Option<MapSample>, IpcError> {
        let mut newest = None;
        while let Some(s) = self.sub.receive()? {
            if newest.is_some() {
                self.skipped += 1;
            }
            newest = Some(s);
        }
        Ok(newest)
    }
}

impl Input for NewestPointMap {
    type Frame<'a> = MapSample;

    fn next(&mut self, _: &StageEnv, timeout: Duration) -> Result<Next<MapSample>> {
        let newest = match self.prewarm.window() {
            Some((start, end)) => self.prewarmed(start, end, timeout)?,
            None => self.newest_or_wait(timeout)?,
        };
        if newest.is_some() {
            self.prewarm.arrived(Instant::now());
        }
        let counts = self.counts();
        Ok(taken(newest, |f| *f.header(), counts))
    }

    fn counts(&self) -> InCounts {
        let r = self.sub.stats();
        InCounts {
            received: r.received,
            dropped: r.dropped + self.skipped,
            rejected: r.rejected,
        }
    }
}

/// A box map and the point map of the same sequence number (detect's input).
#[derive(Debug)]
pub struct Joined {
    /// The point map.
    pub points: MapSample,
    /// The box map.
    pub boxes: MapSample,
}

/// Joins each box map with its point map by sequence number. Point maps wait in a queue no
/// longer than the topic's borrowed-sample limit allows; a box map whose point map is gone is
/// dropped and counted as unjoined.
#[derive(Debug)]
pub struct JoinBoxMap {
    points: MapSubscriber,
    boxes: MapSubscriber,
    waiter: Waiter,
    pending: VecDeque<MapSample>,
    hold: usize,
    unjoined: u64,
}

impl JoinBoxMap {
    /// Subscribes to `velofcn/point_map` and `velofcn/box_map`.
    pub fn open(bus: &Bus, c: &PipelineConfig) -> Result<Self> {
        // Holding samples counts against max_borrowed.
        let hold = c.ipc.point_map.max_borrowed.saturating_sub(1).max(1);
        Ok(Self {
            points: MapSubscriber::new(bus, topics::POINT_MAP, POINT_MAP_PLANES, &c.ipc.point_map)?,
            boxes: MapSubscriber::new(bus, topics::BOX_MAP, BOX_MAP_PLANES, &c.ipc.box_map)?,
            waiter: Waiter::new()?,
            pending: VecDeque::with_capacity(hold + 1),
            hold,
            unjoined: 0,
        })
    }

    /// The next box map that has its point map, if one is queued.
    fn join(&mut self) -> Result<Option<Joined>, IpcError> {
        while let Some(p) = self.points.receive()? {
            if self.pending.len() == self.hold {
                self.pending.pop_front();
            }
            self.pending.push_back(p);
        }
        while let Some(boxes) = self.boxes.receive()? {
            let seq = boxes.header().seq;
            while self.pending.front().is_some_and(|p| p.header().seq < seq) {
                self.pending.pop_front();
            }
            if self.pending.front().is_some_and(|p| p.header().seq == seq)
                && let Some(points) = self.pending.pop_front()
            {
                return Ok(Some(Joined { points, boxes }));
            }
            self.unjoined += 1;
            tracing::warn!(
                seq,
                unjoined = self.unjoined,
                "box map without its point map: frame dropped"
            );
        }
        Ok(None)
    }
}

impl Input for JoinBoxMap {
    type Frame<'a> = Joined;

    fn next(&mut self, _: &StageEnv, timeout: Duration) -> Result<Next<Joined>> {
        let joined = take_or_wait(self, Self::join, |s| {
            s.waiter
                .wait_into(&[&s.boxes, &s.points], timeout, &mut [false; 2])
        })?;
        let counts = self.counts();
        Ok(taken(joined, |f| *f.boxes.header(), counts))
    }

    fn counts(&self) -> InCounts {
        let (b, p) = (self.boxes.stats(), self.points.stats());
        InCounts {
            received: b.received,
            dropped: b.dropped + self.unjoined,
            rejected: b.rejected + p.rejected,
        }
    }
}

/// A map topic's publisher (ingest's point maps, infer's box maps). Its samples are loaned
/// without clearing: the task writes every element.
#[derive(Debug)]
pub struct MapOutput {
    publisher: MapPublisher,
    planes: u32,
}

impl MapOutput {
    /// The `velofcn/point_map` publisher for the config's projection.
    pub fn point_map(bus: &Bus, c: &PipelineConfig) -> Result<Self> {
        let len = point_map_len(c.projection.rows, c.projection.cols);
        Ok(Self {
            publisher: MapPublisher::new(bus, topics::POINT_MAP, len, &c.ipc.point_map)?,
            planes: POINT_MAP_PLANES as u32,
        })
    }

    /// The `velofcn/box_map` publisher for the config's projection.
    pub fn box_map(bus: &Bus, c: &PipelineConfig) -> Result<Self> {
        let len = box_map_len(c.projection.rows, c.projection.cols);
        Ok(Self {
            publisher: MapPublisher::new(bus, topics::BOX_MAP, len, &c.ipc.box_map)?,
            planes: BOX_MAP_PLANES as u32,
        })
    }
}

impl Output for MapOutput {
    type Loan = MapLoan;

    fn loan(&mut self) -> Result<MapLoan, IpcError> {
        self.publisher.loan_for_overwrite()
    }

    fn send(&mut self, mut loan: MapLoan, header: &FrameHeader) -> Result<(), IpcError> {
        let h = loan.header_mut();
        *h = *header;
        h.planes = self.planes;
        let receivers = self.publisher.send(loan)?;
        tracing::debug!(
            seq = header.seq,
            receivers,
            topic = self.publisher.topic(),
            "published"
        );
        Ok(())
    }

    fn counts(&self) -> OutCounts {
        let p = self.publisher.stats();
        OutCounts {
            published: p.published,
            dropped: p.failed + p.undelivered,
        }
    }
}

/// The detections and tracks publishers (detect). Both are published every frame, empty or
/// not, with the same header.
#[derive(Debug)]
pub struct DetectOutput {
    detections: ObjectPublisher<Detections>,
    tracks: ObjectPublisher<Tracks>,
}

impl DetectOutput {
    /// Opens `velofcn/detections` and `velofcn/tracks`.
    pub fn open(bus: &Bus, c: &PipelineConfig) -> Result<Self> {
        Ok(Self {
            detections: ObjectPublisher::<Detections>::new(
                bus,
                topics::DETECTIONS,
                &c.ipc.detections,
            )?,
            tracks: ObjectPublisher::<Tracks>::new(bus, topics::TRACKS, &c.ipc.tracks)?,
        })
    }
}

impl Output for DetectOutput {
    type Loan = (ObjectLoan<Detections>, ObjectLoan<Tracks>);

    fn loan(&mut self) -> Result<Self::Loan, IpcError> {
        Ok((self.detections.loan()?, self.tracks.loan()?))
    }

    fn send(&mut self, (mut d, mut t): Self::Loan, header: &FrameHeader) -> Result<(), IpcError> {
        let mut h = *header;
        h.planes = 0;
        *d.header_mut() = h;
        *t.header_mut() = h;
        self.detections.send(d)?;
        self.tracks.send(t)?;
        Ok(())
    }

    fn counts(&self) -> OutCounts {
        let p = self.detections.stats();
        OutCounts {
            published: p.published,
            dropped: p.failed,
        }
    }
}
