//! Shared test helpers: data paths, a PCD reader, nearest-point matching.
#![allow(dead_code)]

use std::collections::HashMap;
use std::path::PathBuf;

use velofcn_velodyne::{Calibration, DecoderConfig, Pace, PcapSource, Scan, ScanSource, Stats};

pub fn data(rel: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("fixtures")
        .join(rel)
}

pub fn calib(name: &str) -> Calibration {
    Calibration::load(data(&format!("calibration/{name}"))).unwrap()
}

pub fn decode_all(pcap: &str, calib_name: &str, config: DecoderConfig) -> (Vec<Scan>, Stats) {
    let c = calib(calib_name);
    let mut src = PcapSource::with_config(
        data(&format!("pcap/{pcap}")),
        &c,
        Pace::Max,
        config,
        Some(2368),
    )
    .unwrap();
    let mut scans = Vec::new();
    while let Some(s) = src.next_scan().unwrap() {
        scans.push(s);
    }
    (scans, src.stats())
}

/// A binary PCD file's text header and its binary body.
pub fn read_pcd(rel: &str) -> (String, Vec<u8>) {
    let bytes = std::fs::read(data(rel)).unwrap();
    let marker = b"DATA binary\n";
    let at = bytes
        .windows(marker.len())
        .position(|w| w == marker)
        .unwrap();
    let header = std::str::from_utf8(&bytes[..at]).unwrap().to_string();
    (header, bytes[at + marker.len()..].to_vec())
}

/// x, y, z of every point of a binary PCD file (fields x y z first, any others after).
pub fn read_pcd_xyz(rel: &str) -> Vec<[f32; 3]> {
    let (header, body) = read_pcd(rel);
    let header = header.as_str();
    let mut sizes = Vec::new();
    let mut fields = Vec::new();
    let mut points = 0usize;
    for line in header.lines() {
        let mut it = line.split_whitespace();
        match it.next() {
            Some("FIELDS") => fields = it.map(str::to_string).collect(),
            Some("SIZE") => sizes = it.map(|s| s.parse::<usize>().unwrap()).collect(),
            Some("POINTS") => points = it.next().unwrap().parse().unwrap(),
            _ => {}
        }
    }
    assert_eq!(&fields[..3], &["x", "y", "z"]);
    let stride: usize = sizes.iter().sum();
    assert_eq!(body.len(), stride * points);
    body.chunks_exact(stride)
        .map(|r| {
            let f =
                |i: usize| f32::from_le_bytes([r[4 * i], r[4 * i + 1], r[4 * i + 2], r[4 * i + 3]]);
            [f(0), f(1), f(2)]
        })
        .collect()
}

/// For each expected point, the distance to the nearest decoded point (within `radius`; `f32::INFINITY` if
/// none), and how many expected points share their nearest decoded point with another.
pub fn match_nearest(expected: &[[f32; 3]], got: &[[f32; 3]], radius: f32) -> (Vec<f32>, usize) {
    let cell = |p: &[f32; 3]| {
        [
            (p[0] / radius).floor() as i64,
            (p[1] / radius).floor() as i64,
            (p[2] / radius).floor() as i64,
        ]
    };
    let mut grid: HashMap<[i64; 3], Vec<usize>> = HashMap::new();
    for (i, p) in got.iter().enumerate() {
        grid.entry(cell(p)).or_default().push(i);
    }
    let mut used: HashMap<usize, usize> = HashMap::new();
    let dists = expected
        .iter()
        .map(|e| {
            let c = cell(e);
            let mut best = (f32::INFINITY, usize::MAX);
            for dx in -1..=1 {
                for dy in -1..=1 {
                    for dz in -1..=1 {
                        if let Some(v) = grid.get(&[c[0] + dx, c[1] + dy, c[2] + dz]) {
                            for &i in v {
                                let g = got[i];
                                let d = ((g[0] - e[0]).powi(2)
                                    + (g[1] - e[1]).powi(2)
                                    + (g[2] - e[2]).powi(2))
                                .sqrt();
                                if d < best.0 {
                                    best = (d, i);
                                }
                            }
                        }
                    }
                }
            }
            if best.1 != usize::MAX {
                *used.entry(best.1).or_default() += 1;
            }
            best.0
        })
        .collect();
    let shared = used.values().filter(|&&n| n > 1).map(|&n| n - 1).sum();
    (dists, shared)
}

