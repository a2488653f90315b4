//! Simulator -> HDL-64E packets -> decoder: simulated turns of velofcn-sim's HDL-64E, encoded into real-format
//! S2/S3 packets (upper and lower blocks, status bytes) with an ideal calibration, decode back to the simulated
//! clouds point for point within the format's quantisation, directly and through a pcap file.

use std::collections::HashMap;
use std::f64::consts::PI;

use velofcn_sim::{HDL64E_ELEVATIONS_DEG, SimConfig, Simulator};
use velofcn_velodyne::encode::{Firing, encode_firings, write_pcap};
use velofcn_velodyne::ideal::{column_azimuth, hdl64_calibration, turn_firings};
use velofcn_velodyne::{
    Calibration, DecoderConfig, Model, Pace, PcapSource, Point, Scan, ScanBuilder, ScanSource,
    returns,
};

const HOUR_NS: u64 = 1_700_000_000 / 3600 * 3600 * 1_000_000_000;
const START_TOH_US: u32 = 1_234_000_000;
/// Largest range the 16-bit count holds at 2 mm.
const MAX_CARRIED_M: f64 = 65535.0 * 0.002;

/// The Velodyne azimuth (deg, clockwise) of the simulator's column 0, reduced into [-step/2, step/2): the
/// simulator casts column `c` at `-180 + (c + 0.5) * step` deg counter-clockwise.
fn first_column_deg(columns: usize) -> f64 {
    let step = 360.0 / columns as f64;
    let f = (180.0 - 0.5 * step).rem_euclid(step);
    if f >= step / 2.0 { f - step } else { f }
}

/// The simulator's config: its default street seen by the ideal sensor (the calibrated one has its own round
/// trip in velofcn-sim), with the range limit and the detection range raised past what the 16-bit distance
/// count carries, so that some returns cannot be encoded.
fn config() -> SimConfig {
    let mut cfg = SimConfig {
        sensor: velofcn_sim::SensorConfig::ideal(),
        ..SimConfig::default()
    };
    cfg.sensor.max_range = 200.0;
    cfg.sensor.detect_range = 900.0;
    cfg
}

/// Key of a simulated point: (column, ring), found from its own azimuth and elevation.
fn sim_key(p: &[f32; 4], columns: usize, first: f64) -> (usize, u8) {
    let [x, y, z] = [p[0], p[1], p[2]].map(f64::from);
    let step = 360.0 / columns as f64;
    let az = (-y).atan2(x).to_degrees();
    let k = ((az - first).rem_euclid(360.0) / step).round() as usize % columns;
    let elev = z.atan2(x.hypot(y)).to_degrees();
    let ring = (0..64)
        .min_by(|&a, &b| {
            (HDL64E_ELEVATIONS_DEG[a] - elev)
                .abs()
                .total_cmp(&(HDL64E_ELEVATIONS_DEG[b] - elev).abs())
        })
        .unwrap_or(0);
    (k, ring as u8)
}

struct Stream {
    calib: Calibration,
    frames: Vec<Vec<[f32; 4]>>,
    packets: Vec<[u8; 1206]>,
    columns: usize,
    first: f64,
    out_of_range: Vec<usize>,
}

fn stream(turns: u64) -> Stream {
    let cfg = config();
    let columns = cfg.sensor.firings_per_turn;
    let first = first_column_deg(columns);
    let mut sim = Simulator::new(cfg, 11).unwrap();
    let calib = hdl64_calibration(&HDL64E_ELEVATIONS_DEG).unwrap();
    let (mut all, mut turn): (Vec<Firing>, Vec<Firing>) = (Vec::new(), Vec::new());
    let mut frames = Vec::new();
    let mut out_of_range = Vec::new();
    for i in 0..turns {
        let frame = sim.frame(i).points;
        let s = turn_firings(&frame, &calib, columns, first, &mut turn);
        assert_eq!(
            (s.points, s.off_grid, s.duplicates),
            (frame.len(), 0, 0),
            "{s:?}"
        );
        assert_eq!(s.encoded + s.out_of_range, frame.len());
        // the points the format cannot carry are exactly those beyond 65535 distance units
        let beyond = frame
            .iter()
            .filter(|p| {
                let r = (p[0] as f64).hypot(p[1] as f64).hypot(p[2] as f64);
                (r / 0.002).round() > 65535.0
            })
            .count();
        assert_eq!(s.out_of_range, beyond);
        out_of_range.push(beyond);
        all.extend_from_slice(&turn);
        frames.push(frame);
    }
    let packets = encode_firings(&all, START_TOH_US);
    Stream {
        calib,
        frames,
        packets,
        columns,
        first,
        out_of_range,
    }
}

fn decode_direct(s: &Stream) -> Vec<Scan> {
    let mut b = ScanBuilder::new(&s.calib, DecoderConfig::default());
    for p in &s.packets {
        let toh = u32::from_le_bytes([p[1200], p[1201], p[1202], p[1203]]);
        assert!(
            b.feed(p, HOUR_NS + u64::from(toh) * 1000),
            "{:?}",
            b.last_error
        );
    }
    b.finish();
    std::iter::from_fn(|| b.pop()).collect()
}

