//! Real captures: every one decodes; MRPT's VLP-16 capture gives its 4 scans; nebula's clouds are reproduced.

mod common;
use common::*;
use velofcn_velodyne::{DecoderConfig, Interpolation, Model, ReturnMode, ScanBuilder, ScanSource};

#[test]
fn every_capture_decodes() {
    // capture, calibration, model, mode, data packets, position packets
    let cases = [
        (
            "mrpt_sample_velodyne_hdl32.pcap",
            "rosdrivers_32db.yaml",
            Model::Hdl32e,
            ReturnMode::Strongest,
            500,
            0,
        ),
        (
            "mrpt_sample_velodyne_vlp16_gps.pcap",
            "rosdrivers_VLP16db.yaml",
            Model::Vlp16,
            ReturnMode::Strongest,
            293,
            57,
        ),
        (
            "rlu_hdl32_example.pcap",
            "rosdrivers_32db.yaml",
            Model::Hdl32e,
            ReturnMode::Strongest,
            876,
            100,
        ),
        (
            "rlu_velodyne_example_vlp16.pcap",
            "rosdrivers_VLP16db.yaml",
            Model::Vlp16,
            ReturnMode::Strongest,
            84,
            0,
        ),
        (
            "nebula_vlp16.pcap",
            "nebula_VLP16.yaml",
            Model::Vlp16,
            ReturnMode::Dual,
            603,
            0,
        ),
        (
            "nebula_vlp32.pcap",
            "nebula_VLP32.yaml",
            Model::Vlp32c,
            ReturnMode::Strongest,
            379,
            0,
        ),
        (
            "nebula_vlp32.pcap",
            "rosdrivers_VeloView-VLP-32C.yaml",
            Model::Vlp32c,
            ReturnMode::Strongest,
            379,
            0,
        ),
    ];
    for (pcap, cal, model, mode, data, pos) in cases {
        let (scans, stats) = decode_all(pcap, cal, DecoderConfig::default());
        assert_eq!(
            (stats.data_packets, stats.position_packets, stats.skipped()),
            (data, pos, 0),
            "{pcap}"
        );
        assert!(scans.len() >= 2, "{pcap}: {} scans", scans.len());
        let points: usize = scans.iter().map(|s| s.points.len()).sum();
        assert_eq!(points as u64, stats.points, "{pcap}");
        assert!(stats.points > data * 50, "{pcap}: {} points", stats.points);
        for s in &scans {
            assert_eq!((s.model, s.return_mode), (model, mode), "{pcap}");
            for p in &s.points {
                assert!(p.x.is_finite() && p.y.is_finite() && p.z.is_finite());
                let r = (p.x * p.x + p.y * p.y + p.z * p.z).sqrt();
                // range along the beam equals the corrected distance (no offsets in these calibrations)
                assert!(
                    (r - p.distance).abs() < 1e-3,
                    "{pcap}: {r} vs {}",
                    p.distance
                );
                assert!(
                    usize::from(p.ring) < model.lasers() && usize::from(p.laser) < model.lasers()
                );
            }
            // times grow within a scan: a turn at 5-20 Hz lasts under 0.2 s
            let last = s.points.last().map_or(0, |p| p.time_ns);
            assert!(last < 200_000_000, "{pcap}: {last}");
            // (dual mode lists a block pair's last returns, then its strongest ones, at the same times)
            if mode != ReturnMode::Dual {
                assert!(
                    s.points.windows(2).all(|w| w[0].time_ns <= w[1].time_ns),
                    "{pcap}: times not ordered"
                );
            }
        }
        for w in scans.windows(2) {
            assert!(w[0].stamp_ns < w[1].stamp_ns, "{pcap}");
        }
        // a full scan covers the whole turn
        for s in scans.iter().filter(|s| s.full) {
            let (lo, hi) = s.points.iter().fold((u16::MAX, 0), |(lo, hi), p| {
                (lo.min(p.azimuth), hi.max(p.azimuth))
            });
            assert!(lo < 100 && hi > 35900, "{pcap}: full scan spans {lo}..{hi}");
        }
    }
}

#[test]
fn mrpt_vlp16_gives_its_four_scans() {
    let (scans, stats) = decode_all(
        "mrpt_sample_velodyne_vlp16_gps.pcap",
        "rosdrivers_VLP16db.yaml",
        DecoderConfig::default(),
    );
    // MRPT counts a scan each time the azimuth wraps: 4. The capture starts at 118.9 deg, so the first of them
    // starts mid-turn; the other three are whole turns; the points after the last wrap make a fifth, open scan.
    let closed: Vec<_> = scans.iter().filter(|s| s.closed).collect();
    assert_eq!(closed.len(), 4);
    assert_eq!(scans.iter().filter(|s| s.full).count(), 3);
    assert_eq!(scans.len(), 5);
    assert!(!scans[4].closed);
    assert!(stats.position_packets >= 1);
    for s in &scans[1..4] {
        // 10 Hz VLP-16: about 75 packets and 28,000 returns a turn
        assert!((70..=80).contains(&s.packets), "{}", s.packets);
    }
}

