//! Sensor time: each scan's `fired_at` is the packets' own timestamps (microseconds past the hour) mapped onto the
//! host's monotonic clock, for the real captures and for a synthetic HDL-64E stream across the hour, a sensor
//! reset and a forward step.

mod common;

use std::time::{Duration, Instant};

use common::*;
use velofcn_velodyne::encode::{Firing, HDL64_PACKETS_PER_SECOND, encode_firings};
use velofcn_velodyne::ideal::hdl64_calibration;
use velofcn_velodyne::{
    Calibration, DecoderConfig, Pace, PcapSource, Scan, ScanBuilder, ScanSource, clock::HOUR_NS,
};

const CAPTURES: [(&str, &str); 6] = [
    ("mrpt_sample_velodyne_hdl32.pcap", "rosdrivers_32db.yaml"),
    (
        "mrpt_sample_velodyne_vlp16_gps.pcap",
        "rosdrivers_VLP16db.yaml",
    ),
    ("rlu_hdl32_example.pcap", "rosdrivers_32db.yaml"),
    ("rlu_velodyne_example_vlp16.pcap", "rosdrivers_VLP16db.yaml"),
    ("nebula_vlp16.pcap", "rosdrivers_VLP16db.yaml"),
    ("nebula_vlp32.pcap", "rosdrivers_VeloView-VLP-32C.yaml"),
];

fn toh_of(p: &[u8]) -> u32 {
    u32::from_le_bytes([p[1200], p[1201], p[1202], p[1203]])
}

fn ns_after(origin: Instant, t: Instant) -> i64 {
    t.duration_since(origin).as_nanos() as i64
}

/// Every capture, fed record by record with its record time as the receive time on a replay clock that starts at
/// the first record: the scans' stamps increase by about a turn, no jump or wrap is seen, and each stamp is the
/// last point's timestamp plus a delay within the capture's own spread of record-minus-packet times, at most a
/// packet's duration after the record that completed the scan and not long before it.
#[test]
fn capture_stamps_are_the_last_fired_point_mapped_onto_the_replay_clock() {
    for (pcap, cal) in CAPTURES {
        let c = calib(cal);
        let mut b = ScanBuilder::new(&c, DecoderConfig::default());
        let frames = payloads(pcap);
        let t0 = frames[0].1;
        let delays: Vec<i64> = frames
            .iter()
            .filter(|(p, _)| p.len() == 1206)
            .map(|(p, t)| (*t - t0) as i64 - i64::from(toh_of(p)) * 1000)
            .collect();
        let spread = delays.iter().max().unwrap() - delays.iter().min().unwrap();
        // (scan, replay time of the record that completed it)
        let mut scans: Vec<(Scan, i64)> = Vec::new();
        for (p, t) in &frames {
            b.feed_at(p, *t, Some(t - t0));
            while let Some(s) = b.pop() {
                scans.push((s, (t - t0) as i64));
            }
        }
        b.finish();
        while let Some(s) = b.pop() {
            let end = (frames.last().unwrap().1 - t0) as i64;
            scans.push((s, end));
        }
        let clock = b.clock();
        assert_eq!(
            (clock.jumps, clock.hour_wraps, clock.invalid),
            (0, 0, 0),
            "{pcap}: {clock:?}"
        );
        assert_eq!(clock.packets, delays.len() as u64, "{pcap}");
        assert!(scans.len() >= 2, "{pcap}");
        let fired: Vec<i64> = scans
            .iter()
            .map(|(s, _)| ns_after(b.origin(), s.fired_at.expect("a stamp")))
            .collect();
        for (w, s) in fired.windows(2).zip(&scans[1..]) {
            assert!(w[1] > w[0], "{pcap}: stamps go back: {fired:?}");
            if s.0.full {
                let turn = w[1] - w[0];
                assert!(
                    (70_000_000..130_000_000).contains(&turn),
                    "{pcap}: a turn of {turn} ns"
                );
            }
        }
        // stamp_ns is the capture clock's time of the scan's first packet; + the last point's offset is the last
        // point's timestamp, on the capture clock.
        let lag: Vec<i64> = scans
            .iter()
            .zip(&fired)
            .map(|((s, _), f)| {
                let last = s.points.iter().map(|p| p.time_ns).max().unwrap();
                s.stamp_ns as i64 - t0 as i64 + i64::from(last) - f
            })
            .collect();
        let final_lag = *lag.last().unwrap();
        for l in &lag {
            assert!(
                (0..=spread).contains(&(final_lag - l)),
                "{pcap}: lags {lag:?} (spread {spread})"
            );
        }
        for ((s, completed), f) in scans.iter().zip(&fired) {
            if s.closed {
                assert!(
                    *f <= completed + 1_500_000 && *f > completed - 60_000_000,
                    "{pcap}: scan {} fired at {f}, completed by the record at {completed}",
                    s.seq
                );
            }
        }
    }
}

