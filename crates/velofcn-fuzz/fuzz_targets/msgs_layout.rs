//! A foreign publisher's sample: a `FrameHeader` made field by field from the input (schema version, planes,
//! rows, columns, stamps), a payload length, and a `Detections` / `Tracks` count, through every check a
//! subscriber makes before it reads a sample in place (`check_map`, `point_map`, `BoxMapView::new`, the
//! objects' `as_slice`) and the latency arithmetic on the stamps. Nothing may panic or read out of bounds.
#![no_main]

use libfuzzer_sys::fuzz_target;
use velofcn_msgs::{
    BOX_MAP_PLANES, BoxMapView, Detections, FrameHeader, MAX_DETECTIONS, MAX_TRACKS,
    POINT_MAP_PLANES, SCHEMA_VERSION, Stage, Tracks, check_map, point_map,
};

/// Reads little-endian integers off the input, zeros once it runs out.
struct Bytes<'a>(&'a [u8]);

impl Bytes<'_> {
    fn take<const N: usize>(&mut self) -> [u8; N] {
        let mut b = [0u8; N];
        let n = N.min(self.0.len());
        b[..n].copy_from_slice(&self.0[..n]);
        self.0 = &self.0[n..];
        b
    }
    fn u8(&mut self) -> u8 {
        self.take::<1>()[0]
    }
    fn u32(&mut self) -> u32 {
        u32::from_le_bytes(self.take())
    }
    fn u64(&mut self) -> u64 {
        u64::from_le_bytes(self.take())
    }
}

/// Small values most of the time (so that valid layouts are found), any value otherwise.
fn dim(b: &mut Bytes<'_>) -> u32 {
    let v = b.u32();
    match b.u8() % 4 {
        0 => v,
        1 => v % 9000,
        _ => v % 16,
    }
}

fuzz_target!(|data: &[u8]| {
    let mut b = Bytes(data);
    let mut h = FrameHeader::default();
    h.schema_version = match b.u8() % 4 {
        0 => b.u32(),
        _ => SCHEMA_VERSION,
    };
    h.planes = match b.u8() % 4 {
        0 => b.u32(),
        1 => POINT_MAP_PLANES as u32,
        _ => BOX_MAP_PLANES as u32,
    };
    h.seq = b.u64();
    h.sensor_stamp_ns = b.u64();
    h.rows = dim(&mut b);
    h.cols = dim(&mut b);
    for s in &mut h.stamps {
        s.start_ns = b.u64();
        s.end_ns = b.u64();
    }
    for s in &mut h.stats {
        s.pid = b.u32();
        s.generation = b.u32();
        s.received = b.u64();
    }
    // the payload: the header's own length, or one off it, or any length (capped so the fuzzer stays fast)
    let cells = h.rows as usize * h.cols as usize;
    let implied = cells.saturating_mul(h.planes as usize);
    let len = match b.u8() % 4 {
        0 => implied,
        1 => implied.wrapping_add(1),
        2 => implied.wrapping_sub(1),
        _ => b.u32() as usize,
    };
    // check_map takes any length without a buffer
    for planes in [POINT_MAP_PLANES, BOX_MAP_PLANES, h.planes as usize] {
        if let Ok(c) = check_map(&h, len, planes) {
            assert_eq!(c, cells);
            assert_eq!(len, planes * cells);
        }
    }
    const CAP: usize = 1 << 20;
    if len <= CAP {
        let payload = vec![0.5f32; len];
        if let Ok(m) = point_map(&h, &payload) {
            assert_eq!((m.rows(), m.cols()), (h.rows as usize, h.cols as usize));
            for p in velofcn_msgs::Plane::ALL {
                assert_eq!(m.plane(p).len(), cells);
            }
            assert_eq!(m.fcn_input().len(), 2 * cells);
        }
        if let Ok(v) = BoxMapView::new(&h, &payload) {
            assert_eq!((v.rows(), v.cols()), (h.rows as usize, h.cols as usize));
            assert_eq!(v.objectness().len(), 2 * cells);
            assert_eq!(v.boxes().len(), 24 * cells);
            assert_eq!(v.heading().len(), 2 * cells);
            assert_eq!(v.boxes_and_heading().len(), 26 * cells);
        }
    }
    for s in Stage::ALL {
        let _ = h.latency_to_ns(s);
        let _ = h.stamp(s).duration_ns();
        for t in Stage::ALL {
            let _ = h.gap_ns(s, t);
        }
    }
    let mut d = Detections::default();
    d.count = b.u32();
    d.truncated = b.u32();
    assert!(d.as_slice().len() <= MAX_DETECTIONS);
    let mut t = Tracks::default();
    t.count = b.u32();
    assert!(t.as_slice().len() <= MAX_TRACKS);
});