fn nebula_config() -> DecoderConfig {
    DecoderConfig {
        interpolation: Interpolation::Nebula,
        ..DecoderConfig::default()
    }
}

/// The VLP-16 dual-return cloud, decoded with nebula's block-azimuth rule ([`Interpolation::Nebula`]): nebula's
/// scan is our fourth (from the third wrap to the end of the capture), with nebula's 359-deg upper azimuth limit.
/// Points are paired one to one on nebula's own fields: laser ring, range in mm and firing azimuth in 0.01 deg
/// must all be equal (each of our points is used once). Every point must pair, and every pair must lie within
/// 1 cm (they agree within microns).
#[test]
fn nebula_vlp16_cloud() {
    let exp = read_pcd_vlp16("expected/nebula_vlp16_1673400472138016708.pcd");
    let (scans, _) = decode_all("nebula_vlp16.pcap", "nebula_VLP16.yaml", nebula_config());
    let ours: Vec<_> = scans[3]
        .points
        .iter()
        .filter(|p| p.azimuth <= 35900)
        .copied()
        .collect();
    assert_eq!(ours.len(), exp.len());
    let report = pair_vlp16(&exp, &ours);
    println!("{report:?}");
    assert_eq!(
        (report.exact, report.unpaired),
        (exp.len(), 0),
        "{report:?}"
    );
    assert_eq!(report.over_1cm, 0, "{report:?}");
    assert!(report.max_err <= 1e-4, "{report:?}");
}

/// Where the manual's rule and nebula's part on the VLP-16 dual-return capture: both decoders see the same
/// packets and give the same points in the same order (the rule moves azimuths only). A point's azimuth may
/// differ only if it comes from the second block of a pair (no LAST flag: nebula starts it at the next pair's
/// azimuth) or from the last pair of its packet (time >= 5 x 110.592 us: the manual extrapolates, nebula does
/// not); first-block points of the other pairs agree exactly.
#[test]
fn vlp16_dual_manual_and_nebula_differ_only_where_expected() {
    let c = calib("nebula_VLP16.yaml");
    let manual = velofcn_velodyne::Decoder::new(&c, DecoderConfig::default());
    let nebula = velofcn_velodyne::Decoder::new(&c, nebula_config());
    let (mut second, mut last_pair, mut points) = (0usize, 0usize, 0usize);
    let mut max_deg = 0.0f32;
    for (p, _) in payloads("nebula_vlp16.pcap") {
        let (mut a, mut b) = (Vec::new(), Vec::new());
        manual.decode(&p, |q| a.push(q)).unwrap();
        nebula.decode(&p, |q| b.push(q)).unwrap();
        assert_eq!(a.len(), b.len());
        points += a.len();
        for (m, n) in a.iter().zip(&b) {
            assert_eq!(
                (m.laser, m.distance, m.time_ns, m.ret),
                (n.laser, n.distance, n.time_ns, n.ret)
            );
            if m.azimuth == n.azimuth {
                continue;
            }
            let d = (i32::from(n.azimuth) - i32::from(m.azimuth) + 54000) % 36000 - 18000;
            max_deg = max_deg.max(d.unsigned_abs() as f32 / 100.0);
            if m.ret & velofcn_velodyne::returns::LAST == 0 {
                second += 1;
            } else {
                assert!(
                    m.time_ns >= 552_960,
                    "first-block point off the last pair: {m:?} vs {n:?}"
                );
                last_pair += 1;
            }
        }
    }
    println!(
        "vlp16 dual: {points} points; azimuths differ for {second} second-block and {last_pair} last-pair points, by up to {max_deg} deg"
    );
    assert!(second > 0 && last_pair > 0);
    // never more than one pair's gap (0.4 deg at 600 rpm; 0.41 where the head runs a little fast)
    assert!(max_deg <= 0.45, "{max_deg}");
}