/// Three simulated turns, encoded as one packet stream (packets straddle the turns), decode to three scans cut
/// at the azimuth wraps. Points are matched by key, one to one: the firing column (from the decoded azimuth,
/// which must be that column's 0.01-deg azimuth) and the ring (laser by elevation). Every simulated point the
/// format carries comes back once, within half a distance unit (1 mm) plus the azimuth rounding (0.005 deg
/// across its horizontal range) plus 0.1 mm of f32 arithmetic; the ones beyond 131.07 m are counted.
#[test]
fn simulated_turns_round_trip_point_for_point() {
    let s = stream(3);
    let scans = decode_direct(&s);
    assert_eq!(scans.len(), 3);
    assert_eq!(
        scans.iter().map(|c| (c.full, c.closed)).collect::<Vec<_>>(),
        [(false, true), (true, true), (false, false)]
    );
    assert!(
        s.out_of_range.iter().sum::<usize>() > 0,
        "{:?}",
        s.out_of_range
    );
    let column_of: HashMap<u16, usize> = (0..s.columns)
        .map(|k| (column_azimuth(k, s.columns, s.first), k))
        .collect();
    assert_eq!(column_of.len(), s.columns);
    let mut worst = 0.0f64;
    for (scan, (frame, beyond)) in scans.iter().zip(s.frames.iter().zip(&s.out_of_range)) {
        assert_eq!(scan.model, Model::Hdl64e);
        assert_eq!(scan.points.len() + beyond, frame.len());
        let mut want: HashMap<(usize, u8), [f32; 4]> = HashMap::new();
        for p in frame {
            let r = f64::from(p[0])
                .hypot(f64::from(p[1]))
                .hypot(f64::from(p[2]));
            if (r / 0.002).round() <= 65535.0 {
                assert!(want.insert(sim_key(p, s.columns, s.first), *p).is_none());
            }
        }
        assert!(want.values().all(|p| {
            let r = f64::from(p[0])
                .hypot(f64::from(p[1]))
                .hypot(f64::from(p[2]));
            r <= MAX_CARRIED_M + 0.001
        }));
        for q in &scan.points {
            let k = column_of[&q.azimuth];
            let p = want
                .remove(&(k, q.ring))
                .unwrap_or_else(|| panic!("no simulated point for {q:?}"));
            worst = worst.max(check_point(p, q));
        }
        assert!(
            want.is_empty(),
            "{} simulated points not decoded",
            want.len()
        );
        // one turn of 2083 firings at 48 us each, in firing order
        assert!(scan.points.windows(2).all(|w| w[0].time_ns <= w[1].time_ns));
    }
    println!(
        "simulated points {:?}, decoded {:?}, beyond 131.07 m {:?}, packets {}, worst error / bound {worst:.3}",
        s.frames.iter().map(Vec::len).collect::<Vec<_>>(),
        scans.iter().map(|c| c.points.len()).collect::<Vec<_>>(),
        s.out_of_range,
        s.packets.len()
    );
    // the next turn starts one turn (2083 x 48 us = 99.98 ms) later, to within one 288 us packet
    for w in scans.windows(2) {
        let dt = (w[1].stamp_ns - w[0].stamp_ns) as f64 / 1e6;
        assert!((dt - 99.984).abs() < 0.3, "{dt} ms");
    }
}

/// Checks one decoded point against its simulated one; returns the error over its bound.
fn check_point(p: [f32; 4], q: &Point) -> f64 {
    let [x, y, z, refl] = p.map(f64::from);
    let h = x.hypot(y);
    let r = h.hypot(z);
    let raw = (r / 0.002).round();
    // the decoder's distance is the count times the resolution in f32
    assert!(
        (f64::from(q.distance) - raw * 0.002).abs() <= 3e-7 * r + 1e-6,
        "{q:?} vs {p:?}"
    );
    let err = (f64::from(q.x) - x)
        .hypot(f64::from(q.y) - y)
        .hypot(f64::from(q.z) - z);
    let bound = 0.001 + h * (0.005 * PI / 180.0) + 1e-4;
    assert!(err <= bound, "{q:?} vs {p:?}: {err} m > {bound} m");
    assert_eq!(q.intensity, (refl * 255.0).round() as f32, "{q:?} vs {p:?}");
    assert_eq!(q.ret, returns::STRONGEST);
    err / bound
}

/// The same packets written to a pcap (Ethernet/IPv4/UDP to port 2368) and replayed, with the calibration
/// written as ros-drivers YAML and loaded back, give the same scans as the direct feed: points, times, flags.
#[test]
fn simulated_pcap_decodes_to_the_same_scans() {
    let s = stream(2);
    let want = decode_direct(&s);
    let dir = std::env::temp_dir().join(format!("velofcn-velodyne-sim-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let pcap = dir.join("sim_hdl64.pcap");
    let yaml = dir.join("sim_hdl64.yaml");
    write_pcap(&pcap, &s.packets, HOUR_NS).unwrap();
    std::fs::write(&yaml, s.calib.to_yaml()).unwrap();
    let calib = Calibration::load(&yaml).unwrap();
    assert_eq!(calib, s.calib);
    let mut src = PcapSource::open(&pcap, &calib, Pace::Max).unwrap();
    let mut got = Vec::new();
    while let Some(scan) = src.next_scan().unwrap() {
        got.push(scan);
    }
    let stats = src.stats();
    std::fs::remove_dir_all(&dir).unwrap();
    assert_eq!(stats.data_packets, s.packets.len() as u64);
    assert_eq!(stats.skipped(), 0);
    assert_eq!(got.len(), 2);
    assert_eq!(got, want);
}
