//! Bad input is skipped and counted, never a panic; the HDL-64E encoder round-trips through the decoder;
//! a capture sent over loopback UDP decodes as the pcap does.

mod common;
use common::*;
use proptest::prelude::*;
use velofcn_velodyne::encode::{Firing, encode_firings};
use velofcn_velodyne::{
    DecoderConfig, MISMATCH_LIMIT, Model, Pace, PcapSource, ScanBuilder, ScanSource, UdpSource,
    returns,
};

fn some_packets() -> Vec<Vec<u8>> {
    payloads("mrpt_sample_velodyne_vlp16_gps.pcap")
        .into_iter()
        .map(|(p, _)| p)
        .filter(|p| p.len() == 1206)
        .take(8)
        .collect()
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(256))]

    #[test]
    fn truncated_packets_are_counted(cut in 0usize..1206, k in 0usize..8) {
        let packets = some_packets();
        let mut b = ScanBuilder::new(&calib("rosdrivers_VLP16db.yaml"), DecoderConfig::default());
        prop_assume!(cut != 512);
        b.feed(&packets[k][..cut], 0);
        let s = b.stats();
        prop_assert_eq!((s.truncated, s.data_packets, s.points), (1, 0, 0));
    }

    #[test]
    fn corrupted_headers_are_counted(block in 0usize..12, byte in 0usize..2, value in any::<u8>(), k in 0usize..8) {
        let mut p = some_packets()[k].clone();
        let at = block * 100 + byte;
        prop_assume!(p[at] != value);
        p[at] = value;
        let mut b = ScanBuilder::new(&calib("rosdrivers_VLP16db.yaml"), DecoderConfig::default());
        let decoded = b.feed(&p, 0);
        let s = b.stats();
        // 0xFFDD (lower bank) is a valid header: the packet is then taken for an HDL-64E, which a 16-laser
        // calibration cannot decode
        if u16::from_le_bytes([p[block * 100], p[block * 100 + 1]]) == 0xDDFF {
            prop_assert_eq!(s.calibration_mismatch, 1);
        } else {
            prop_assert!(!decoded);
            prop_assert_eq!(s.bad_header, 1);
        }
    }

    #[test]
    fn any_bytes_never_panic(bytes in proptest::collection::vec(any::<u8>(), 0..1400), pick in 0usize..3) {
        let name = ["rosdrivers_64e_utexas.yaml", "rosdrivers_32db.yaml", "nebula_VLP16.yaml"][pick];
        let mut b = ScanBuilder::new(&calib(name), DecoderConfig::default());
        b.feed(&bytes, 0);
        let mut long = bytes.clone();
        long.resize(1206, 0xFF);
        b.feed(&long, 1);
        b.finish();
        while let Some(s) = b.pop() {
            prop_assert!(s.points.iter().all(|p| p.x.is_finite() && p.y.is_finite() && p.z.is_finite()));
        }
        let s = b.stats();
        prop_assert_eq!(s.frames, 2);
        prop_assert_eq!(s.frames, s.data_packets + s.position_packets + s.skipped());
    }

    #[test]
    fn random_valid_headers_decode_finite(seed in proptest::collection::vec(any::<u8>(), 1206), lower in any::<bool>()) {
        // well-formed headers and rotations, random returns and factory bytes
        let mut p = seed.clone();
        for b in 0..12 {
            let h: u16 = if lower && b % 2 == 1 { 0xDDFF } else { 0xEEFF };
            p[b * 100..b * 100 + 2].copy_from_slice(&h.to_le_bytes());
            let rot = u16::from_le_bytes([p[b * 100 + 2], p[b * 100 + 3]]) % 36000;
            p[b * 100 + 2..b * 100 + 4].copy_from_slice(&rot.to_le_bytes());
        }
        let mut b = ScanBuilder::new(&calib("rosdrivers_64e_s2.1-sztaki.yaml"), DecoderConfig::default());
        b.feed(&p, 0);
        b.finish();
        let s = b.stats();
        prop_assert_eq!(s.frames, s.data_packets + s.skipped());
        while let Some(scan) = b.pop() {
            prop_assert!(scan.points.iter().all(|q| q.x.is_finite() && q.y.is_finite() && q.z.is_finite()));
        }
    }
}

#[test]
fn foreign_frames_in_a_pcap_are_counted() {
    // rlu_hdl32_example.pcap mixes position packets (port 8308) in: set aside, not skipped
    let (_, stats) = decode_all(
        "rlu_hdl32_example.pcap",
        "rosdrivers_32db.yaml",
        DecoderConfig::default(),
    );
    assert_eq!((stats.position_packets, stats.skipped()), (100, 0));
}

