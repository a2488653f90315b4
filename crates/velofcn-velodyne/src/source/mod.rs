//! Scan sources: the [`ScanSource`] trait, the packet-to-scan pipeline shared by all sources, and its counters.

mod pcap;
mod udp;

pub use pcap::{Pace, PcapSource};
pub use udp::UdpSource;

use crate::calib::Calibration;
use crate::clock::{ClockStats, SensorClock};
use crate::decode::{Decoder, DecoderConfig};
use crate::error::{Error, Result};
use crate::packet::{self, POSITION_PACKET_SIZE, PacketError, PositionPacket};
use crate::scan::{Scan, ScanAssembler};

/// Default UDP port of data packets.
pub const DATA_PORT: u16 = 2368;
/// Default UDP port of position packets.
pub const POSITION_PORT: u16 = 8308;
/// Data packets in a row, with no packet decoded between them, whose model does not match the calibration before
/// a source fails with [`crate::Error::CalibrationMismatch`] (one odd packet is skipped and counted).
pub const MISMATCH_LIMIT: u32 = 8;

/// Something that yields scans: a pcap replay or a live socket.
pub trait ScanSource {
    /// The next complete scan; `Ok(None)` at the end of a capture, or when a live source's read timeout passes
    /// with no scan completed.
    fn next_scan(&mut self) -> Result<Option<Scan>>;
    /// Counters so far.
    fn stats(&self) -> Stats;
    /// The sensor-to-host clock mapping's counters ([`ClockStats`]), for a source that maps its packets' times
    /// onto the host clock ([`Scan::fired_at`]).
    fn clock(&self) -> Option<ClockStats> {
        None
    }
    /// Gives a scan's point buffer back for reuse (optional; saves an allocation per scan).
    fn recycle(&mut self, scan: Scan);
}

/// Packet counters: what was decoded, and what was skipped by reason.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, serde::Serialize)]
pub struct Stats {
    /// Frames or datagrams seen.
    pub frames: u64,
    /// Data packets decoded.
    pub data_packets: u64,
    /// Position packets seen and set aside (512 bytes, with or without a GPS NMEA sentence).
    pub position_packets: u64,
    /// Of those, the ones that carried an NMEA sentence (a GPS receiver is connected).
    pub nmea_sentences: u64,
    /// Points produced.
    pub points: u64,
    /// Scans produced.
    pub scans: u64,
    /// Skipped: shorter than their headers say, or than a data packet.
    pub truncated: u64,
    /// Skipped: not IP/UDP, another port, or a size that is no Velodyne packet.
    pub foreign: u64,
    /// Skipped: a block header not 0xEEFF/0xDDFF, or a rotation >= 36000.
    pub bad_header: u64,
    /// Skipped: VLS-128 or an unknown product id.
    pub unsupported_model: u64,
    /// Skipped: the model's laser count is not the calibration's.
    pub calibration_mismatch: u64,
}

impl Stats {
    /// All skipped packets (position packets are not counted as skipped).
    pub fn skipped(&self) -> u64 {
        self.truncated
            + self.foreign
            + self.bad_header
            + self.unsupported_model
            + self.calibration_mismatch
    }

    fn count(&mut self, e: &PacketError) {
        match e {
            PacketError::Truncated { .. } => self.truncated += 1,
            PacketError::Foreign { .. } => self.foreign += 1,
            PacketError::BadHeader { .. } => self.bad_header += 1,
            PacketError::UnsupportedModel { .. } => self.unsupported_model += 1,
            PacketError::CalibrationMismatch { .. } => self.calibration_mismatch += 1,
        }
    }
}

/// Puts a packet's time past the hour into the hour of a host clock reading (both ns since the Unix epoch):
/// the result is the instant nearest `host_ns` with that time past the hour. A time past the hour that is not
/// one (>= 3600 s) gives `host_ns`.
pub fn sensor_time_ns(host_ns: u64, toh_us: u32) -> u64 {
    const HOUR: u64 = 3_600_000_000_000;
    if u64::from(toh_us) >= 3_600_000_000 {
        return host_ns;
    }
    let t = host_ns / HOUR * HOUR + u64::from(toh_us) * 1000;
    if t > host_ns.saturating_add(HOUR / 2) {
        t.saturating_sub(HOUR)
    } else if t.saturating_add(HOUR / 2) < host_ns {
        t + HOUR
    } else {
        t
    }
}

/// Datagrams to scans: decoder, assembler and counters. Every source is one of these fed by a reader; ingest
/// code that has its own socket loop can use it directly.
#[derive(Debug)]
pub struct ScanBuilder {
    decoder: Decoder,
    assembler: ScanAssembler,
    stats: Stats,
    /// The last packet error, for messages ("why are there no scans?").
    pub last_error: Option<PacketError>,
    /// Calibration mismatches since the last decoded data packet.
    mismatch_run: u32,
    /// The last position packet's bytes (a fixed buffer: feeding allocates nothing).
    position: Option<[u8; POSITION_PACKET_SIZE]>,
    /// Sensor time to host time.
    clock: SensorClock,
}

impl ScanBuilder {
    /// A builder for `calib`.
    pub fn new(calib: &Calibration, config: DecoderConfig) -> Self {
        ScanBuilder {
            decoder: Decoder::new(calib, config),
            assembler: ScanAssembler::new(),
            stats: Stats::default(),
            last_error: None,
            mismatch_run: 0,
            position: None,
            clock: SensorClock::new(),
        }
    }

