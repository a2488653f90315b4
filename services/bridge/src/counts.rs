//! What the bridge counts, per key: every sample it reads from iceoryx2 is published, or counted
//! as undelivered and why.

use serde::{Deserialize, Serialize};
use velofcn_ipc::ReceiveStats;

/// The counters of one key (`detections`, `tracks` or `points`).
#[derive(Debug, Default, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct KeyCounts {
    /// Samples read from iceoryx2.
    pub received: u64,
    /// Handed to Zenoh while at least one subscriber matched the key.
    pub published: u64,
    /// Handed to Zenoh while no subscriber matched: delivered to nobody.
    pub unmatched: u64,
    /// Not handed to Zenoh: no session (its open is failing, e.g. the router is down).
    pub no_session: u64,
    /// Encoding or `put` failed.
    pub failed: u64,
    /// Sequence numbers missing on the bridge's iceoryx2 subscriber (lost before it read them).
    pub dropped_in: u64,
    /// Samples iceoryx2 delivered malformed (another schema version), skipped.
    pub rejected: u64,
}

impl KeyCounts {
    /// Frames that reached no Zenoh subscriber: `unmatched + no_session + failed`.
    pub fn undelivered(&self) -> u64 {
        self.unmatched + self.no_session + self.failed
    }

    /// Takes the subscriber's own counters (gaps and rejects).
    pub fn observe(&mut self, r: ReceiveStats) {
        self.dropped_in = r.dropped;
        self.rejected = r.rejected;
    }
}

/// The bridge's counters, as `--stats-file` writes them.
#[derive(Debug, Default, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct BridgeCounts {
    /// `velofcn/<prefix>/detections`.
    pub detections: KeyCounts,
    /// `velofcn/<prefix>/tracks`.
    pub tracks: KeyCounts,
    /// `velofcn/<prefix>/points` (all zero unless `[bridge] points`).
    pub points: KeyCounts,
    /// Zenoh sessions opened (1 normally; Zenoh itself reconnects a session's links).
    pub session_opens: u64,
    /// Failed attempts to open the session.
    pub session_failures: u64,
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn undelivered_sums_the_reasons_and_round_trips() {
        let mut k = KeyCounts {
            received: 10,
            published: 4,
            unmatched: 3,
            no_session: 2,
            failed: 1,
            ..Default::default()
        };
        assert_eq!(k.undelivered(), 6);
        assert_eq!(k.published + k.undelivered(), k.received);
        k.observe(ReceiveStats {
            dropped: 5,
            rejected: 1,
            ..Default::default()
        });
        assert_eq!((k.dropped_in, k.rejected), (5, 1));
        let c = BridgeCounts {
            tracks: k,
            session_opens: 1,
            ..Default::default()
        };
        let text = serde_json::to_string(&c).unwrap();
        assert!(text.contains("\"unmatched\":3"), "{text}");
        assert_eq!(serde_json::from_str::<BridgeCounts>(&text).unwrap(), c);
    }
}
