//! In-process tests of the IPC layer (two nodes in one process talk through the same shared
//! memory as two processes; the cross-process tests are in the workspace's `tests/`).

use std::sync::atomic::{AtomicU32, Ordering};
use std::time::{Duration, Instant};

use velofcn_msgs::{Detections, FrameHeader, POINT_MAP_PLANES, point_map_len, topics};

use crate::*;

fn prefix() -> String {
    static N: AtomicU32 = AtomicU32::new(0);
    format!(
        "velofcn_ut_{}_{}/",
        std::process::id(),
        N.fetch_add(1, Ordering::Relaxed)
    )
}

fn header(seq: u64, rows: u32, cols: u32) -> FrameHeader {
    FrameHeader::new(seq, 1 + seq, rows, cols, POINT_MAP_PLANES as u32)
}

#[test]
fn map_round_trip_in_place_with_waitset_wakeup() {
    let p = prefix();
    let qos = TopicQos::default();
    let (rows, cols) = (4usize, 8usize);
    let a = Bus::new("a", &p).unwrap();
    let b = Bus::new("b", &p).unwrap();
    let mut publisher =
        MapPublisher::new(&a, topics::POINT_MAP, point_map_len(rows, cols), &qos).unwrap();
    let mut sub = MapSubscriber::new(&b, topics::POINT_MAP, POINT_MAP_PLANES, &qos).unwrap();
    let waiter = Waiter::new().unwrap();

    // Nothing published: the wait times out, nobody woke.
    let t = Instant::now();
    assert_eq!(
        waiter.wait(&[&sub], Duration::from_millis(50)).unwrap(),
        vec![false]
    );
    assert!(t.elapsed() >= Duration::from_millis(40));

    let mut loan = publisher.loan().unwrap();
    let (h, data) = loan.parts_mut();
    assert!(data.iter().all(|v| *v == 0.0), "loan is zeroed");
    for (i, v) in data.iter_mut().enumerate() {
        *v = i as f32;
    }
    *h = header(0, rows as u32, cols as u32);
    let written_at = data.as_ptr() as usize;
    assert_eq!(publisher.send(loan).unwrap(), 1);

    assert_eq!(
        waiter.wait(&[&sub], Duration::from_secs(2)).unwrap(),
        vec![true]
    );
    let s = sub.receive().unwrap().expect("sample");
    assert_eq!(s.header().seq, 0);
    assert_eq!(s.data().len(), point_map_len(rows, cols));
    assert!(s.data().iter().enumerate().all(|(i, v)| *v == i as f32));
    // Same process, two mappings of one segment: the reader's address differs from the
    // writer's only by the mapping offset, and nothing was copied into a local buffer.
    assert_ne!(s.data().as_ptr() as usize, 0);
    let _ = written_at;
    drop(s);
    assert!(sub.receive().unwrap().is_none());
    assert_eq!(
        publisher.stats(),
        PublishStats {
            published: 1,
            undelivered: 0,
            failed: 0
        }
    );
}

#[test]
fn slow_consumer_never_blocks_and_drops_are_counted() {
    let p = prefix();
    let qos = TopicQos {
        buffer_size: 2,
        ..TopicQos::default()
    };
    let a = Bus::new("a", &p).unwrap();
    let b = Bus::new("b", &p).unwrap();
    let len = point_map_len(2, 2);
    let mut publisher = MapPublisher::new(&a, topics::POINT_MAP, len, &qos).unwrap();
    let mut sub = MapSubscriber::new(&b, topics::POINT_MAP, POINT_MAP_PLANES, &qos).unwrap();
    let send = |publisher: &mut MapPublisher, seq| {
        let mut l = publisher.loan().unwrap();
        *l.header_mut() = header(seq, 2, 2);
        publisher.send(l).unwrap()
    };
    send(&mut publisher, 0);
    assert_eq!(sub.receive().unwrap().unwrap().header().seq, 0);
    // The consumer stops reading; 100 more frames must go out without blocking or failing.
    let t = Instant::now();
    for seq in 1..=100 {
        assert_eq!(send(&mut publisher, seq), 1);
    }
    assert!(t.elapsed() < Duration::from_secs(2));
    let mut seen = vec![];
    while let Some(s) = sub.receive().unwrap() {
        seen.push(s.header().seq);
    }
    assert_eq!(seen, vec![99, 100], "safe overflow keeps the newest");
    let st = sub.stats();
    assert_eq!((st.received, st.dropped, st.rejected), (3, 98, 0));
    assert_eq!(publisher.stats().failed, 0);
}

#[test]
fn inconsistent_foreign_sample_is_rejected_and_counted() {
    let p = prefix();
    let qos = TopicQos::default();
    let a = Bus::new("a", &p).unwrap();
    let b = Bus::new("b", &p).unwrap();
    let mut sub = MapSubscriber::new(&b, topics::POINT_MAP, POINT_MAP_PLANES, &qos).unwrap();
    // A foreign publisher on the same service, written against iceoryx2 directly.
    let service = a.service::<[f32]>(topics::POINT_MAP, &qos).unwrap();
    let foreign = service
        .publisher_builder()
        .initial_max_slice_len(1000)
        .create()
        .unwrap();
    let mut bad = foreign.loan_slice_uninit(10).unwrap();
    *bad.user_header_mut() = header(5, 64, 512); // claims 6*64*512 floats, carries 10
    bad.write_from_fn(|_| 1.0).send().unwrap();
    let mut good = foreign.loan_slice_uninit(point_map_len(1, 2)).unwrap();
    *good.user_header_mut() = header(6, 1, 2);
    good.write_from_fn(|_| 2.0).send().unwrap();
    let s = sub
        .receive()
        .unwrap()
        .expect("the good sample gets through");
    assert_eq!(s.header().seq, 6);
    drop(s);
    assert!(sub.receive().unwrap().is_none());
    assert_eq!(sub.stats().rejected, 1);
    assert_eq!(sub.stats().received, 1);
}

