//! A Rust consumer that prints detections beside a running pipeline:
//! `cargo run -p velofcn-ipc --example print_detections -- [prefix] [frames]`.
//!
//! It subscribes to `velofcn/detections` and reads each sample in place; starting or stopping
//! it changes nothing in the pipeline (safe overflow: it can never slow a producer).

use std::time::Duration;

use velofcn_ipc::{Bus, ObjectSubscriber, TopicQos, Waiter};
use velofcn_msgs::{Detections, topics};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let mut args = std::env::args().skip(1);
    let prefix = args.next().unwrap_or_default();
    let frames: u64 = args.next().map(|s| s.parse()).transpose()?.unwrap_or(0);
    let bus = Bus::new("velofcn_print_detections", &prefix)?;
    let mut sub =
        ObjectSubscriber::<Detections>::new(&bus, topics::DETECTIONS, &TopicQos::default())?;
    let waiter = Waiter::new()?;
    let mut seen = 0;
    while frames == 0 || seen < frames {
        waiter.wait(&[&sub], Duration::from_millis(500))?;
        while let Some(s) = sub.receive()? {
            let h = s.header();
            println!(
                "frame {}: {} detections",
                h.seq,
                s.payload().as_slice().len()
            );
            for d in s.payload().as_slice() {
                println!(
                    "  x={:.1} y={:.1} z={:.1} l={:.1} w={:.1} h={:.1} yaw={:.2} score={:.2}",
                    d.x, d.y, d.z, d.length, d.width, d.height, d.yaw, d.score
                );
            }
            seen += 1;
        }
    }
    Ok(())
}
