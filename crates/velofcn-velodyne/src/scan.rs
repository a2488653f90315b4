//! Points, scans, and the assembler that cuts the point stream into one scan per turn.

use std::time::{Duration, Instant};

use crate::packet::{Model, ReturnMode};

/// Return flags of a [`Point`] (a bit set).
pub mod returns {
    /// The strongest return of its firing.
    pub const STRONGEST: u8 = 1;
    /// The last return of its firing.
    pub const LAST: u8 = 2;
    /// Dual mode: the second-strongest return (the sensor sends it when the strongest is also the last).
    pub const SECOND_STRONGEST: u8 = 4;
}

/// One decoded return. Sensor frame: x forward, y left, z up, metres.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Point {
    /// Forward (m).
    pub x: f32,
    /// Left (m).
    pub y: f32,
    /// Up (m).
    pub z: f32,
    /// Calibrated intensity, 0..255.
    pub intensity: f32,
    /// Corrected range (m): raw distance times the resolution plus the laser's distance correction.
    pub distance: f32,
    /// Time after the scan's `stamp_ns` (ns); after the packet's timestamp while inside the decoder.
    pub time_ns: u32,
    /// Firing azimuth in 0.01 deg (interpolated within the block, before the laser's rotational correction).
    pub azimuth: u16,
    /// Rank of the laser by elevation, 0 = lowest.
    pub ring: u8,
    /// Laser id as ordered in the packet.
    pub laser: u8,
    /// [`returns`] flags.
    pub ret: u8,
}

/// One turn of the sensor.
///
/// Equality compares what the packets said (points, stamps, kind, counts), not [`Scan::fired_at`], which
/// depends on when the host received them: the same capture replayed twice gives equal scans.
#[derive(Clone, Debug)]
pub struct Scan {
    /// Points in firing order.
    pub points: Vec<Point>,
    /// Time of the first packet of the scan (ns since the Unix epoch): the sensor's time past the hour, put in the
    /// hour of the capture/receive clock.
    pub stamp_ns: u64,
    /// Model of the packets.
    pub model: Model,
    /// Return mode of the packets.
    pub return_mode: ReturnMode,
    /// Packets that gave points to this scan.
    pub packets: u32,
    /// Whether the scan begins and ends at an azimuth wrap, i.e. covers a whole turn. The first scan of a stream
    /// starts where the stream starts, and the last one may end before the wrap.
    pub full: bool,
    /// Whether the scan ends at an azimuth wrap (every scan but a stream's last).
    pub closed: bool,
    /// Sequence number in its source, from 0.
    pub seq: u64,
    /// When the scan's last point was fired, on the host's monotonic clock ([`Instant`] is CLOCK_MONOTONIC on
    /// Linux): the packets' own timestamps mapped by [`crate::clock::SensorClock`]. `None` when the packets were
    /// fed without a host clock ([`ScanAssembler::begin_packet`], [`crate::ScanBuilder::feed`]).
    pub fired_at: Option<Instant>,
}

impl PartialEq for Scan {
    fn eq(&self, other: &Self) -> bool {
        let Scan {
            points,
            stamp_ns,
            model,
            return_mode,
            packets,
            full,
            closed,
            seq,
            fired_at: _,
        } = self;
        *points == other.points
            && *stamp_ns == other.stamp_ns
            && *model == other.model
            && *return_mode == other.return_mode
            && *packets == other.packets
            && *full == other.full
            && *closed == other.closed
            && *seq == other.seq
    }
}

impl Scan {
    fn empty(points: Vec<Point>) -> Self {
        Scan {
            points,
            stamp_ns: 0,
            model: Model::Vlp16,
            return_mode: ReturnMode::Strongest,
            packets: 0,
            full: false,
            closed: false,
            seq: 0,
            fired_at: None,
        }
    }
}

/// Cuts a point stream into scans where the firing azimuth wraps from near 360 deg to near 0.
///
/// A wrap is a drop of the firing azimuth by more than 180 deg from one point to the next; small backward steps
/// (dual-return pairs repeat azimuths) do not cut. Buffers of scans given back with [`ScanAssembler::recycle`] are
/// reused, so a steady stream allocates nothing once warm.
#[derive(Debug)]
pub struct ScanAssembler {
    current: Scan,
    started_at_wrap: bool,
    last_azimuth: Option<u16>,
    packet_ns: u64,
    packet_counted: bool,
    ready: std::collections::VecDeque<Scan>,
    spare: Vec<Vec<Point>>,
    next_seq: u64,
    info: (Model, ReturnMode),
    /// The host clock's origin: host times are nanoseconds after it.
    origin: Instant,
    /// The current packet's firing time on the host clock (ns after `origin`).
    packet_host_ns: Option<u64>,
    /// The current scan's last point's firing time on the host clock (ns after `origin`).
    last_host_ns: Option<u64>,
}

impl Default for ScanAssembler {
    fn default() -> Self {
        Self::new()
    }
}

impl ScanAssembler {
    /// An empty assembler.
    pub fn new() -> Self {
        ScanAssembler {
            current: Scan::empty(Vec::new()),
            started_at_wrap: false,
            last_azimuth: None,
            packet_ns: 0,
            packet_counted: false,
            ready: Default::default(),
            spare: Vec::new(),
            next_seq: 0,
            info: (Model::Vlp16, ReturnMode::Strongest),
            origin: Instant::now(),
            packet_host_ns: None,
            last_host_ns: None,
        }
    }

    /// The host clock's origin: the host times given to [`ScanAssembler::begin_packet_at`] are nanoseconds after
    /// this instant.
    pub fn origin(&self) -> Instant {
        self.origin
    }

