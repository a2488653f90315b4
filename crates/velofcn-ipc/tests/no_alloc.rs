//! What a stage's wait for its input allocates once warm, watched by a counting global allocator:
//! - a wait that times out with nothing queued, and the send and the receive: nothing;
//! - a wait that an event wakes: at most the 2 allocations that iceoryx2 0.10's
//!   `WaitSet::wait_and_process_once` makes itself when an attachment fires (measured here; the
//!   `Waiter`'s own guards live in a fixed array).

use std::sync::atomic::Ordering;
use std::time::Duration;

use velofcn_ipc::{Bus, MapPublisher, MapSubscriber, TopicQos, Waiter};
use velofcn_msgs::{FrameHeader, POINT_MAP_PLANES, point_map_len, topics};

#[path = "../../../tests/support/counting_alloc.rs"]
mod counting_alloc;
use counting_alloc::ALLOCS;

fn allocs() -> usize {
    ALLOCS.load(Ordering::SeqCst)
}

#[test]
fn waiting_receiving_and_sending_allocate_nothing_of_ours_after_warm_up() {
    let prefix = format!("velofcn_noalloc_{}/", std::process::id());
    let qos = TopicQos::default();
    let (a, b) = (
        Bus::new("a", &prefix).unwrap(),
        Bus::new("b", &prefix).unwrap(),
    );
    let (rows, cols) = (4, 8);
    let mut publisher =
        MapPublisher::new(&a, topics::POINT_MAP, point_map_len(rows, cols), &qos).unwrap();
    let mut sub = MapSubscriber::new(&b, topics::POINT_MAP, POINT_MAP_PLANES, &qos).unwrap();
    let waiter = Waiter::new().unwrap();
    let mut woke = [false];
    for seq in 0..60 {
        let warm = seq >= 20;
        let mut loan = publisher.loan_for_overwrite().unwrap();
        *loan.header_mut() = FrameHeader::new(seq, 1, rows as u32, cols as u32, 6);
        let t0 = allocs();
        publisher.send(loan).unwrap();
        let t1 = allocs();
        waiter
            .wait_into(&[&sub], Duration::from_millis(200), &mut woke)
            .unwrap();
        assert!(woke[0]);
        let t2 = allocs();
        let s = sub.receive().unwrap().expect("the sample");
        assert_eq!(s.header().seq, seq);
        drop(s);
        let t3 = allocs();
        waiter
            .wait_into(&[&sub], Duration::from_millis(1), &mut woke)
            .unwrap();
        assert!(!woke[0], "nothing was queued");
        let t4 = allocs();
        if warm {
            assert_eq!(t1 - t0, 0, "frame {seq}: send");
            assert!(t2 - t1 <= 2, "frame {seq}: woken wait made {}", t2 - t1);
            assert_eq!(t3 - t2, 0, "frame {seq}: receive");
            assert_eq!(t4 - t3, 0, "frame {seq}: timed-out wait");
        }
    }
}
