//! Live UDP input.

use std::net::{SocketAddr, ToSocketAddrs, UdpSocket};
use std::time::{Duration, SystemTime, UNIX_EPOCH};

use super::{ScanBuilder, ScanSource, Stats};
use crate::calib::Calibration;
use crate::decode::DecoderConfig;
use crate::error::{Error, Result};
use crate::packet::{PACKET_SIZE, PacketError};
use crate::scan::Scan;

/// Scans from a UDP socket (the sensor sends data packets to port 2368).
#[derive(Debug)]
pub struct UdpSource {
    socket: UdpSocket,
    addr: SocketAddr,
    builder: ScanBuilder,
    buf: Box<[u8; PACKET_SIZE + 1]>,
}

impl UdpSource {
    /// Binds `addr` (e.g. `0.0.0.0:2368`, or `127.0.0.1:0` for an ephemeral port), default decoder settings.
    pub fn bind(addr: impl ToSocketAddrs + std::fmt::Debug, calib: &Calibration) -> Result<Self> {
        Self::with_config(addr, calib, DecoderConfig::default())
    }

    /// Binds `addr` with decoder settings.
    pub fn with_config(
        addr: impl ToSocketAddrs + std::fmt::Debug,
        calib: &Calibration,
        config: DecoderConfig,
    ) -> Result<Self> {
        let name = format!("{addr:?}");
        let socket = UdpSocket::bind(&addr).map_err(|source| Error::Udp {
            addr: name.clone(),
            source,
        })?;
        let addr = socket
            .local_addr()
            .map_err(|source| Error::Udp { addr: name, source })?;
        Ok(UdpSource {
            socket,
            addr,
            builder: ScanBuilder::new(calib, config),
            buf: Box::new([0; PACKET_SIZE + 1]),
        })
    }

    /// The bound address (with the port the system chose for port 0).
    pub fn local_addr(&self) -> SocketAddr {
        self.addr
    }

    /// How long [`ScanSource::next_scan`] waits for a datagram before returning `Ok(None)`; `None` blocks.
    pub fn set_timeout(&mut self, timeout: Option<Duration>) -> Result<()> {
        self.socket
            .set_read_timeout(timeout)
            .map_err(|source| Error::Udp {
                addr: self.addr.to_string(),
                source,
            })
    }

    /// Ends the stream: the scan in progress becomes ready, for the next `next_scan` to return.
    pub fn finish(&mut self) {
        self.builder.finish();
    }

    /// The pipeline, for its last packet error.
    pub fn builder(&self) -> &ScanBuilder {
        &self.builder
    }
}

impl ScanSource for UdpSource {
    fn next_scan(&mut self) -> Result<Option<Scan>> {
        loop {
            if let Some(s) = self.builder.pop() {
                return Ok(Some(s));
            }
            let n = match self.socket.recv(&mut self.buf[..]) {
                Ok(n) => n,
                Err(e)
                    if matches!(
                        e.kind(),
                        std::io::ErrorKind::WouldBlock | std::io::ErrorKind::TimedOut
                    ) =>
                {
                    return Ok(None);
                }
                Err(e) if e.kind() == std::io::ErrorKind::Interrupted => continue,
                Err(source) => {
                    return Err(Error::Udp {
                        addr: self.addr.to_string(),
                        source,
                    });
                }
            };
            let received_ns = u64::try_from(self.builder.origin().elapsed().as_nanos()).ok();
            let host_ns = SystemTime::now()
                .duration_since(UNIX_EPOCH)
                .map(|d| u64::try_from(d.as_nanos()).unwrap_or(u64::MAX))
                .unwrap_or(0);
            if n > PACKET_SIZE {
                // the buffer holds one byte more than a data packet: a longer datagram is no Velodyne packet
                self.builder.count_skipped(PacketError::Foreign { len: n });
                continue;
            }
            let payload = &self.buf[..n];
            self.builder.feed_at(payload, host_ns, received_ns);
            if let Some(e) = self.builder.calibration_error() {
                return Err(e);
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
