//! Captured frames to UDP datagrams: Ethernet (with 802.1Q tags), Linux cooked, raw IP and BSD loopback links;
//! IPv4 and IPv6; UDP.

/// A UDP datagram found in a captured frame.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Datagram<'a> {
    /// Source port.
    pub src_port: u16,
    /// Destination port.
    pub dst_port: u16,
    /// The UDP payload.
    pub payload: &'a [u8],
}

/// Why a frame gave no datagram.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum FrameError {
    /// The frame ends before its headers or its UDP length say.
    Truncated,
    /// Not IP/UDP, an IP fragment, or a link type not handled.
    Foreign,
}

/// Link layers handled (pcap LINKTYPE values).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Link {
    /// LINKTYPE_ETHERNET (1).
    Ethernet,
    /// LINKTYPE_LINUX_SLL (113).
    LinuxSll,
    /// LINKTYPE_RAW (101), LINKTYPE_IPV4 (228), LINKTYPE_IPV6 (229).
    RawIp,
    /// LINKTYPE_NULL (0) / LINKTYPE_LOOP (108): a 4-byte address family.
    Null,
    /// Anything else: every frame is foreign.
    Other,
}

impl Link {
    /// The link of a pcap-file data link.
    pub fn from_pcap(d: pcap_file::DataLink) -> Self {
        use pcap_file::DataLink as D;
        match d {
            D::ETHERNET => Link::Ethernet,
            D::LINUX_SLL => Link::LinuxSll,
            D::RAW | D::IPV4 | D::IPV6 => Link::RawIp,
            D::NULL | D::LOOP => Link::Null,
            _ => Link::Other,
        }
    }
}

fn be16(b: &[u8], at: usize) -> Result<u16, FrameError> {
    match b.get(at..at + 2) {
        Some(s) => Ok(u16::from_be_bytes([s[0], s[1]])),
        None => Err(FrameError::Truncated),
    }
}

/// Finds the UDP datagram in a frame.
pub fn udp_datagram(frame: &[u8], link: Link) -> Result<Datagram<'_>, FrameError> {
    let ip = match link {
        Link::Ethernet => {
            let mut at = 12;
            let mut ethertype = be16(frame, at)?;
            // 802.1Q / 802.1ad tags
            while ethertype == 0x8100 || ethertype == 0x88A8 {
                at += 4;
                ethertype = be16(frame, at)?;
            }
            if ethertype != 0x0800 && ethertype != 0x86DD {
                return Err(FrameError::Foreign);
            }
            &frame[at + 2..]
        }
        Link::LinuxSll => {
            let proto = be16(frame, 14)?;
            if proto != 0x0800 && proto != 0x86DD {
                return Err(FrameError::Foreign);
            }
            &frame[16..]
        }
        Link::RawIp => frame,
        Link::Null => frame.get(4..).ok_or(FrameError::Truncated)?,
        Link::Other => return Err(FrameError::Foreign),
    };
    let first = *ip.first().ok_or(FrameError::Truncated)?;
    let udp = match first >> 4 {
        4 => {
            let ihl = usize::from(first & 0x0F) * 4;
            if ihl < 20 {
                return Err(FrameError::Foreign);
            }
            if ip.len() < ihl {
                return Err(FrameError::Truncated);
            }
            let total = usize::from(be16(ip, 2)?);
            let flags_frag = be16(ip, 6)?;
            if flags_frag & 0x3FFF != 0 {
                // more fragments, or a non-first fragment
                return Err(FrameError::Foreign);
            }
            if ip[9] != 17 {
                return Err(FrameError::Foreign);
            }
            if total < ihl {
                return Err(FrameError::Foreign);
            }
            if total > ip.len() {
                return Err(FrameError::Truncated);
            }
            &ip[ihl..total]
        }
        6 => {
            if ip.len() < 40 {
                return Err(FrameError::Truncated);
            }
            if ip[6] != 17 {
                return Err(FrameError::Foreign);
            }
            let len = usize::from(be16(ip, 4)?);
            ip.get(40..40 + len).ok_or(FrameError::Truncated)?
        }
        _ => return Err(FrameError::Foreign),
    };
    let len = usize::from(be16(udp, 4)?);
    if len < 8 {
        return Err(FrameError::Foreign);
    }
    let payload = udp.get(8..len).ok_or(FrameError::Truncated)?;
    Ok(Datagram {
        src_port: be16(udp, 0)?,
        dst_port: be16(udp, 2)?,
        payload,
    })
}