/// A capture whose model's laser count is not the calibration's fails, naming both, after `MISMATCH_LIMIT`
/// packets: more lasers than the calibration (HDL-32E with VLP-16) and fewer (VLP-16 with HDL-64E, which
/// would otherwise decode with the wrong lasers' geometry).
#[test]
fn a_calibration_of_another_model_is_an_error() {
    for (pcap, calib_name, message) in [
        (
            "mrpt_sample_velodyne_hdl32.pcap",
            "rosdrivers_VLP16db.yaml",
            "the packets are from a HDL-32E (32 lasers) but the calibration has 16 lasers",
        ),
        (
            "mrpt_sample_velodyne_vlp16_gps.pcap",
            "rosdrivers_64e_s3-xiesc.yaml",
            "the packets are from a VLP-16 (16 lasers) but the calibration has 64 lasers",
        ),
    ] {
        let c = calib(calib_name);
        let mut src = PcapSource::open(data(&format!("pcap/{pcap}")), &c, Pace::Max).unwrap();
        // the error comes before any scan
        let e = match src.next_scan() {
            Ok(s) => panic!("{pcap} with {calib_name}: {s:?}, no error"),
            Err(e) => e,
        };
        assert!(e.to_string().starts_with(message), "{e}");
        let s = src.stats();
        assert_eq!(
            (s.data_packets, s.calibration_mismatch),
            (0, u64::from(MISMATCH_LIMIT))
        );
    }
    // one odd packet among good ones is skipped and counted, not an error
    let c = calib("rosdrivers_VLP16db.yaml");
    let mut b = ScanBuilder::new(&c, DecoderConfig::default());
    let mut packets = some_packets();
    packets[3][1205] = 0x28; // VLP-32C
    for p in &packets {
        b.feed(p, 0);
        assert!(b.calibration_error().is_none());
    }
    assert_eq!(
        (b.stats().data_packets, b.stats().calibration_mismatch),
        (7, 1)
    );
}

/// HDL-64E: a synthetic range pattern, encoded into real-format packets and decoded, comes back laser by laser.
#[test]
fn hdl64_encoder_round_trip() {
    let c = calib("rosdrivers_64e_s2.1-sztaki.yaml");
    let mut firings = Vec::new();
    // 1.5 turns at 0.18 deg, ranges 2..80 m in a pattern over laser and azimuth, some lasers without return
    for i in 0..3000u32 {
        let az = ((i * 18 + 17000) % 36000) as u16;
        let mut f = Firing::empty(az);
        for laser in 0..64 {
            if (i + laser as u32).is_multiple_of(29) {
                continue;
            }
            let range = 2.0 + f64::from((i * 7 + laser as u32 * 13) % 7800) / 100.0;
            f.set_range(&c, laser, range, ((i + laser as u32) % 256) as u8);
        }
        firings.push(f);
    }
    let packets = encode_firings(&firings, 1_234_567_890);
    assert_eq!(packets.len(), 500);
    let mut b = ScanBuilder::new(
        &c,
        DecoderConfig {
            min_range: 0.0,
            max_range: 1000.0,
            ..DecoderConfig::default()
        },
    );
    for (k, p) in packets.iter().enumerate() {
        assert_eq!(&p[..2], &[0xFF, 0xEE]);
        assert_eq!(&p[100..102], &[0xFF, 0xDD]);
        assert!(
            b.feed(p, 1_700_000_000_000_000_000 + k as u64 * 288_000),
            "packet {k}: {:?}",
            b.last_error
        );
    }
    b.finish();
    let mut points = Vec::new();
    let mut scans = 0;
    while let Some(s) = b.pop() {
        assert_eq!(s.model, Model::Hdl64e);
        points.extend(s.points);
        scans += 1;
    }
    // 170 deg -> 360 deg, then 0 -> 350 deg: one wrap
    assert_eq!(scans, 2);
    let mut expected = Vec::new();
    for f in &firings {
        for laser in 0..64 {
            if f.distances[laser] != 0 {
                expected.push((
                    f.azimuth,
                    laser as u8,
                    f.distances[laser],
                    f.intensities[laser],
                ));
            }
        }
    }
    assert_eq!(points.len(), expected.len());
    for (p, &(az, laser, raw, _)) in points.iter().zip(&expected) {
        assert_eq!((p.azimuth, p.laser), (az, laser));
        let l = &c.lasers[usize::from(laser)];
        let back = (f64::from(p.distance) - l.dist_correction) / c.distance_resolution;
        assert!((back - f64::from(raw)).abs() < 0.05, "{back} vs {raw}");
        assert!(p.intensity >= l.min_intensity as f32 && p.intensity <= l.max_intensity as f32);
        // the point lies at its range from the laser's own origin (offsets up to ~0.2 m), corrections included
        let r = (p.x * p.x + p.y * p.y + p.z * p.z).sqrt();
        assert!((r - p.distance).abs() < 0.5, "{r} vs {}", p.distance);
        // its elevation is the laser's, to within the vertical offset's effect
        let elev = (p.z / r).asin();
        assert!((f64::from(elev) - l.vert_correction).abs() < 0.2 / f64::from(r) + 0.01);
        assert_eq!(p.ret, returns::STRONGEST);
    }
}