/// The same through `PcapSource`, at both paces: the recorded pace replays in real time, so each scan is
/// stamped when its last point was fired on the host's clock, which is just before it is handed out.
#[test]
fn pcap_sources_stamp_their_scans_on_the_host_clock() {
    let c = calib("rosdrivers_VLP16db.yaml");
    let path = data("pcap/nebula_vlp16.pcap");
    let mut src = PcapSource::open(&path, &c, Pace::Max).unwrap();
    let mut last = None;
    let mut n = 0;
    while let Some(s) = src.next_scan().unwrap() {
        let f = s.fired_at.unwrap();
        assert!(last.is_none_or(|l| f > l));
        last = Some(f);
        n += 1;
    }
    assert_eq!(n, 5);
    assert_eq!(src.clock().unwrap().jumps, 0);

    let mut src = PcapSource::open(&path, &c, Pace::Recorded).unwrap();
    let mut full = 0;
    while let Some(s) = src.next_scan().unwrap() {
        let now = Instant::now();
        let f = s.fired_at.unwrap();
        // the record that closed the scan is due after the last point was fired (a packet lasts 1.3 ms)
        assert!(f <= now + Duration::from_micros(1500), "{:?}", f - now);
        if s.closed {
            assert!(now - f < Duration::from_millis(500), "{:?}", now - f);
        }
        full += usize::from(s.full);
    }
    assert_eq!(full, 3);
}

/// A synthetic HDL-64E stream: firings 0.17 deg apart (a turn every ~101.6 ms), four lasers with a return each,
/// packets timed at the S2's 3472 a second from `start_toh_us`, received `300 us + jitter` after they were fired
/// on a host clock that starts at 1 s. `edit` rewrites packet `i`'s timestamp (a reset, a step).
struct Stream {
    calib: Calibration,
    packets: Vec<[u8; 1206]>,
    /// When packet i was fired on the host clock (ns), whatever its timestamp says.
    fired_ns: Vec<u64>,
    start_toh_us: u32,
}

const FLOOR_NS: u64 = 300_000;
const HOST0_NS: u64 = 1_000_000_000;
const STEP: u32 = 17;

fn stream(turns: u32, start_toh_us: u32, edit: impl Fn(usize, u32) -> u32) -> Stream {
    let calib = hdl64_calibration(&velofcn_sim::HDL64E_ELEVATIONS_DEG).unwrap();
    let n = (turns * 36_000).div_ceil(STEP) as usize;
    let firings: Vec<Firing> = (0..n)
        .map(|j| {
            let mut f = Firing::empty(((j as u32 * STEP) % 36_000) as u16);
            for laser in [0, 31, 32, 63] {
                f.set_range(&calib, laser, 10.0 + j as f64 * 1e-4, 50);
            }
            f
        })
        .collect();
    let mut packets = encode_firings(&firings, start_toh_us);
    let period_us = 1e6 / HDL64_PACKETS_PER_SECOND;
    let fired_ns = (0..packets.len())
        .map(|i| HOST0_NS + (i as f64 * period_us).round() as u64 * 1000)
        .collect();
    for (i, p) in packets.iter_mut().enumerate() {
        let toh = edit(i, toh_of(p));
        p[1200..1204].copy_from_slice(&toh.to_le_bytes());
    }
    Stream {
        calib,
        packets,
        fired_ns,
        start_toh_us,
    }
}

fn jitter_ns(i: usize) -> u64 {
    if i.is_multiple_of(50) {
        0
    } else {
        (i as u64 * 37 % 400) * 1000
    }
}

/// Feeds the stream; returns the scans and, for each, the receive time of the packet that closed it.
fn run(s: &Stream) -> (ScanBuilder, Vec<(Scan, u64)>) {
    let mut b = ScanBuilder::new(&s.calib, DecoderConfig::default());
    let mut out = Vec::new();
    for (i, p) in s.packets.iter().enumerate() {
        let received = s.fired_ns[i] + FLOOR_NS + jitter_ns(i);
        // the epoch-based stamp_ns: a host clock 100 hours after the epoch, at the sensor's first time past the hour
        let epoch = 100 * HOUR_NS + u64::from(s.start_toh_us) * 1000 - HOST0_NS + received;
        assert!(b.feed_at(p, epoch, Some(received)), "{:?}", b.last_error);
        while let Some(scan) = b.pop() {
            out.push((scan, received));
        }
    }
    (b, out)
}

/// When the last firing of turn `k` (of firings `STEP` apart from azimuth 0) was fired on the host clock.
fn last_firing_ns(s: &Stream, k: u32) -> u64 {
    let j = ((k + 1) * 36_000).div_ceil(STEP) as usize - 1;
    s.fired_ns[j / 6] + (j % 6) as u64 * 48_000
}

fn fired(b: &ScanBuilder, scan: &Scan) -> u64 {
    scan.fired_at.unwrap().duration_since(b.origin()).as_nanos() as u64
}