    /// Feeds one UDP payload received at `host_ns` (ns since the Unix epoch). Position packets are counted and
    /// set aside; bad packets are counted by reason. Returns whether it was a decoded data packet. Its scan gets
    /// no host time ([`Scan::fired_at`] is `None`): see [`ScanBuilder::feed_at`].
    pub fn feed(&mut self, payload: &[u8], host_ns: u64) -> bool {
        self.feed_at(payload, host_ns, None)
    }

    /// [`ScanBuilder::feed`] with the time the payload was received on the host's monotonic clock, in ns after
    /// [`ScanBuilder::origin`] (`Some(builder.origin().elapsed())` for a live socket; the record's due time on
    /// the replay clock for a capture). The packets' own timestamps are then mapped onto that clock
    /// ([`SensorClock`]: hour unwrap, minimum-delay offset, jumps; position packets give the PPS status), and
    /// each scan's [`Scan::fired_at`] is when its last point was fired.
    pub fn feed_at(&mut self, payload: &[u8], host_ns: u64, received_ns: Option<u64>) -> bool {
        self.stats.frames += 1;
        if let Some(p) = packet::position(payload) {
            self.stats.position_packets += 1;
            self.stats.nmea_sentences += u64::from(p.nmea.is_some());
            if let Some(r) = received_ns {
                self.clock.observe_pps(p.pps_status, r);
            }
            let mut bytes = [0u8; POSITION_PACKET_SIZE];
            bytes.copy_from_slice(payload);
            self.position = Some(bytes);
            return false;
        }
        let info = match self.decoder.inspect(payload) {
            Ok(i) => i,
            Err(e) => {
                if matches!(e, PacketError::CalibrationMismatch { .. }) {
                    self.mismatch_run += 1;
                }
                self.stats.count(&e);
                self.last_error = Some(e);
                return false;
            }
        };
        self.mismatch_run = 0;
        let packet_ns = sensor_time_ns(host_ns, info.toh_us);
        let fired_ns = received_ns.and_then(|r| self.clock.observe(info.toh_us, r));
        self.assembler
            .begin_packet_at(packet_ns, fired_ns, info.model, info.return_mode);
        let assembler = &mut self.assembler;
        let mut n = 0u64;
        // inspect() passed, so decode() cannot fail.
        let _ = self.decoder.decode(payload, |p| {
            n += 1;
            assembler.push(p)
        });
        self.stats.points += n;
        self.stats.data_packets += 1;
        true
    }

    /// The host clock's origin: the times given to [`ScanBuilder::feed_at`] are nanoseconds after it.
    pub fn origin(&self) -> std::time::Instant {
        self.assembler.origin()
    }

    /// The sensor-to-host clock mapping: offset, hour wraps, jumps, PPS status.
    pub fn clock(&self) -> ClockStats {
        self.clock.stats()
    }

    /// The last position packet fed: its timestamp, PPS status and NMEA sentence (if any).
    pub fn last_position(&self) -> Option<PositionPacket<'_>> {
        self.position.as_ref().and_then(|b| packet::position(b))
    }

    /// The error of a stream whose packets do not match the calibration: `Some` once [`MISMATCH_LIMIT`] data
    /// packets in a row were of a model with another laser count. The sources return it from `next_scan`.
    pub fn calibration_error(&self) -> Option<Error> {
        match self.last_error {
            Some(PacketError::CalibrationMismatch {
                model,
                calibration_lasers,
            }) if self.mismatch_run >= MISMATCH_LIMIT => Some(Error::CalibrationMismatch {
                model,
                calibration_lasers,
            }),
            _ => None,
        }
    }

    /// Counts a frame that carried no datagram, or a datagram for another port.
    pub fn count_skipped(&mut self, e: PacketError) {
        self.stats.frames += 1;
        self.stats.count(&e);
        self.last_error = Some(e);
    }

    /// Ends the stream: the scan in progress becomes ready.
    pub fn finish(&mut self) {
        self.assembler.finish();
    }

    /// Takes the oldest completed scan.
    pub fn pop(&mut self) -> Option<Scan> {
        let s = self.assembler.pop();
        if s.is_some() {
            self.stats.scans += 1;
        }
        s
    }

    /// Gives a scan's buffer back.
    pub fn recycle(&mut self, scan: Scan) {
        self.assembler.recycle(scan);
    }

    /// Counters so far.
    pub fn stats(&self) -> Stats {
        self.stats
    }

    /// The decoder.
    pub fn decoder(&self) -> &Decoder {
        &self.decoder
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sensor_time_lands_in_the_nearest_hour() {
        const H: u64 = 3_600_000_000_000;
        let host = 100 * H + 10 * 60 * 1_000_000_000; // 10 min past
        assert_eq!(
            sensor_time_ns(host, 11 * 60 * 1_000_000),
            100 * H + 11 * 60 * 1_000_000_000
        );
        // sensor just before its hour wrapped, host just after: previous hour
        assert_eq!(
            sensor_time_ns(100 * H + 1_000, 3_599_999_999),
            99 * H + 3_599_999_999_000
        );
        // host just before the hour, sensor already wrapped: next hour
        assert_eq!(sensor_time_ns(101 * H - 1_000, 5), 101 * H + 5_000);
        assert_eq!(sensor_time_ns(host, 3_600_000_000), host);
    }
}
