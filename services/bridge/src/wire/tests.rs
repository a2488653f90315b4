//! The wire format's round trips and field names.

use super::*;

fn header() -> FrameHeader {
    let mut h = FrameHeader::new(42, 1_000_000, 64, 512, 0);
    h.stamps[Stage::Ingest.index()] = StageStamp {
        start_ns: 1_000_100,
        end_ns: 1_004_000,
    };
    h.stamps[Stage::Infer.index()] = StageStamp {
        start_ns: 1_004_100,
        end_ns: 1_030_000,
    };
    h.stamps[Stage::Detect.index()] = StageStamp {
        start_ns: 1_030_100,
        end_ns: 1_032_000,
    };
    h.stats[Stage::Detect.index()].pid = 4242;
    h.stats[Stage::Detect.index()].generation = 3;
    h
}

fn detection(i: usize) -> Detection {
    Detection {
        x: 10.5 + i as f32,
        y: -3.25,
        z: -0.8,
        length: 4.2,
        width: 1.8,
        height: 1.5,
        yaw: 0.1 * i as f32,
        score: 12.75,
        support: 7 + i as u32,
        heading_confidence: 0.875,
        confidence: 0.625,
    }
}

#[test]
fn detections_round_trip_with_every_field() {
    let dets: Vec<Detection> = (0..3).map(detection).collect();
    let mut msg = DetectionsMsg::with_capacity(8);
    msg.set(WireFrame::new(&header(), 1_033_000), 2, &dets);
    let mut buf = Vec::new();
    encode(&msg, &mut buf).unwrap();
    let back: DetectionsMsg = serde_json::from_slice(&buf).unwrap();
    assert_eq!(back, msg);
    assert_eq!(back.detections.len(), 3);
    assert_eq!(back.detections[2].support, 9);
    assert_eq!(back.frame.stamps.detect.end_ns, 1_032_000);
    assert_eq!(
        (back.frame.detect_pid, back.frame.detect_generation),
        (4242, 3)
    );
    // Readable without our types: the field names are the documented ones.
    let v: serde_json::Value = serde_json::from_slice(&buf).unwrap();
    assert_eq!(v["schema"], WIRE_SCHEMA);
    assert_eq!(v["kind"], "detections");
    assert_eq!(v["frame"]["seq"], 42);
    assert_eq!(v["frame"]["sensor_stamp_ns"], 1_000_000);
    assert_eq!(v["frame"]["stamps"]["infer"]["start_ns"], 1_004_100);
    let d = &v["detections"][0];
    for key in [
        "x",
        "y",
        "z",
        "length",
        "width",
        "height",
        "yaw",
        "score",
        "support",
        "heading_confidence",
        "confidence",
    ] {
        assert!(d.get(key).is_some(), "missing {key}: {d}");
    }
    assert_eq!(d["x"].as_f64(), Some(10.5));
    assert_eq!(d["confidence"].as_f64(), Some(0.625));
    // f32 is written in its shortest form (4.2, not 4.199999809265137).
    // Reused: a second, shorter frame leaves nothing of the first.
    msg.set(WireFrame::new(&header(), 1), 0, &dets[..1]);
    encode(&msg, &mut buf).unwrap();
    let back: DetectionsMsg = serde_json::from_slice(&buf).unwrap();
    assert_eq!((back.detections.len(), back.truncated), (1, 0));
}

#[test]
fn tracks_round_trip_and_name_the_box() {
    let tracks = [Track {
        id: 17,
        bbox: detection(1),
        vx: 2.5,
        vy: -0.5,
        age: 30,
        misses: 1,
    }];
    let mut msg = TracksMsg::with_capacity(4);
    msg.set(WireFrame::new(&header(), 5), 0, &tracks);
    let mut buf = Vec::new();
    encode(&msg, &mut buf).unwrap();
    let back: TracksMsg = serde_json::from_slice(&buf).unwrap();
    assert_eq!(back, msg);
    let v: serde_json::Value = serde_json::from_slice(&buf).unwrap();
    assert_eq!(v["tracks"][0]["id"], 17);
    assert_eq!(v["tracks"][0]["box"]["length"].as_f64(), Some(4.2));
    assert_eq!(v["tracks"][0]["vx"].as_f64(), Some(2.5));
}

#[test]
fn points_keep_every_stride_th_valid_cell() {
    use velofcn_msgs::Plane;
    let (rows, cols) = (2, 4);
    let n = rows * cols;
    let mut data = vec![0.0f32; 6 * n];
    for k in 0..n {
        data[Plane::X as usize * n + k] = k as f32;
        data[Plane::Intensity as usize * n + k] = 0.5;
        // cells 1, 3, 5, 7 hold a point
        data[Plane::Mask as usize * n + k] = (k % 2) as f32;
    }
    let map = velofcn_msgs::PointMapRef::new(rows, cols, &data).unwrap();
    let mut msg = PointsMsg::with_capacity(n, 2);
    msg.set(WireFrame::default(), map);
    assert_eq!(msg.x, vec![1.0, 5.0]);
    assert_eq!(msg.intensity, vec![0.5, 0.5]);
    let mut buf = Vec::new();
    encode(&msg, &mut buf).unwrap();
    let back: PointsMsg = serde_json::from_slice(&buf).unwrap();
    assert_eq!(back, msg);
    assert_eq!((back.rows, back.cols, back.stride), (2, 4, 2));
}

#[test]
fn unknown_fields_are_ignored_by_readers() {
    let text = r#"{"schema":1,"kind":"detections","frame":{"seq":1,"sensor_stamp_ns":2,
        "stamps":{"ingest":{"start_ns":0,"end_ns":0},"infer":{"start_ns":0,"end_ns":0},
        "detect":{"start_ns":0,"end_ns":0}},"detect_pid":0,"detect_generation":0,"bridge_ns":3,
        "later":true},"truncated":0,"detections":[],"added_in_a_later_minor":[1,2]}"#;
    let m: DetectionsMsg = serde_json::from_str(text).unwrap();
    assert_eq!((m.frame.seq, m.frame.bridge_ns), (1, 3));
}
