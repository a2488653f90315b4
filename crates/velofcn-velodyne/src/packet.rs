//! The 1206-byte data packet: layout, block headers, factory bytes, model and return mode.
//!
//! Layout (all Velodyne models handled here): 12 blocks of 100 bytes, each a little-endian u16 header
//! (0xEEFF upper / 0xDDFF lower), a u16 rotation in 0.01 deg, then 32 returns of (u16 distance, u8 intensity);
//! then a u32 timestamp in microseconds past the hour and two factory bytes (return mode, product id).
//! An HDL-64E puts rotating status bytes where the others put factory bytes; it is known by its 0xDDFF blocks.

use std::fmt;

/// Size of a data packet's UDP payload.
pub const PACKET_SIZE: usize = 1206;
/// Size of a position (GPS/NMEA) packet's UDP payload.
pub const POSITION_PACKET_SIZE: usize = 512;
/// Byte offset of a position packet's timestamp (u32, microseconds past the hour).
pub const POSITION_TIMESTAMP_OFFSET: usize = 198;
/// Byte offset of a position packet's NMEA sentence (`$GPRMC,...`; all zeros without a GPS receiver).
pub const NMEA_OFFSET: usize = 206;
/// Blocks per packet.
pub const BLOCKS: usize = 12;
/// Bytes per block.
pub const BLOCK_SIZE: usize = 100;
/// Returns per block.
pub const RETURNS_PER_BLOCK: usize = 32;
/// Header of an upper block (lasers 0-31), as a little-endian u16.
pub const UPPER_BANK: u16 = 0xEEFF;
/// Header of an HDL-64E lower block (lasers 32-63), as a little-endian u16. VLS-128 uses it too.
pub const LOWER_BANK: u16 = 0xDDFF;
/// Byte offset of the timestamp (u32, microseconds past the hour).
pub const TIMESTAMP_OFFSET: usize = 1200;
/// Rotation values are in 0.01 deg and must be below this.
pub const ROTATION_MAX: u16 = 36000;

/// A sensor model.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize)]
pub enum Model {
    /// HDL-64E S2/S2.1/S3: 64 lasers, upper and lower blocks, no product byte.
    Hdl64e,
    /// HDL-32E (product id 0x21).
    Hdl32e,
    /// VLP-16 and its Puck LITE / Hi-Res variants (product ids 0x22, 0x23, 0x24): two firings per block.
    Vlp16,
    /// VLP-32C (product id 0x28).
    Vlp32c,
}

impl Model {
    /// Number of lasers.
    pub const fn lasers(self) -> usize {
        match self {
            Model::Hdl64e => 64,
            Model::Hdl32e | Model::Vlp32c => 32,
            Model::Vlp16 => 16,
        }
    }

    /// Human name, as Velodyne writes it.
    pub const fn name(self) -> &'static str {
        match self {
            Model::Hdl64e => "HDL-64E",
            Model::Hdl32e => "HDL-32E",
            Model::Vlp16 => "VLP-16",
            Model::Vlp32c => "VLP-32C",
        }
    }
}

impl fmt::Display for Model {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

/// Which returns a packet carries (factory byte 1204).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize)]
pub enum ReturnMode {
    /// 0x37: the strongest return of each firing.
    Strongest,
    /// 0x38: the last return of each firing.
    Last,
    /// 0x39: both; blocks come in pairs (last, then strongest) with the same azimuth.
    Dual,
}

impl ReturnMode {
    /// The factory byte for this mode.
    pub const fn byte(self) -> u8 {
        match self {
            ReturnMode::Strongest => 0x37,
            ReturnMode::Last => 0x38,
            ReturnMode::Dual => 0x39,
        }
    }

