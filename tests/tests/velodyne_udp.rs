//! A real Velodyne capture sent over loopback UDP into the real `velofcn-ingest`: MRPT's
//! VLP-16 capture, datagram by datagram at its recorded pace. ingest publishes nothing while
//! no packet comes, then one point map per full turn, each equal (filled cells) to the same
//! turn decoded from the file and projected here; Ctrl-C stops it cleanly.

use std::net::UdpSocket;
use std::time::{Duration, Instant};

use velofcn_config::PipelineConfig;
use velofcn_geom::Projector;
use velofcn_ipc::{Bus, MapSubscriber, Waiter};
use velofcn_msgs::{POINT_MAP_PLANES, Plane, topics};
use velofcn_tests::*;
use velofcn_velodyne::net::{Link, udp_datagram};
use velofcn_velodyne::{Calibration, DATA_PORT, Pace, PcapSource, ScanSource};

const PCAP: &str = "crates/velofcn-velodyne/fixtures/pcap/mrpt_sample_velodyne_vlp16_gps.pcap";
const CALIB: &str = "crates/velofcn-velodyne/fixtures/calibration/rosdrivers_VLP16db.yaml";

/// Filled cells of each full turn of the capture, decoded from the file and projected here.
fn reference_filled(projector: &Projector) -> Vec<usize> {
    let calib = Calibration::load(root().join(CALIB)).unwrap();
    let mut src = PcapSource::open(root().join(PCAP), &calib, Pace::Max).unwrap();
    let n = projector.rows() * projector.cols();
    let mut map = vec![0.0f32; POINT_MAP_PLANES * n];
    let mut out = Vec::new();
    while let Some(scan) = src.next_scan().unwrap() {
        if scan.full {
            let pts: Vec<[f32; 4]> = scan
                .points
                .iter()
                .map(|p| [p.x, p.y, p.z, p.intensity / 255.0])
                .collect();
            projector.project_into(&pts, &mut map).unwrap();
            out.push(filled(&map, n));
        }
        src.recycle(scan);
    }
    out
}

fn filled(map: &[f32], n: usize) -> usize {
    let m = Plane::Mask.index();
    map[m * n..(m + 1) * n]
        .iter()
        .filter(|&&v| v == 1.0)
        .count()
}

/// The capture's data-port datagrams with their record times.
fn datagrams() -> Vec<(Duration, Vec<u8>)> {
    let file = std::fs::File::open(root().join(PCAP)).unwrap();
    let mut reader = pcap_file::pcap::PcapReader::new(file).unwrap();
    let link = Link::from_pcap(reader.header().datalink);
    let mut out = Vec::new();
    while let Some(p) = reader.next_packet() {
        let p = p.unwrap();
        if let Ok(d) = udp_datagram(&p.data, link)
            && d.dst_port == DATA_PORT
        {
            out.push((p.timestamp, d.payload.to_vec()));
        }
    }
    out
}

/// Whether a UDP socket is bound to 127.0.0.1:`port` (Linux `/proc/net/udp`).
fn udp_bound(port: u16) -> bool {
    let want = format!("0100007F:{port:04X}");
    std::fs::read_to_string("/proc/net/udp").is_ok_and(|t| {
        t.lines()
            .any(|l| l.split_whitespace().nth(1) == Some(&want))
    })
}

#[test]
fn a_vlp16_capture_over_loopback_udp_becomes_point_maps() {
    let _serial = serial();
    let config = PipelineConfig::load(&root().join("config/pipeline.toml")).unwrap();
    let projector = Projector::new(config.projection).unwrap();
    let n = projector.rows() * projector.cols();
    let expected = reference_filled(&projector); // 3 whole turns between a partial first and last
    assert!(
        expected.len() == 3 && expected.iter().all(|&f| f > 0),
        "{expected:?}"
    );
    let packets = datagrams();

    let port = UdpSocket::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port();
    let p = unique_prefix("vlp16udp");
    let bus = Bus::new("velofcn_test_udp_tap", &p).unwrap();
    let mut sub = MapSubscriber::new(
        &bus,
        topics::POINT_MAP,
        POINT_MAP_PLANES,
        &config.ipc.point_map,
    )
    .unwrap();
    let waiter = Waiter::new().unwrap();
    let source = format!("udp://127.0.0.1:{port}");
    let mut ingest = Proc::start(
        "ingest",
        &[
            "--config",
            "config/pipeline.toml",
            "--prefix",
            &p,
            "--source",
            &source,
            "--calib",
            CALIB,
        ],
    )
    .unwrap();
    let start = Instant::now();
    while !udp_bound(port) {
        assert!(ingest.alive(), "ingest exited before binding {source}");
        assert!(
            start.elapsed() < Duration::from_secs(10),
            "ingest never bound {source}"
        );
        std::thread::sleep(Duration::from_millis(20));
    }

    // Bound, and nothing sent: nothing published, and still running.
    let mut maps: Vec<(u64, usize)> = Vec::new();
    let mut woke = [false];
    let mut drain = |sub: &mut MapSubscriber, maps: &mut Vec<(u64, usize)>, d: Duration| {
        waiter.wait_into(&[&*sub], d, &mut woke).unwrap();
        while let Some(s) = sub.receive().unwrap() {
            maps.push((s.header().seq, filled(s.data(), n)));
        }
    };
    let idle = Instant::now();
    while idle.elapsed() < Duration::from_millis(600) {
        drain(&mut sub, &mut maps, Duration::from_millis(100));
    }
    assert!(maps.is_empty(), "published without packets: {maps:?}");
    assert!(ingest.alive(), "ingest must wait for packets, not exit");

    // The capture at its recorded pace, draining the topic meanwhile.
    let tx = UdpSocket::bind("127.0.0.1:0").unwrap();
    let t0 = Instant::now();
    let first = packets[0].0;
    for (ts, payload) in &packets {
        let due = t0 + ts.saturating_sub(first);
        while Instant::now() < due {
            drain(&mut sub, &mut maps, Duration::from_micros(200));
        }
        tx.send_to(payload, ("127.0.0.1", port)).unwrap();
    }
    let end = Instant::now() + Duration::from_secs(3);
    while maps.len() < expected.len() && Instant::now() < end {
        drain(&mut sub, &mut maps, Duration::from_millis(100));
    }

    // One map per full turn (the stream's first and last partial turns are not published),
    // each the same turn as decoded from the file.
    let got: Vec<u64> = maps.iter().map(|m| m.0).collect();
    assert_eq!(
        got,
        (0..expected.len() as u64).collect::<Vec<_>>(),
        "{maps:?}"
    );
    for (seq, f) in &maps {
        assert_eq!(*f, expected[*seq as usize], "filled cells of turn {seq}");
    }

    // No more packets: it idles again, then stops on Ctrl-C.
    std::thread::sleep(Duration::from_millis(300));
    assert!(ingest.alive());
    ingest.signal(SIGINT);
    let status = ingest.wait_timeout(Duration::from_secs(5));
    assert!(
        status.is_some_and(|s| s.success()),
        "ingest: {status:?} after SIGINT"
    );
}