/// Wraps a payload in Ethernet/IPv4/UDP headers (for tests, the encoder's pcap writer, and tools).
pub fn ethernet_ipv4_udp(payload: &[u8], src_port: u16, dst_port: u16) -> Vec<u8> {
    let mut f = Vec::with_capacity(42 + payload.len());
    f.extend_from_slice(&[0xFF; 6]);
    f.extend_from_slice(&[0x60, 0x76, 0x88, 0x00, 0x00, 0x01]);
    f.extend_from_slice(&0x0800u16.to_be_bytes());
    let total = (20 + 8 + payload.len()) as u16;
    let mut ip = [0u8; 20];
    ip[0] = 0x45;
    ip[2..4].copy_from_slice(&total.to_be_bytes());
    ip[8] = 64;
    ip[9] = 17;
    ip[12..16].copy_from_slice(&[192, 168, 1, 201]);
    ip[16..20].copy_from_slice(&[255, 255, 255, 255]);
    let mut sum = 0u32;
    for c in ip.chunks(2) {
        sum += u32::from(u16::from_be_bytes([c[0], c[1]]));
    }
    while sum > 0xFFFF {
        sum = (sum & 0xFFFF) + (sum >> 16);
    }
    ip[10..12].copy_from_slice(&(!(sum as u16)).to_be_bytes());
    f.extend_from_slice(&ip);
    f.extend_from_slice(&src_port.to_be_bytes());
    f.extend_from_slice(&dst_port.to_be_bytes());
    f.extend_from_slice(&((8 + payload.len()) as u16).to_be_bytes());
    f.extend_from_slice(&[0, 0]);
    f.extend_from_slice(payload);
    f
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn round_trip_and_rejections() {
        let payload = [7u8; 100];
        let f = ethernet_ipv4_udp(&payload, 2368, 2368);
        let d = udp_datagram(&f, Link::Ethernet).unwrap();
        assert_eq!(
            (d.src_port, d.dst_port, d.payload),
            (2368, 2368, &payload[..])
        );
        for cut in 0..f.len() {
            assert_eq!(
                udp_datagram(&f[..cut], Link::Ethernet).err(),
                Some(FrameError::Truncated),
                "cut {cut}"
            );
        }
        let mut tcp = f.clone();
        tcp[14 + 9] = 6;
        assert_eq!(udp_datagram(&tcp, Link::Ethernet), Err(FrameError::Foreign));
        let mut arp = f.clone();
        arp[12..14].copy_from_slice(&0x0806u16.to_be_bytes());
        assert_eq!(udp_datagram(&arp, Link::Ethernet), Err(FrameError::Foreign));
        let mut frag = f.clone();
        frag[14 + 6] = 0x20;
        assert_eq!(
            udp_datagram(&frag, Link::Ethernet),
            Err(FrameError::Foreign)
        );
        assert_eq!(
            udp_datagram(&f[14..], Link::RawIp).unwrap().payload,
            &payload[..]
        );
        let mut vlan = f[..12].to_vec();
        vlan.extend_from_slice(&[0x81, 0x00, 0x00, 0x05]);
        vlan.extend_from_slice(&f[12..]);
        assert_eq!(
            udp_datagram(&vlan, Link::Ethernet).unwrap().payload,
            &payload[..]
        );
    }
}