    /// The mode for a factory byte, if it is one.
    pub const fn from_byte(b: u8) -> Option<Self> {
        match b {
            0x37 => Some(ReturnMode::Strongest),
            0x38 => Some(ReturnMode::Last),
            0x39 => Some(ReturnMode::Dual),
            _ => None,
        }
    }
}

/// Product id of the VLS-128 (Alpha Prime), recognised and rejected.
pub const PRODUCT_VLS128: u8 = 0xA1;

/// Why a data packet was not decoded.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum PacketError {
    /// Fewer bytes than a data packet.
    Truncated {
        /// bytes received
        len: usize,
    },
    /// More bytes than a data packet, or a datagram that is no Velodyne packet.
    Foreign {
        /// bytes received
        len: usize,
    },
    /// A block header is neither 0xEEFF nor 0xDDFF, or a rotation is out of range.
    BadHeader {
        /// block index 0..12
        block: usize,
        /// the header or rotation found
        value: u16,
    },
    /// A model this decoder does not decode (VLS-128, or an unknown product id).
    UnsupportedModel {
        /// the product id byte (1205)
        product_id: u8,
    },
    /// The packet's model has another laser count than the calibration.
    CalibrationMismatch {
        /// the packet's model
        model: Model,
        /// lasers in the calibration
        calibration_lasers: usize,
    },
}

impl fmt::Display for PacketError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match *self {
            PacketError::Truncated { len } => write!(f, "truncated packet: {len} of {PACKET_SIZE} bytes"),
            PacketError::Foreign { len } => write!(f, "not a Velodyne data packet ({len} bytes)"),
            PacketError::BadHeader { block, value } => {
                write!(f, "block {block}: bad header or rotation 0x{value:04X}")
            }
            PacketError::UnsupportedModel { product_id: PRODUCT_VLS128 } => f.write_str(
                "VLS-128 packet (product id 0xA1): its 0xFFDD blocks are not HDL-64E lower blocks, and this decoder does not support the VLS-128",
            ),
            PacketError::UnsupportedModel { product_id } => {
                write!(f, "unsupported product id 0x{product_id:02X}")
            }
            PacketError::CalibrationMismatch { model, calibration_lasers } => write!(
                f,
                "{model} packet ({} lasers) but a {calibration_lasers}-laser calibration",
                model.lasers()
            ),
        }
    }
}

impl std::error::Error for PacketError {}

/// What the header check found in a valid data packet.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct PacketInfo {
    /// The model.
    pub model: Model,
    /// The return mode.
    pub return_mode: ReturnMode,
    /// Microseconds past the hour (bytes 1200..1204).
    pub toh_us: u32,
}

/// A position packet (512 bytes, port 8308): the sensor's clock, and the GPS receiver's NMEA sentence when one is
/// connected. A sensor without GPS sends them too, with the sentence all zeros.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct PositionPacket<'a> {
    /// Microseconds past the hour (bytes 198..202).
    pub toh_us: u32,
    /// PPS status (byte 202): 0 none, 1 synchronizing, 2 locked, 3 error.
    pub pps_status: u8,
    /// The NMEA sentence (from byte 206 to its first NUL, line end trimmed), `None` when absent (all zeros) or
    /// not ASCII text.
    pub nmea: Option<&'a str>,
}

/// Reads a position packet: any 512-byte payload is one, with or without its NMEA sentence.
pub fn position(payload: &[u8]) -> Option<PositionPacket<'_>> {
    if payload.len() != POSITION_PACKET_SIZE {
        return None;
    }
    let at = POSITION_TIMESTAMP_OFFSET;
    let toh_us = u32::from_le_bytes([
        payload[at],
        payload[at + 1],
        payload[at + 2],
        payload[at + 3],
    ]);
    let text = &payload[NMEA_OFFSET..];
    let end = text.iter().position(|&b| b == 0).unwrap_or(text.len());
    let nmea = std::str::from_utf8(&text[..end])
        .ok()
        .map(str::trim_end)
        .filter(|s| !s.is_empty() && s.is_ascii());
    Some(PositionPacket {
        toh_us,
        pps_status: payload[at + 4],
        nmea,
    })
}

/// Reads a little-endian u16 at `at`; the caller guarantees `at + 2 <= b.len()`.
#[inline(always)]
pub(crate) fn u16_at(b: &[u8], at: usize) -> u16 {
    u16::from_le_bytes([b[at], b[at + 1]])
}

