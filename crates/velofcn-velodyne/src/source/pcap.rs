//! pcap replay.

use std::fs::File;
use std::io::BufReader;
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use pcap_file::pcap::PcapReader;

use super::{DATA_PORT, ScanBuilder, ScanSource, Stats};
use crate::calib::Calibration;
use crate::decode::DecoderConfig;
use crate::error::{Error, Result};
use crate::net::{FrameError, Link, udp_datagram};
use crate::packet::{PACKET_SIZE, POSITION_PACKET_SIZE, PacketError};
use crate::scan::Scan;

/// Replay speed.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Pace {
    /// Packets are delivered at the capture's own pace (its record timestamps). Each record is received, on
    /// the host's monotonic clock, when it is due on the replay clock (the first record when it was read, the
    /// others its capture time later), and the scans' [`Scan::fired_at`] are the packets' own timestamps mapped
    /// onto that clock, as a live sensor's are.
    Recorded,
    /// As fast as the decoder goes. The replay clock is the same, so [`Scan::fired_at`] runs ahead of the
    /// host's clock.
    Max,
}

/// Scans from a pcap capture of Velodyne packets.
pub struct PcapSource {
    reader: PcapReader<BufReader<File>>,
    path: PathBuf,
    link: Link,
    builder: ScanBuilder,
    pace: Pace,
    port: Option<u16>,
    clock: Option<(Instant, Duration)>,
    records: u64,
    bytes: u64,
    done: bool,
}

impl std::fmt::Debug for PcapSource {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("PcapSource")
            .field("path", &self.path)
            .field("stats", &self.builder.stats())
            .finish()
    }
}

impl PcapSource {
    /// Opens `path` with default decoder settings, taking data packets sent to port 2368.
    pub fn open(path: impl AsRef<Path>, calib: &Calibration, pace: Pace) -> Result<Self> {
        Self::with_config(path, calib, pace, DecoderConfig::default(), Some(DATA_PORT))
    }

    /// Opens `path`; `port` filters data packets by destination port (`None`: any port, by size alone).
    pub fn with_config(
        path: impl AsRef<Path>,
        calib: &Calibration,
        pace: Pace,
        config: DecoderConfig,
        port: Option<u16>,
    ) -> Result<Self> {
        let path = path.as_ref().to_path_buf();
        let file = File::open(&path).map_err(|source| Error::Io {
            path: path.clone(),
            source,
        })?;
        let reader = PcapReader::new(BufReader::new(file)).map_err(|e| Error::Pcap {
            path: path.clone(),
            message: e.to_string(),
        })?;
        let link = Link::from_pcap(reader.header().datalink);
        Ok(PcapSource {
            reader,
            path,
            link,
            builder: ScanBuilder::new(calib, config),
            pace,
            port,
            clock: None,
            records: 0,
            bytes: 24,
            done: false,
        })
    }

    /// Bytes of the file read so far (for progress bars).
    pub fn bytes_read(&self) -> u64 {
        self.bytes
    }

    /// The pipeline, for its last packet error.
    pub fn builder(&self) -> &ScanBuilder {
        &self.builder
    }

    /// The instant record `ts` is due on the replay clock (ns after the builder's origin): the first record fed
    /// is due when it is read, each later one `ts - first` after it. At [`Pace::Recorded`] this sleeps until
    /// then; at [`Pace::Max`] the replay clock runs ahead of the host's (its stamps lie in the future).
    fn replay_due(
        pace: Pace,
        clock: &mut Option<(Instant, Duration)>,
        origin: Instant,
        ts: Duration,
    ) -> u64 {
        let (start, first) = *clock.get_or_insert_with(|| (Instant::now(), ts));
        let due = start + ts.saturating_sub(first);
        if pace == Pace::Recorded {
            let now = Instant::now();
            if due > now {
                std::thread::sleep(due - now);
            }
        }
        u64::try_from(due.saturating_duration_since(origin).as_nanos()).unwrap_or(u64::MAX)
    }

    /// Reads one record; false at the end of the capture.
    fn step(&mut self) -> Result<bool> {
        let packet = match self.reader.next_packet() {
            None => return Ok(false),
            Some(Ok(p)) => p,
            Some(Err(pcap_file::PcapError::IoError(e)))
                if e.kind() == std::io::ErrorKind::UnexpectedEof =>
            {
                // the capture ends inside a record
                self.builder
                    .count_skipped(PacketError::Truncated { len: 0 });
                return Ok(false);
            }
            Some(Err(e)) => {
                return Err(Error::Pcap {
                    path: self.path.clone(),
                    message: format!("record {}: {e}", self.records),
                });
            }
        };
        self.records += 1;
        self.bytes += 16 + packet.data.len() as u64;
        let ts = packet.timestamp;
        let host_ns = u64::try_from(ts.as_nanos()).unwrap_or(u64::MAX);
        let snapped = (packet.data.len() as u64) < u64::from(packet.orig_len);
        let frame = packet.data;
        let skip = |e| Some(e);
        let verdict = match udp_datagram(&frame, self.link) {
            Err(FrameError::Truncated) => skip(PacketError::Truncated { len: frame.len() }),
            Err(FrameError::Foreign) if snapped => {
                skip(PacketError::Truncated { len: frame.len() })
            }
            Err(FrameError::Foreign) => skip(PacketError::Foreign { len: frame.len() }),
            Ok(d) if d.payload.len() == POSITION_PACKET_SIZE => None,
            Ok(d) if self.port.is_some_and(|p| p != d.dst_port) => skip(PacketError::Foreign {
                len: d.payload.len(),
            }),
            Ok(d) if d.payload.len() != PACKET_SIZE && self.port.is_none() => {
                skip(PacketError::Foreign {
                    len: d.payload.len(),
                })
            }
            Ok(_) => None,
        };
        if let Some(e) = verdict {
            self.builder.count_skipped(e);
            return Ok(true);
        }
        let due_ns = Self::replay_due(self.pace, &mut self.clock, self.builder.origin(), ts);
        if let Ok(d) = udp_datagram(&frame, self.link) {
            // The record's own time is the receive time of the capture; the replay clock is the host's.
            self.builder.feed_at(d.payload, host_ns, Some(due_ns));
            if let Some(e) = self.builder.calibration_error() {
                return Err(e);
            }
        }
        Ok(true)
    }
}

impl ScanSource for PcapSource {
    fn next_scan(&mut self) -> Result<Option<Scan>> {
        loop {
            if let Some(s) = self.builder.pop() {
                return Ok(Some(s));
            }
            if self.done {
                return Ok(None);
            }
            if !self.step()? {
                self.done = true;
                self.builder.finish();
            }
        }
    }

    fn stats(&self) -> Stats {
        self.builder.stats()
    }

    fn clock(&self) -> Option<crate::clock::ClockStats> {
        Some(self.builder.clock())
    }

    fn recycle(&mut self, scan: Scan) {
        self.builder.recycle(scan);
    }
}