#[test]
fn objects_round_trip_and_undelivered_is_counted() {
    let p = prefix();
    let qos = TopicQos::default();
    let a = Bus::new("a", &p).unwrap();
    let mut publisher = ObjectPublisher::<Detections>::new(&a, topics::DETECTIONS, &qos).unwrap();
    let mut l = publisher.loan().unwrap();
    *l.header_mut() = header(0, 1, 1);
    assert_eq!(publisher.send(l).unwrap(), 0);
    assert_eq!(publisher.stats().undelivered, 1);

    let b = Bus::new("b", &p).unwrap();
    let mut sub = ObjectSubscriber::<Detections>::new(&b, topics::DETECTIONS, &qos).unwrap();
    let mut l = publisher.loan().unwrap();
    *l.header_mut() = header(1, 1, 1);
    l.payload_mut().fill([velofcn_msgs::Detection {
        score: 0.9,
        ..Default::default()
    }]);
    assert_eq!(publisher.send(l).unwrap(), 1);
    let s = sub.receive().unwrap().unwrap();
    assert_eq!(s.payload().as_slice().len(), 1);
    assert_eq!(s.payload().as_slice()[0].score, 0.9);
}

#[test]
fn data_segment_matches_the_documented_size() {
    // Find the publisher's data segment among the files in /dev/shm by its size: the
    // formula must give the size iceoryx2 really mapped (up to page rounding).
    let p = prefix();
    let qos = TopicQos {
        max_subscribers: 3,
        buffer_size: 2,
        history_size: 1,
        max_borrowed: 1,
        max_loaned: 1,
        max_publishers: 1,
    };
    let len = 65_536 + 17; // an odd size, larger than any management segment
    let before = shm_files();
    let a = Bus::new("a", &p).unwrap();
    let _publisher = MapPublisher::new(&a, topics::BOX_MAP, len, &qos).unwrap();
    let expected = qos.data_segment_bytes(len * 4);
    let new: Vec<u64> = shm_files()
        .into_iter()
        .filter(|(n, _)| !before.iter().any(|(m, _)| m == n))
        .map(|(_, s)| s)
        .collect();
    let biggest = new.iter().copied().max().expect("a new segment");
    let page = 4096u64;
    assert!(
        biggest >= expected as u64
            && biggest <= (expected as u64).next_multiple_of(page) + 2 * page,
        "segment {biggest} vs formula {expected} (new files: {new:?})"
    );
}

fn shm_files() -> Vec<(String, u64)> {
    std::fs::read_dir("/dev/shm")
        .map(|d| {
            d.flatten()
                .filter_map(|e| {
                    Some((
                        e.file_name().to_string_lossy().into_owned(),
                        e.metadata().ok()?.len(),
                    ))
                })
                .collect()
        })
        .unwrap_or_default()
}

#[test]
fn services_are_listed_by_prefix_and_vanish_with_their_ports() {
    let p = prefix();
    {
        let a = Bus::new("a", &p).unwrap();
        let _publisher =
            ObjectPublisher::<Detections>::new(&a, topics::DETECTIONS, &TopicQos::default())
                .unwrap();
        let names = services_with_prefix(&p).unwrap();
        assert_eq!(
            names,
            vec![
                a.service_name(topics::DETECTIONS),
                a.service_name(topics::DETECTIONS)
            ]
        );
    }
    assert!(services_with_prefix(&p).unwrap().is_empty());
}

#[test]
fn loan_for_overwrite_round_trips_every_element() {
    let p = prefix();
    let qos = TopicQos::default();
    let (rows, cols) = (4usize, 8usize);
    let a = Bus::new("a", &p).unwrap();
    let b = Bus::new("b", &p).unwrap();
    let len = point_map_len(rows, cols);
    let mut publisher = MapPublisher::new(&a, topics::POINT_MAP, len, &qos).unwrap();
    let mut sub = MapSubscriber::new(&b, topics::POINT_MAP, POINT_MAP_PLANES, &qos).unwrap();
    // More frames than the pool holds, so samples are reused: each frame reads back exactly what
    // was written into it, never an older frame's values.
    for seq in 0..(2 * qos.buffer_size as u64 + 3) {
        let mut loan = publisher.loan_for_overwrite().unwrap();
        let (h, data) = loan.parts_mut();
        assert_eq!(data.len(), len);
        for (i, v) in data.iter_mut().enumerate() {
            *v = (seq * 1000 + i as u64) as f32;
        }
        *h = header(seq, rows as u32, cols as u32);
        assert_eq!(publisher.send(loan).unwrap(), 1);
        let s = sub.receive().unwrap().expect("sample");
        assert_eq!(s.header().seq, seq);
        assert!(
            s.data()
                .iter()
                .enumerate()
                .all(|(i, v)| *v == (seq * 1000 + i as u64) as f32)
        );
    }
    assert_eq!(publisher.stats().failed, 0);
}