/// Checks size, block headers and rotations, and finds the model from the factory bytes.
///
/// `hdl64_mode` is the return mode assumed for an HDL-64E, whose packets carry status bytes, not a mode byte.
/// `calib_lasers` disambiguates a packet with only upper blocks and no known product id (old HDL-32E firmware
/// writes zeros there): 32 lasers means HDL-32E, 16 means VLP-16.
pub fn inspect(
    payload: &[u8],
    hdl64_mode: ReturnMode,
    calib_lasers: usize,
) -> Result<PacketInfo, PacketError> {
    if payload.len() < PACKET_SIZE {
        return Err(PacketError::Truncated { len: payload.len() });
    }
    if payload.len() > PACKET_SIZE {
        return Err(PacketError::Foreign { len: payload.len() });
    }
    let product = payload[1205];
    let mode_byte = payload[1204];
    let mode = ReturnMode::from_byte(mode_byte);
    // The factory bytes are checked first: a VLS-128 has 0xDDFF blocks too (and 0xCCFF/0xBBFF ones).
    if product == PRODUCT_VLS128 && mode.is_some() {
        return Err(PacketError::UnsupportedModel {
            product_id: product,
        });
    }
    let mut lower = false;
    for block in 0..BLOCKS {
        let at = block * BLOCK_SIZE;
        let header = u16_at(payload, at);
        match header {
            UPPER_BANK => {}
            LOWER_BANK => lower = true,
            value => return Err(PacketError::BadHeader { block, value }),
        }
        let rotation = u16_at(payload, at + 2);
        if rotation >= ROTATION_MAX {
            return Err(PacketError::BadHeader {
                block,
                value: rotation,
            });
        }
    }
    let toh_us = u32::from_le_bytes([payload[1200], payload[1201], payload[1202], payload[1203]]);
    let known = match product {
        0x21 => Some(Model::Hdl32e),
        0x22..=0x24 => Some(Model::Vlp16),
        0x28 => Some(Model::Vlp32c),
        _ => None,
    };
    // An HDL-64E writes rotating status bytes (an ASCII type, then a value) where the others write factory
    // bytes, so its "product" byte can be anything: lower blocks decide.
    let (model, return_mode) = match (known, mode) {
        _ if lower => (Model::Hdl64e, hdl64_mode),
        (Some(m), Some(r)) => (m, r),
        (Some(m), None) => (m, ReturnMode::Strongest),
        (None, _) => match calib_lasers {
            32 => (Model::Hdl32e, ReturnMode::Strongest),
            16 => (Model::Vlp16, ReturnMode::Strongest),
            _ => {
                return Err(PacketError::UnsupportedModel {
                    product_id: product,
                });
            }
        },
    };
    // The calibration is of one model: a packet of a model with another laser count would be decoded with the
    // wrong lasers' corrections (fewer lasers) or could not be (more).
    if model.lasers() != calib_lasers {
        return Err(PacketError::CalibrationMismatch {
            model,
            calibration_lasers: calib_lasers,
        });
    }
    Ok(PacketInfo {
        model,
        return_mode,
        toh_us,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn packet(product: u8, mode: u8, lower_every: Option<usize>) -> Vec<u8> {
        let mut p = vec![0u8; PACKET_SIZE];
        for b in 0..BLOCKS {
            let h = match lower_every {
                Some(n) if b % n == 1 => LOWER_BANK,
                _ => UPPER_BANK,
            };
            p[b * BLOCK_SIZE..b * BLOCK_SIZE + 2].copy_from_slice(&h.to_le_bytes());
            p[b * BLOCK_SIZE + 2..b * BLOCK_SIZE + 4]
                .copy_from_slice(&((b as u16) * 20).to_le_bytes());
        }
        p[1204] = mode;
        p[1205] = product;
        p
    }

    #[test]
    fn models_from_factory_bytes() {
        let i = inspect(&packet(0x22, 0x39, None), ReturnMode::Strongest, 16).unwrap();
        assert_eq!((i.model, i.return_mode), (Model::Vlp16, ReturnMode::Dual));
        let i = inspect(&packet(0x28, 0x37, None), ReturnMode::Strongest, 32).unwrap();
        assert_eq!(
            (i.model, i.return_mode),
            (Model::Vlp32c, ReturnMode::Strongest)
        );
        let i = inspect(&packet(0x21, 0x38, None), ReturnMode::Strongest, 32).unwrap();
        assert_eq!((i.model, i.return_mode), (Model::Hdl32e, ReturnMode::Last));
        // HDL-64E: status bytes, lower blocks.
        let i = inspect(&packet(7, b'H', Some(2)), ReturnMode::Last, 64).unwrap();
        assert_eq!((i.model, i.return_mode), (Model::Hdl64e, ReturnMode::Last));
        // whatever the status value byte, even a product id
        let i = inspect(&packet(0x22, b'M', Some(2)), ReturnMode::Strongest, 64).unwrap();
        assert_eq!(i.model, Model::Hdl64e);
    }

    #[test]
    fn position_packets_with_and_without_nmea() {
        let mut p = vec![0u8; POSITION_PACKET_SIZE];
        p[198..202].copy_from_slice(&1_234_567u32.to_le_bytes());
        p[202] = 2;
        // no GPS: the sentence is all zeros, the timestamp is still there
        assert_eq!(
            position(&p),
            Some(PositionPacket {
                toh_us: 1_234_567,
                pps_status: 2,
                nmea: None
            })
        );
        let s =
            b"$GPRMC,081802.00,A,3649.7478558,N,00224.4542928,W,0.034,212.5,210116,0.0,E,A*2B\r\n";
        p[206..206 + s.len()].copy_from_slice(s);
        let got = position(&p).unwrap();
        assert_eq!(got.toh_us, 1_234_567);
        assert!(
            got.nmea.unwrap().starts_with("$GPRMC,081802.00") && got.nmea.unwrap().ends_with("*2B")
        );
        assert_eq!(position(&p[..511]), None);
    }

    #[test]
    fn vls128_is_rejected_even_with_lower_blocks() {
        let e = inspect(
            &packet(PRODUCT_VLS128, 0x37, Some(2)),
            ReturnMode::Strongest,
            64,
        )
        .unwrap_err();
        assert_eq!(e, PacketError::UnsupportedModel { product_id: 0xA1 });
        assert!(e.to_string().contains("VLS-128"));
        // VLS-128 banks 0xCCFF/0xBBFF are not taken for bad headers first
        let mut p = packet(PRODUCT_VLS128, 0x38, None);
        p[200..202].copy_from_slice(&0xCCFFu16.to_le_bytes());
        assert_eq!(
            inspect(&p, ReturnMode::Strongest, 64),
            Err(PacketError::UnsupportedModel { product_id: 0xA1 })
        );
    }

    #[test]
    fn sizes_headers_and_calibration() {
        let p = packet(0x22, 0x37, None);
        assert_eq!(
            inspect(&p[..1205], ReturnMode::Strongest, 16),
            Err(PacketError::Truncated { len: 1205 })
        );
        let mut long = p.clone();
        long.push(0);
        assert_eq!(
            inspect(&long, ReturnMode::Strongest, 16),
            Err(PacketError::Foreign { len: 1207 })
        );
        let mut bad = p.clone();
        bad[500] = 0x12;
        assert_eq!(
            inspect(&bad, ReturnMode::Strongest, 16),
            Err(PacketError::BadHeader {
                block: 5,
                value: 0xEE12
            })
        );
        let mut rot = p.clone();
        rot[302..304].copy_from_slice(&36000u16.to_le_bytes());
        assert_eq!(
            inspect(&rot, ReturnMode::Strongest, 16),
            Err(PacketError::BadHeader {
                block: 3,
                value: 36000
            })
        );
        assert!(matches!(
            inspect(&packet(0x28, 0x37, None), ReturnMode::Strongest, 16),
            Err(PacketError::CalibrationMismatch {
                model: Model::Vlp32c,
                calibration_lasers: 16
            })
        ));
        // fewer lasers than the calibration is a mismatch too (a VLP-16 with an HDL-64E calibration)
        let e = inspect(&packet(0x22, 0x37, None), ReturnMode::Strongest, 64).unwrap_err();
        assert_eq!(
            e,
            PacketError::CalibrationMismatch {
                model: Model::Vlp16,
                calibration_lasers: 64
            }
        );
        assert_eq!(
            e.to_string(),
            "VLP-16 packet (16 lasers) but a 64-laser calibration"
        );
    }
}