/// UDP payloads and record times (ns) of a capture's frames, in order.
pub fn payloads(pcap: &str) -> Vec<(Vec<u8>, u64)> {
    let f = std::fs::File::open(data(&format!("pcap/{pcap}"))).unwrap();
    let mut r = pcap_file::pcap::PcapReader::new(f).unwrap();
    let mut out = Vec::new();
    while let Some(p) = r.next_packet() {
        let p = p.unwrap();
        let d = velofcn_velodyne::net::udp_datagram(&p.data, velofcn_velodyne::net::Link::Ethernet)
            .unwrap();
        out.push((d.payload.to_vec(), p.timestamp.as_nanos() as u64));
    }
    out
}

/// One point of nebula's VLP-16 PCD (fields x y z intensity return_type channel azimuth elevation distance time).
#[derive(Clone, Copy, Debug)]
pub struct NebulaPoint {
    pub xyz: [f32; 3],
    pub intensity: u8,
    pub return_type: u8,
    pub channel: u16,
    pub azimuth_rad: f32,
    pub distance: f32,
}

pub fn read_pcd_vlp16(rel: &str) -> Vec<NebulaPoint> {
    let (header, body) = read_pcd(rel);
    assert!(header.contains(
        "FIELDS x y z intensity return_type channel azimuth elevation distance time_stamp"
    ));
    let f = |r: &[u8], o: usize| f32::from_le_bytes([r[o], r[o + 1], r[o + 2], r[o + 3]]);
    body.chunks_exact(32)
        .map(|r| NebulaPoint {
            xyz: [f(r, 0), f(r, 4), f(r, 8)],
            intensity: r[12],
            return_type: r[13],
            channel: u16::from_le_bytes([r[14], r[15]]),
            azimuth_rad: f(r, 16),
            distance: f(r, 24),
        })
        .collect()
}

#[derive(Debug)]
pub struct PairReport {
    /// pairs with equal (ring, range mm, azimuth 0.01 deg)
    pub exact: usize,
    /// pairs with equal (ring, range mm) only, nearest azimuth
    pub by_range: usize,
    pub unpaired: usize,
    /// largest x/y/z distance over all pairs (m)
    pub max_err: f32,
    /// largest distance over exact pairs (m)
    pub max_err_exact: f32,
    pub over_1cm: usize,
}

/// Pairs nebula points with ours one to one: first by (ring, range mm, azimuth), then the rest by (ring, range mm)
/// with the nearest azimuth.
pub fn pair_vlp16(exp: &[NebulaPoint], ours: &[velofcn_velodyne::Point]) -> PairReport {
    let key = |ring: u16, dist: f32| (ring, (dist * 1000.0).round() as i64);
    let mut free: HashMap<(u16, i64), Vec<usize>> = HashMap::new();
    for (i, p) in ours.iter().enumerate() {
        free.entry(key(u16::from(p.ring), p.distance))
            .or_default()
            .push(i);
    }
    let err = |e: &NebulaPoint, p: &velofcn_velodyne::Point| {
        ((e.xyz[0] - p.x).powi(2) + (e.xyz[1] - p.y).powi(2) + (e.xyz[2] - p.z).powi(2)).sqrt()
    };
    let az = |e: &NebulaPoint| (e.azimuth_rad.to_degrees() * 100.0).round() as i64;
    let mut r = PairReport {
        exact: 0,
        by_range: 0,
        unpaired: 0,
        max_err: 0.0,
        max_err_exact: 0.0,
        over_1cm: 0,
    };
    let mut rest = Vec::new();
    for e in exp {
        let v = free.entry(key(e.channel, e.distance)).or_default();
        if let Some(k) = v.iter().position(|&i| i64::from(ours[i].azimuth) == az(e)) {
            let i = v.swap_remove(k);
            let d = err(e, &ours[i]);
            r.exact += 1;
            r.max_err_exact = r.max_err_exact.max(d);
            r.max_err = r.max_err.max(d);
            r.over_1cm += usize::from(d > 0.01);
        } else {
            rest.push(e);
        }
    }
    for e in rest {
        let v = free.entry(key(e.channel, e.distance)).or_default();
        match (0..v.len()).min_by_key(|&k| (i64::from(ours[v[k]].azimuth) - az(e)).abs()) {
            Some(k) => {
                let i = v.swap_remove(k);
                let d = err(e, &ours[i]);
                r.by_range += 1;
                r.max_err = r.max_err.max(d);
                r.over_1cm += usize::from(d > 0.01);
            }
            None => r.unpaired += 1,
        }
    }
    r
}