#[test]
fn the_hour_wrap_keeps_stamps_monotonic_and_each_is_the_last_fired_point() {
    // 3599.85 s past the hour: the sensor's clock wraps to 0 about 150 ms in, in the second turn
    let s = stream(5, 3_599_850_000, |_, t| t);
    let tohs: Vec<u32> = s.packets.iter().map(|p| toh_of(p)).collect();
    assert!(
        tohs.windows(2)
            .any(|w| w[0] > 3_599_990_000 && w[1] < 10_000),
        "the stream crosses the hour"
    );
    let (b, scans) = run(&s);
    assert_eq!(b.clock().hour_wraps, 1);
    assert_eq!(b.clock().jumps, 0);
    assert_eq!(b.clock().late, 0);
    assert_eq!(scans.len(), 4, "the four turns closed by a wrap");
    for (k, (scan, _)) in scans.iter().enumerate() {
        assert!(scan.closed && scan.full == (k > 0));
        // the stamp is the turn's last firing (the toh's 1-us rounding aside), plus the 300-us delay floor;
        // not the first point's, a turn earlier
        let want = last_firing_ns(&s, k as u32) + FLOOR_NS;
        let got = fired(&b, scan);
        assert_eq!(got, want, "turn {k}");
        let first = scan.points.iter().map(|p| p.time_ns).min().unwrap();
        let last = scan.points.iter().map(|p| p.time_ns).max().unwrap();
        assert!(k == 0 || last - first > 95_000_000, "{first} {last}");
    }
    let stamps: Vec<u64> = scans.iter().map(|(sc, _)| fired(&b, sc)).collect();
    for w in stamps.windows(2) {
        assert!(
            (101_000_000..102_200_000).contains(&(w[1] - w[0])),
            "{stamps:?}"
        );
    }
}

#[test]
fn a_sensor_reset_is_detected_counted_and_re_anchored() {
    // at packet 700 (~200 ms) the sensor's clock is reset back by 1234.5 s
    let reset = 700;
    let s = stream(8, 2_000_000_000, |i, t| {
        if i >= reset { t - 1_234_500_000 } else { t }
    });
    let (b, scans) = run(&s);
    let clock = b.clock();
    assert_eq!(clock.jumps, 1, "{clock:?}");
    assert_eq!(clock.hour_wraps, 0);
    // the packets of the first 200 ms after the reset are late until the step is confirmed
    let confirm = (0.2 * HDL64_PACKETS_PER_SECOND) as u64;
    assert!(
        (confirm - 2..=confirm + 2).contains(&clock.late),
        "{clock:?}"
    );
    let stamps: Vec<u64> = scans.iter().map(|(sc, _)| fired(&b, sc)).collect();
    for w in stamps.windows(2) {
        assert!(w[1] > w[0], "{stamps:?}");
    }
    let reset_ns = s.fired_ns[reset];
    let confirmed_ns = reset_ns + 200_000_000;
    for (k, (scan, closed_by)) in scans.iter().enumerate() {
        let got = fired(&b, scan);
        let want = last_firing_ns(&s, k as u32) + FLOOR_NS;
        let first_packet_ns = got - u64::from(scan.points.last().unwrap().time_ns);
        if got < reset_ns {
            assert_eq!(got, want, "turn {k}, before the reset");
        } else if first_packet_ns > confirmed_ns + 20_000_000 {
            // after the re-anchor: as good as before, up to the first packets' jitter
            assert!(
                got >= want && got - want <= 400_000,
                "turn {k}: {got} {want}"
            );
        } else if *closed_by < confirmed_ns {
            // suspect: its packets are stamped when they came (the last point at most a packet's 288 us later)
            assert!(
                got > want && got <= closed_by + 288_000,
                "turn {k}: {got} {want} {closed_by}"
            );
        }
    }
}

#[test]
fn a_forward_step_re_anchors_at_once() {
    let step = 900;
    let s = stream(
        6,
        1_000_000_000,
        |i, t| {
            if i >= step { t + 10_000_000 } else { t }
        },
    );
    let (b, scans) = run(&s);
    assert_eq!(b.clock().jumps, 1);
    assert_eq!(b.clock().late, 0);
    let step_ns = s.fired_ns[step];
    let mut prev = 0;
    for (k, (scan, _)) in scans.iter().enumerate() {
        let got = fired(&b, scan);
        let want = last_firing_ns(&s, k as u32) + FLOOR_NS;
        assert!(got > prev);
        prev = got;
        if got < step_ns {
            assert_eq!(got, want, "turn {k}");
        } else {
            assert!(
                got >= want && got - want <= 400_000,
                "turn {k}: {got} {want}"
            );
        }
    }
}

/// `feed` without a host clock leaves `fired_at` unset, as before.
#[test]
fn no_host_clock_no_stamp() {
    let s = stream(2, 0, |_, t| t);
    let mut b = ScanBuilder::new(&s.calib, DecoderConfig::default());
    for p in &s.packets {
        b.feed(p, HOUR_NS + u64::from(toh_of(p)) * 1000);
    }
    b.finish();
    let scans: Vec<Scan> = std::iter::from_fn(|| b.pop()).collect();
    assert!(!scans.is_empty() && scans.iter().all(|s| s.fired_at.is_none()));
    assert_eq!(b.clock().packets, 0);
}