    /// Announces the packet whose points follow: its absolute time (ns) and kind. Its scan gets no host time.
    pub fn begin_packet(&mut self, packet_ns: u64, model: Model, return_mode: ReturnMode) {
        self.begin_packet_at(packet_ns, None, model, return_mode);
    }

    /// Announces the packet whose points follow: its absolute time (ns), when its first point was fired on the
    /// host clock (ns after [`ScanAssembler::origin`]; `None`: unknown), and its kind.
    pub fn begin_packet_at(
        &mut self,
        packet_ns: u64,
        host_ns: Option<u64>,
        model: Model,
        return_mode: ReturnMode,
    ) {
        self.packet_ns = packet_ns;
        self.packet_host_ns = host_ns;
        self.packet_counted = false;
        self.info = (model, return_mode);
    }

    /// Adds a point whose `time_ns` is relative to the current packet.
    #[inline]
    pub fn push(&mut self, mut p: Point) {
        if let Some(last) = self.last_azimuth
            && last > p.azimuth
            && last - p.azimuth > 18000
        {
            self.cut(true);
        }
        self.last_azimuth = Some(p.azimuth);
        if self.current.points.is_empty() {
            self.current.stamp_ns = self.packet_ns;
            (self.current.model, self.current.return_mode) = self.info;
        }
        if !self.packet_counted {
            self.current.packets += 1;
            self.packet_counted = true;
        }
        if let Some(h) = self.packet_host_ns {
            let fired = h + u64::from(p.time_ns);
            self.last_host_ns = Some(self.last_host_ns.map_or(fired, |l| l.max(fired)));
        }
        let t = self.packet_ns.saturating_sub(self.current.stamp_ns) + u64::from(p.time_ns);
        p.time_ns = u32::try_from(t).unwrap_or(u32::MAX);
        self.current.points.push(p);
    }

    fn cut(&mut self, at_wrap: bool) {
        let fresh = self.spare.pop().unwrap_or_default();
        let mut done = std::mem::replace(&mut self.current, Scan::empty(fresh));
        done.fired_at = self
            .last_host_ns
            .take()
            .map(|ns| self.origin + Duration::from_nanos(ns));
        done.full = at_wrap && self.started_at_wrap;
        done.closed = at_wrap;
        self.started_at_wrap = at_wrap;
        self.packet_counted = false;
        if done.points.is_empty() {
            self.spare.push(done.points);
            return;
        }
        done.seq = self.next_seq;
        self.next_seq += 1;
        self.ready.push_back(done);
    }

    /// Ends the stream: the scan in progress, if it has points, becomes ready (not full).
    pub fn finish(&mut self) {
        self.cut(false);
        self.last_azimuth = None;
    }

    /// Takes the oldest completed scan.
    pub fn pop(&mut self) -> Option<Scan> {
        self.ready.pop_front()
    }

    /// Gives a scan's buffer back for reuse.
    pub fn recycle(&mut self, mut scan: Scan) {
        if self.spare.len() < 4 {
            scan.points.clear();
            self.spare.push(scan.points);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn pt(azimuth: u16, time_ns: u32) -> Point {
        Point {
            azimuth,
            time_ns,
            ..Default::default()
        }
    }

    #[test]
    fn cuts_at_the_wrap_and_keeps_times() {
        let mut a = ScanAssembler::new();
        let mut az = 30000u32;
        let mut t = 1_000_000u64;
        for _ in 0..30 {
            a.begin_packet(t, Model::Vlp16, ReturnMode::Strongest);
            for k in 0..10u32 {
                a.push(pt((az % 36000) as u16, k * 100));
                az += 100;
            }
            t += 1_000;
        }
        a.finish();
        let scans: Vec<Scan> = std::iter::from_fn(|| a.pop()).collect();
        // 30000..36000 (60 points), 0..36000 (360 points) would need more; here 30000 + 3000 wraps once at 36000.
        assert_eq!(scans.len(), 2);
        assert_eq!(scans[0].points.len(), 60);
        assert!(!scans[0].full && !scans[1].full);
        assert_eq!(scans[1].points[0].azimuth, 0);
        assert_eq!(scans[1].stamp_ns, 1_000_000 + 6 * 1_000);
        // times are relative to the scan stamp: packet offset + in-packet offset
        assert_eq!(scans[1].points[15].time_ns, 1_000 + 500);
        assert_eq!(scans[1].seq, 1);
        assert_eq!(scans[0].packets, 6);
    }

    #[test]
    fn full_only_between_two_wraps() {
        let mut a = ScanAssembler::new();
        a.begin_packet(0, Model::Vlp16, ReturnMode::Strongest);
        for turn in 0..3 {
            for az in (if turn == 0 { 20000 } else { 0 }..36000).step_by(500) {
                a.push(pt(az as u16, 0));
            }
        }
        a.finish();
        let full: Vec<bool> = std::iter::from_fn(|| a.pop()).map(|s| s.full).collect();
        assert_eq!(full, vec![false, true, false]);
    }

    #[test]
    fn small_backward_steps_do_not_cut() {
        let mut a = ScanAssembler::new();
        a.begin_packet(0, Model::Vlp16, ReturnMode::Dual);
        for az in [100u16, 120, 100, 120, 140, 35990, 10] {
            a.push(pt(az, 0));
        }
        a.finish();
        let n: Vec<usize> = std::iter::from_fn(|| a.pop())
            .map(|s| s.points.len())
            .collect();
        assert_eq!(n, vec![6, 1]);
    }
}
