//! A synthetic frame encoded, recorded and read back; the joiner; the output-path checks.

use std::path::PathBuf;

use velofcn_msgs::{
    Detection, Detections, FrameHeader, POINT_MAP_PLANES, Plane, StageStamp, Track, Tracks,
    point_map, point_map_len,
};

use crate::*;

const ROWS: usize = 4;
const COLS: usize = 8;
/// The sensor stamp of the synthetic frame, CLOCK_MONOTONIC ns.
const SENSOR_NS: u64 = 5_000_000_000;
/// The clock map used: monotonic 0 is Unix 1_700_000_000 s.
const EPOCH_NS: u64 = 1_700_000_000_000_000_000;

fn tmp(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("velofcn-foxglove-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    dir.join(name)
}

/// A 4 x 8 point map with cells 3, 10 and 17 filled; cell k has x = k, y = -k, z = k / 10, intensity k / 100.
fn map() -> Vec<f32> {
    let n = ROWS * COLS;
    let mut data = vec![0.0f32; point_map_len(ROWS, COLS)];
    for k in [3usize, 10, 17] {
        let kf = k as f32;
        for (p, v) in [
            (Plane::X, kf),
            (Plane::Y, -kf),
            (Plane::Z, kf / 10.0),
            (Plane::Intensity, kf / 100.0),
            (Plane::D, kf * std::f32::consts::SQRT_2),
            (Plane::Mask, 1.0),
        ] {
            data[p.index() * n + k] = v;
        }
    }
    data
}

fn header(seq: u64) -> FrameHeader {
    let mut h = FrameHeader::new(
        seq,
        SENSOR_NS + seq * 100_000_000,
        ROWS as u32,
        COLS as u32,
        POINT_MAP_PLANES as u32,
    );
    let s = h.sensor_stamp_ns;
    // ingest 1-3 ms, infer 4-44 ms, detect 45-50 ms after the sensor stamp.
    for (i, (a, b)) in [(1, 3), (4, 44), (45, 50)].into_iter().enumerate() {
        h.stamps[i] = StageStamp {
            start_ns: s + a * 1_000_000,
            end_ns: s + b * 1_000_000,
        };
    }
    h
}

fn car(x: f32, yaw: f32, score: f32) -> Detection {
    Detection {
        x,
        y: 2.0,
        z: -0.9,
        length: 4.2,
        width: 1.8,
        height: 1.5,
        yaw,
        score,
        support: 7,
        heading_confidence: 0.9,
        ..Detection::default()
    }
}

fn objects() -> (Detections, Tracks) {
    let mut d = Detections::default();
    d.fill([car(12.0, 0.5, 3.3), car(30.0, -1.0, 1.5)]);
    let mut t = Tracks::default();
    t.fill([Track {
        id: 42,
        bbox: car(12.1, 0.5, 3.0),
        vx: 3.0,
        vy: 4.0,
        age: 9,
        misses: 0,
    }]);
    (d, t)
}

fn clock() -> ClockMap {
    ClockMap::new(0, EPOCH_NS)
}

#[test]
fn a_recording_reads_back_with_its_channels_boxes_and_stamps() {
    let path = tmp("synthetic.mcap");
    let _ = std::fs::remove_file(&path);
    let data = map();
    let (d, t) = objects();
    let mut rec = Recorder::create(&path, false).unwrap();
    for seq in 0..3 {
        let h = header(seq);
        let points = point_map(&h, &data).unwrap();
        let frame = FrameView {
            header: &h,
            points,
            detections: &d,
            tracks: &t,
        };
        rec.write(&frame, &clock());
    }
    assert_eq!(rec.finish().unwrap(), 3);

    let r = read_recording(&std::fs::read(&path).unwrap()).unwrap();
    let expect = [
        (
            TOPIC_TRANSFORMS,
            "foxglove.FrameTransforms",
            "protobuf",
            "protobuf",
        ),
        (TOPIC_POINTS, "foxglove.PointCloud", "protobuf", "protobuf"),
        (
            TOPIC_DETECTIONS,
            "foxglove.SceneUpdate",
            "protobuf",
            "protobuf",
        ),
        (TOPIC_TRACKS, "foxglove.SceneUpdate", "protobuf", "protobuf"),
        (TOPIC_LATENCY, LATENCY_SCHEMA, "jsonschema", "json"),
    ];
    assert_eq!(r.channels.len(), expect.len(), "{:?}", r.channels);
    for (topic, schema, schema_enc, msg_enc) in expect {
        let c = r.channel(topic).unwrap_or_else(|| panic!("no {topic}"));
        assert_eq!(
            (c.schema_name.as_str(), c.schema_encoding.as_str()),
            (schema, schema_enc)
        );
        assert_eq!((c.message_encoding.as_str(), c.messages), (msg_enc, 3));
    }
    assert_eq!(r.frames.len(), 3);

    let f = &r.frames[1];
    let t_ns = EPOCH_NS + SENSOR_NS + 100_000_000;
    assert_eq!((f.log_time_ns, f.cloud_stamp_ns), (t_ns, t_ns));
    assert_eq!(f.cloud_frame, SENSOR_FRAME);
    assert_eq!(
        f.points,
        vec![
            [3.0, -3.0, 0.3, 0.03],
            [10.0, -10.0, 1.0, 0.1],
            [17.0, -17.0, 1.7, 0.17]
        ]
    );
    assert_eq!(
        f.transforms,
        vec![(
            BASE_FRAME.into(),
            SENSOR_FRAME.into(),
            [0.0, 0.0, SENSOR_HEIGHT_M]
        )]
    );

    assert_eq!(f.detections.len(), 2);
    let b = &f.detections[0];
    assert_eq!(
        (b.id.as_str(), b.frame_id.as_str()),
        ("det-0", SENSOR_FRAME)
    );
    assert_eq!(b.center, [12.0, 2.0, -0.8999999761581421]);
    assert!((b.size[0] - 4.2).abs() < 1e-6 && (b.size[1] - 1.8).abs() < 1e-6);
    assert!((b.yaw - 0.5).abs() < 1e-6, "{}", b.yaw);
    assert_eq!((b.color, b.label.as_str()), (DETECTION_COLOR, "det 0 3.3"));
    assert_eq!(b.timestamp_ns, t_ns);
    assert!((f.detections[1].yaw + 1.0).abs() < 1e-6);

    let tr = &f.tracks[0];
    assert_eq!(
        (tr.id.as_str(), tr.label.as_str()),
        ("track-42", "#42 5.0 m/s")
    );
    assert_eq!(tr.color, track_color(42));

    let l = f.latency.as_ref().unwrap();
    assert_eq!((l.seq, l.sensor_stamp_ns), (1, SENSOR_NS + 100_000_000));
    assert_eq!((l.points, l.detections, l.tracks), (3, 2, 1));
    let near = |a: Option<f64>, b: f64| a.is_some_and(|a| (a - b).abs() < 1e-9);
    assert!(near(l.ingest_ms, 2.0) && near(l.infer_ms, 40.0) && near(l.detect_ms, 5.0));
    assert!(near(l.ingest_to_infer_ms, 1.0) && near(l.infer_to_detect_ms, 1.0));
    assert!(near(l.end_to_end_ms, 50.0), "{l:?}");
    assert_eq!(l.stamps[1].end_ns, SENSOR_NS + 100_000_000 + 44_000_000);
}

#[test]
fn latency_is_null_where_a_stamp_is_missing() {
    let data = map();
    let (d, t) = objects();
    let mut h = header(0);
    h.stamps[2] = StageStamp::default();
    let f = FrameView {
        header: &h,
        points: point_map(&h, &data).unwrap(),
        detections: &d,
        tracks: &t,
    };
    let json = serde_json::to_value(Latency::of(&f)).unwrap();
    assert!(json["detect_ms"].is_null() && json["end_to_end_ms"].is_null());
    assert_eq!(json["infer_ms"], 40.0);
    // The advertised schema is valid JSON and names every field the message has.
    let schema: serde_json::Value = serde_json::from_str(Latency::SCHEMA).unwrap();
    for key in json.as_object().unwrap().keys() {
        assert!(schema["properties"].get(key).is_some(), "{key}");
    }
}

#[test]
fn track_colours_are_stable_and_differ_between_neighbours() {
    assert_eq!(track_color(7), track_color(7));
    for id in 0..50u64 {
        let (a, b) = (track_color(id), track_color(id + 1));
        let diff: f64 = (0..3).map(|i| (a[i] - b[i]).abs()).sum();
        assert!(diff > 0.3, "{id}: {a:?} {b:?}");
        assert!(a.iter().all(|v| (0.0..=1.0).contains(v)));
    }
}

#[test]
fn clock_map_shifts_and_clamps() {
    let c = ClockMap::new(1_000, 5_000);
    assert_eq!(c.unix_ns(2_000), 6_000);
    assert_eq!(ClockMap::new(5_000, 1_000).unix_ns(0), 0);
    let mut h = header(0);
    h.sensor_stamp_ns = 0;
    assert_eq!(c.frame_time_ns(&h), 4_000 + h.stamps[2].end_ns);
}

#[test]
fn the_joiner_completes_frames_in_any_order_and_counts_lost_ones() {
    let data = map();
    let (d, t) = objects();
    let mut j = FrameJoiner::new(2);
    // Frame 0: points, tracks, detections.
    assert_eq!(j.push_points(&header(0), &data), None);
    assert_eq!(j.push_tracks(&header(0), &t), None);
    let i = j.push_detections(&header(0), &d).unwrap();
    let f = j.frame(i).unwrap().unwrap();
    assert_eq!((f.header.seq, f.points.filled()), (0, 3));
    assert_eq!(f.detections.as_slice().len(), 2);
    j.release(i);
    assert!(j.frame(i).is_none());
    // Frame 1 loses its tracks; frames 2 and 3 push it out of the two slots.
    j.push_points(&header(1), &data);
    j.push_detections(&header(1), &d);
    j.push_points(&header(2), &data);
    j.push_points(&header(3), &data);
    assert_eq!(j.incomplete(), 1);
    assert_eq!(j.push_tracks(&header(1), &t), None);
    j.push_detections(&header(3), &d);
    assert!(j.push_tracks(&header(3), &t).is_some());
    assert_eq!(j.joined(), 2);
    // A point map that does not match its header is an error, not a panic.
    let mut bad = header(9);
    bad.cols += 1;
    j.push_points(&bad, &data);
    j.push_detections(&bad, &d);
    let i = j.push_tracks(&bad, &t).unwrap();
    assert!(j.frame(i).unwrap().is_err());
}

#[test]
fn bad_output_paths_are_refused_with_the_path_named() {
    let dir = tmp("paths");
    std::fs::create_dir_all(&dir).unwrap();
    let file = dir.join("exists.mcap");
    std::fs::write(&file, b"x").unwrap();
    let cases = [
        (dir.join("missing/out.mcap"), "does not exist"),
        (dir.clone(), "is a directory"),
        (file.clone(), "already exists"),
        (file.join("out.mcap"), "is not a folder"),
    ];
    for (path, why) in cases {
        let e = Recorder::create(&path, false).err().expect("refused");
        let text = e.to_string();
        assert!(text.contains(&path.display().to_string()), "{text}");
        assert!(text.contains(why), "{text}");
    }
    // --force replaces an existing file.
    assert!(check_output_path(&file, true).is_ok());
    Recorder::create(&file, true).unwrap().finish().unwrap();
    assert!(
        read_recording(&std::fs::read(&file).unwrap())
            .unwrap()
            .frames
            .is_empty()
    );
}

#[test]
fn garbage_is_an_error_not_a_panic() {
    assert!(matches!(
        read_recording(b"not an mcap file"),
        Err(FoxgloveError::Mcap(_))
    ));
}

#[test]
fn the_shipped_layout_shows_these_topics_in_the_sensor_frame() {
    let layout: serde_json::Value =
        serde_json::from_str(include_str!("../../../docs/foxglove-layout.json")).unwrap();
    let panel = &layout["configById"]["3D!velofcn"];
    assert_eq!(panel["followTf"], SENSOR_FRAME);
    for topic in [TOPIC_POINTS, TOPIC_DETECTIONS, TOPIC_TRACKS] {
        assert_eq!(panel["topics"][topic]["visible"], true, "{topic}");
    }
    assert_eq!(panel["topics"][TOPIC_POINTS]["colorField"], "intensity");
    // Every plotted path is a field of the latency message.
    let fields = serde_json::from_str::<serde_json::Value>(Latency::SCHEMA).unwrap();
    let paths = layout["configById"]["Plot!velofcnlatency"]["paths"]
        .as_array()
        .unwrap();
    assert!(paths.len() >= 4);
    for p in paths {
        let v = p["value"].as_str().unwrap();
        let field = v.strip_prefix(&format!("{TOPIC_LATENCY}.")).expect(v);
        assert!(fields["properties"].get(field).is_some(), "{v}");
    }
}