/// The VLP-32C cloud: the capture is from a sensor set to a 270..90 deg field of view, and nebula's scan runs
/// from the first packet to the one with the 90 -> 270 deg gap (packets 0..=75). Points are matched to the
/// nearest decoded point; every one must lie within 1 cm.
#[test]
fn nebula_vlp32_cloud() {
    let exp = read_pcd_xyz("expected/nebula_vlp32_1713492677464078412.pcd");
    let c = calib("nebula_VLP32.yaml");
    let packets = payloads("nebula_vlp32.pcap");
    let gap = packets
        .iter()
        .position(|(p, _)| {
            let az = |b: usize| u16::from_le_bytes([p[b * 100 + 2], p[b * 100 + 3]]);
            (1..12).any(|b| az(b) > az(b - 1) + 9000)
        })
        .unwrap();
    assert_eq!(gap, 75);
    let mut b = ScanBuilder::new(&c, nebula_config());
    for (p, t) in &packets[..=gap] {
        assert!(b.feed(p, *t));
    }
    b.finish();
    let mut got = Vec::new();
    while let Some(s) = b.pop() {
        got.extend(s.points.iter().map(|p| [p.x, p.y, p.z]));
    }
    let (d, shared) = match_nearest(&exp, &got, 0.05);
    let max = d.iter().copied().fold(0.0f32, f32::max);
    let within = d.iter().filter(|&&x| x <= 0.01).count();
    println!(
        "vlp32: {} expected, {} decoded, {within} within 1 cm, max {max} m, {shared} share a nearest point",
        exp.len(),
        got.len()
    );
    assert_eq!(within, exp.len());
    assert!(shared * 100 < exp.len(), "{shared}");
    // the default (manual) timing moves lasers by up to 0.1 deg: far points leave the 1 cm band
    let mut b = ScanBuilder::new(&c, DecoderConfig::default());
    for (p, t) in &packets[..=gap] {
        b.feed(p, *t);
    }
    b.finish();
    let mut manual = Vec::new();
    while let Some(s) = b.pop() {
        manual.extend(s.points.iter().map(|p| [p.x, p.y, p.z]));
    }
    let (d, _) = match_nearest(&exp, &manual, 0.05);
    assert!(d.iter().filter(|&&x| x <= 0.01).count() < exp.len());
}

/// A sensor without GPS still sends position packets (554-byte frames, 512-byte payloads on port 8308), with the
/// NMEA sentence all zeros but the timestamp at byte 198 set: made here from the GPS capture's own position
/// packets with their sentence zeroed, they are counted as position packets, never as truncated, and keep their
/// timestamp.
#[test]
fn position_packets_without_gps_are_position_packets() {
    let (_, gps) = decode_all(
        "mrpt_sample_velodyne_vlp16_gps.pcap",
        "rosdrivers_VLP16db.yaml",
        DecoderConfig::default(),
    );
    assert_eq!(
        (gps.position_packets, gps.nmea_sentences, gps.skipped()),
        (57, 57, 0)
    );
    // the capture with every position packet's NMEA field zeroed (records of 554 bytes: 42 of headers)
    let mut bytes = std::fs::read(data("pcap/mrpt_sample_velodyne_vlp16_gps.pcap")).unwrap();
    let mut at = 24;
    let mut zeroed = Vec::new();
    while at + 16 <= bytes.len() {
        let incl = u32::from_le_bytes(bytes[at + 8..at + 12].try_into().unwrap()) as usize;
        let payload = at + 16 + 42;
        if incl == 554 {
            let toh = u32::from_le_bytes(bytes[payload + 198..payload + 202].try_into().unwrap());
            assert_ne!(toh, 0);
            assert_eq!(&bytes[payload + 206..payload + 212], b"$GPRMC");
            bytes[payload + 206..payload + 512].fill(0);
            zeroed.push(toh);
        }
        at += 16 + incl;
    }
    assert_eq!(zeroed.len(), 57);
    let path =
        std::env::temp_dir().join(format!("velofcn_vlp16_no_gps_{}.pcap", std::process::id()));
    std::fs::write(&path, &bytes).unwrap();
    let c = calib("rosdrivers_VLP16db.yaml");
    let mut src =
        velofcn_velodyne::PcapSource::open(&path, &c, velofcn_velodyne::Pace::Max).unwrap();
    let mut scans = 0;
    while src.next_scan().unwrap().is_some() {
        scans += 1;
    }
    let s = src.stats();
    std::fs::remove_file(&path).ok();
    assert_eq!(scans, 5);
    assert_eq!(
        (
            s.data_packets,
            s.position_packets,
            s.nmea_sentences,
            s.truncated,
            s.skipped()
        ),
        (293, 57, 0, 0, 0)
    );
    let last = src.builder().last_position().unwrap();
    assert_eq!((last.toh_us, last.nmea), (*zeroed.last().unwrap(), None));
    // fed one by one, each keeps its timestamp
    let mut b = ScanBuilder::new(&c, DecoderConfig::default());
    let mut seen = Vec::new();
    for (mut p, t) in payloads("mrpt_sample_velodyne_vlp16_gps.pcap") {
        if p.len() == 512 {
            p[206..].fill(0);
        }
        b.feed(&p, t);
        if p.len() == 512 {
            seen.push(b.last_position().unwrap().toh_us);
        }
    }
    assert_eq!(seen, zeroed);
}
