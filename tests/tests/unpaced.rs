//! An unpaced file source (`--rate 0`) on the real processes: ingest reads the two KITTI fixture scans far
//! faster than infer runs the network, and holds each map back until detect's output is at most
//! `velofcn_service::credit::AHEAD` maps behind. So infer skips few maps and detect joins every box map with
//! its point map, where an unheld ingest floods them and most box maps lose their point map.

use std::time::Duration;

use velofcn_msgs::Stage;
use velofcn_tests::*;

#[test]
fn an_unpaced_file_source_runs_at_the_pipelines_pace() {
    let _serial = serial();
    let p = unique_prefix("unpaced");
    let mut tap = Tap::new(&p).unwrap();
    let kitti = root().join("crates/velofcn-kitti/tests/fixtures/training");
    let kitti = kitti.to_str().unwrap();
    let _pipeline = start_pipeline(&p, &["--rate", "0", "--kitti", kitti]).unwrap();
    let got = tap
        .collect(Duration::from_secs(120), |h| h.len() >= 16)
        .unwrap();
    // The first frames went out while infer loaded the model.
    let got = &got[4..];
    let (first, last) = (got[0], got[got.len() - 1]);
    let stat = |h: &velofcn_msgs::FrameHeader, s: Stage| h.stats[s.index()];
    // Over the frames seen, detect joined every box map with its point map, and infer skipped at most one map
    // in three (it takes the newest: with two maps queued it may find the second); each one is counted.
    let seen = last.seq - first.seq;
    let skipped = stat(&last, Stage::Infer).dropped_in - stat(&first, Stage::Infer).dropped_in;
    let unjoined = stat(&last, Stage::Detect).dropped_in - stat(&first, Stage::Detect).dropped_in;
    let seqs: Vec<u64> = got.iter().map(|h| h.seq).collect();
    assert_eq!(unjoined, 0, "over {seen} frames: {seqs:?}");
    assert!(3 * skipped <= seen, "{skipped} skipped of {seen}: {seqs:?}");
    assert_eq!(unaccounted(&first, &last), 0);
}
