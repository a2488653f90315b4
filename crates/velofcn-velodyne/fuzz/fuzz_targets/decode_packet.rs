//! Any bytes, as a UDP payload and as a captured Ethernet frame, through the decoder and the scan builder:
//! nothing may panic, and every datagram is either decoded or counted as skipped. Decoders are cheap to make
//! (the azimuth trig table is built once per process), so one is made per input.
#![no_main]

use libfuzzer_sys::fuzz_target;
use velofcn_velodyne::{Calibration, DecoderConfig, Interpolation, ScanBuilder, net};

fn calibrations() -> &'static [Calibration; 3] {
    static C: std::sync::OnceLock<[Calibration; 3]> = std::sync::OnceLock::new();
    C.get_or_init(|| {
        let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("../fixtures/calibration");
        [
            "rosdrivers_64e_s2.1-sztaki.yaml",
            "rosdrivers_32db.yaml",
            "rosdrivers_VLP16db.yaml",
        ]
        .map(|n| Calibration::load(dir.join(n)).expect("calibration"))
    })
}

fuzz_target!(|data: &[u8]| {
    let pick = data.first().map_or(0, |b| usize::from(*b) % 3);
    // both block-azimuth rules (the second byte's low bit), so nebula's walk is fuzzed too
    let interpolation = match data.get(1).map_or(0, |b| b & 1) {
        0 => Interpolation::Manual,
        _ => Interpolation::Nebula,
    };
    let config = DecoderConfig {
        interpolation,
        ..DecoderConfig::default()
    };
    let mut b = ScanBuilder::new(&calibrations()[pick], config);
    // as a payload, then split into several payloads, then as a frame
    b.feed(data, 1_000);
    for chunk in data.chunks(1206) {
        b.feed(chunk, 2_000);
    }
    if let Ok(d) = net::udp_datagram(data, net::Link::Ethernet) {
        b.feed(d.payload, 3_000);
    }
    b.finish();
    while let Some(s) = b.pop() {
        for p in &s.points {
            assert!(p.x.is_finite() && p.y.is_finite() && p.z.is_finite());
        }
    }
    let s = b.stats();
    assert_eq!(s.frames, s.data_packets + s.position_packets + s.skipped());
});