/// With a calibration reduced to rotation and elevation, a decoded HDL-64E point equals the spherical formula
/// x = r cos(v) cos(a), y = -r cos(v) sin(a), z = r sin(v) with a = azimuth - rot_correction (f64 reference).
#[test]
fn hdl64_geometry_matches_spherical_reference() {
    let mut c = calib("rosdrivers_64e_utexas.yaml");
    for l in &mut c.lasers {
        l.dist_correction = 0.0;
        l.two_pt_correction_available = false;
        l.vert_offset_correction = 0.0;
        l.horiz_offset_correction = 0.0;
    }
    let mut f = Firing::empty(12345);
    for laser in 0..64 {
        f.set_range(&c, laser, 5.0 + laser as f64, 100);
    }
    let packets = encode_firings(&[f; 6], 0);
    let d = velofcn_velodyne::Decoder::new(&c, DecoderConfig::default());
    let mut n = 0;
    d.decode(&packets[0], |p| {
        let l = &c.lasers[usize::from(p.laser)];
        let r = f64::from(p.distance);
        let a = (123.45f64).to_radians() - l.rot_correction;
        let v = l.vert_correction;
        let want = [r * v.cos() * a.cos(), -r * v.cos() * a.sin(), r * v.sin()];
        for (got, want) in [p.x, p.y, p.z].iter().zip(want) {
            assert!(
                (f64::from(*got) - want).abs() < 1e-4,
                "laser {}: {got} vs {want}",
                p.laser
            );
        }
        n += 1;
    })
    .unwrap();
    assert_eq!(n, 64 * 6);
}

/// A capture's packets sent to an ephemeral loopback port come out as the same scans as the pcap decoding.
#[test]
fn loopback_udp_equals_pcap() {
    let c = calib("rosdrivers_VLP16db.yaml");
    let (want, _) = decode_all(
        "rlu_velodyne_example_vlp16.pcap",
        "rosdrivers_VLP16db.yaml",
        DecoderConfig::default(),
    );
    let mut src = UdpSource::bind("127.0.0.1:0", &c).unwrap();
    src.set_timeout(Some(std::time::Duration::from_millis(500)))
        .unwrap();
    let to = src.local_addr();
    let packets = payloads("rlu_velodyne_example_vlp16.pcap");
    let sender = std::thread::spawn(move || {
        let s = std::net::UdpSocket::bind("127.0.0.1:0").unwrap();
        for (p, _) in &packets {
            s.send_to(p, to).unwrap();
            // a little pacing so the receive buffer never overflows
            std::thread::sleep(std::time::Duration::from_micros(200));
        }
    });
    let mut got = Vec::new();
    let deadline = std::time::Instant::now() + std::time::Duration::from_secs(20);
    loop {
        match src.next_scan().unwrap() {
            Some(s) => got.push(s),
            None if sender.is_finished() => break,
            None => assert!(std::time::Instant::now() < deadline, "timed out"),
        }
    }
    sender.join().unwrap();
    src.finish();
    while let Some(s) = src.next_scan().unwrap() {
        got.push(s);
    }
    assert_eq!(src.stats().data_packets, 84);
    assert_eq!(got.len(), want.len());
    const HOUR: u64 = 3_600_000_000_000;
    for (g, w) in got.iter().zip(&want) {
        assert_eq!(g.points, w.points);
        assert_eq!((g.full, g.closed, g.packets), (w.full, w.closed, w.packets));
        // the same time past the hour; the hour comes from each host clock
        assert_eq!(g.stamp_ns % HOUR, w.stamp_ns % HOUR);
    }
}
