//! Per-stage, per-gap and end-to-end latency histograms over the frames of the last topic.

use hdrhistogram::Histogram;
use serde::Serialize;
use velofcn_msgs::{FrameHeader, MAX_STAGES, STAGE_NAMES, Stage};

/// Latencies are kept in microseconds, 1 us to 100 s, 3 significant digits.
fn histogram() -> Histogram<u64> {
    // The bounds are constants that hdrhistogram accepts (low >= 1, high >= 2 * low, sigfig <= 5).
    Histogram::new_with_bounds(1, 100_000_000, 3).unwrap_or_else(|_| unreachable!("valid bounds"))
}

/// One row of the latency table, microseconds.
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct LatencyRow {
    /// What is measured (`stage ingest`, `gap ingest->infer`, `end-to-end ...`).
    pub name: String,
    /// Frames measured.
    pub count: u64,
    /// Median.
    pub p50_us: u64,
    /// 90th percentile.
    pub p90_us: u64,
    /// 99th percentile.
    pub p99_us: u64,
    /// Maximum.
    pub max_us: u64,
}

/// CPU use of one stage's process over the frames seen.
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct CpuRow {
    /// Stage name.
    pub stage: String,
    /// Process id (the latest seen).
    pub pid: u32,
    /// CPU time used between the first and the last frame of this pid, milliseconds.
    pub cpu_ms: f64,
    /// That CPU time over the wall time between those frames, percent of one core.
    pub cpu_percent: f64,
}

/// Counters one stage reported in the last frame seen.
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct StageCounterRow {
    /// Stage name.
    pub stage: String,
    /// Frames received by the stage.
    pub received: u64,
    /// Input sequence gaps the stage counted.
    pub dropped_in: u64,
    /// Input samples the stage rejected.
    pub rejected: u64,
    /// Frames it published.
    pub published: u64,
    /// Frames it could not publish or that reached no subscriber.
    pub dropped_out: u64,
}

/// The report: latency table, frame accounting and CPU.
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct LatencyReport {
    /// Frames seen on the observed topic.
    pub frames_seen: u64,
    /// Sequence numbers missing between the first and last frame seen.
    pub frames_dropped: u64,
    /// Times the sequence restarted (ingest restarted).
    pub resyncs: u64,
    /// First sequence number seen.
    pub first_seq: Option<u64>,
    /// Last sequence number seen.
    pub last_seq: Option<u64>,
    /// Frames per second over the frames seen.
    pub throughput_hz: f64,
    /// Latency rows.
    pub latency: Vec<LatencyRow>,
    /// CPU per stage process.
    pub cpu: Vec<CpuRow>,
    /// Per-stage counters from the last frame.
    pub counters: Vec<StageCounterRow>,
}

/// Accumulates frames of the last topic.
pub struct LatencyRecorder {
    stage: [Histogram<u64>; 3],
    gap: [Histogram<u64>; 3],
    e2e_detect: Histogram<u64>,
    e2e_received: Histogram<u64>,
    seen: u64,
    dropped: u64,
    resyncs: u64,
    first_seq: Option<u64>,
    last_seq: Option<u64>,
    first_recv_ns: u64,
    last_recv_ns: u64,
    /// Per stage: (pid, cpu_ns, wall_ns) at the first frame of the current pid.
    cpu_first: [(u32, u64, u64); MAX_STAGES],
    last: Option<FrameHeader>,
}

impl Default for LatencyRecorder {
    fn default() -> Self {
        Self::new()
    }
}

impl std::fmt::Debug for LatencyRecorder {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("LatencyRecorder")
            .field("seen", &self.seen)
            .finish_non_exhaustive()
    }
}

const NS_PER_US: u64 = 1000;

impl LatencyRecorder {
    /// An empty recorder.
    pub fn new() -> Self {
        Self {
            stage: [histogram(), histogram(), histogram()],
            gap: [histogram(), histogram(), histogram()],
            e2e_detect: histogram(),
            e2e_received: histogram(),
            seen: 0,
            dropped: 0,
            resyncs: 0,
            first_seq: None,
            last_seq: None,
            first_recv_ns: 0,
            last_recv_ns: 0,
            cpu_first: [(0, 0, 0); MAX_STAGES],
            last: None,
        }
    }

    /// Records one frame received at `received_ns` (CLOCK_MONOTONIC). Stamps that are missing
    /// or out of order are skipped, not recorded as zero.
    pub fn record(&mut self, h: &FrameHeader, received_ns: u64) {
        let rec = |hist: &mut Histogram<u64>, ns: Option<u64>| {
            if let Some(ns) = ns {
                // saturating_record clamps to the histogram's range instead of failing.
                hist.saturating_record((ns / NS_PER_US).max(1));
            }
        };
        for (i, s) in Stage::ALL.iter().enumerate() {
            let st = h.stamp(*s);
            rec(&mut self.stage[i], st.is_valid().then(|| st.duration_ns()));
        }
        rec(&mut self.gap[0], h.gap_ns(Stage::Ingest, Stage::Infer));
        rec(&mut self.gap[1], h.gap_ns(Stage::Infer, Stage::Detect));
        let d = h.stamp(Stage::Detect);
        rec(
            &mut self.gap[2],
            (d.is_valid() && received_ns >= d.end_ns).then(|| received_ns - d.end_ns),
        );
        rec(&mut self.e2e_detect, h.latency_to_ns(Stage::Detect));
        rec(
            &mut self.e2e_received,
            (h.sensor_stamp_ns != 0 && received_ns >= h.sensor_stamp_ns)
                .then(|| received_ns - h.sensor_stamp_ns),
        );
        match self.last_seq {
            Some(l) if h.seq > l => self.dropped += h.seq - l - 1,
            Some(_) => self.resyncs += 1,
            None => {
                self.first_seq = Some(h.seq);
                self.first_recv_ns = received_ns;
            }
        }
        self.last_seq = Some(h.seq);
        self.last_recv_ns = received_ns;
        self.seen += 1;
        for (i, st) in h.stats.iter().enumerate() {
            if st.pid != 0 && self.cpu_first[i].0 != st.pid {
                self.cpu_first[i] = (st.pid, st.cpu_ns, received_ns);
            }
        }
        self.last = Some(*h);
    }

    /// Frames recorded so far.
    pub fn seen(&self) -> u64 {
        self.seen
    }

    /// The report so far.
    pub fn report(&self) -> LatencyReport {
        let row = |name: String, h: &Histogram<u64>| LatencyRow {
            name,
            count: h.len(),
            p50_us: h.value_at_quantile(0.50),
            p90_us: h.value_at_quantile(0.90),
            p99_us: h.value_at_quantile(0.99),
            max_us: h.max(),
        };
        let mut latency = Vec::new();
        for (i, s) in Stage::ALL.iter().enumerate() {
            latency.push(row(format!("stage {}", s.name()), &self.stage[i]));
        }
        latency.push(row("gap ingest->infer".into(), &self.gap[0]));
        latency.push(row("gap infer->detect".into(), &self.gap[1]));
        latency.push(row("gap detect->consumer".into(), &self.gap[2]));
        latency.push(row("end-to-end sensor->detect".into(), &self.e2e_detect));
        latency.push(row(
            "end-to-end sensor->consumer".into(),
            &self.e2e_received,
        ));
        let (mut cpu, mut counters) = (Vec::new(), Vec::new());
        if let Some(last) = &self.last {
            for s in Stage::ALL {
                let st = last.stats[s.index()];
                if st.pid == 0 {
                    continue;
                }
                let (pid0, cpu0, wall0) = self.cpu_first[s.index()];
                let (cpu_ms, pct) = if pid0 == st.pid && self.last_recv_ns > wall0 {
                    let c = st.cpu_ns.saturating_sub(cpu0) as f64;
                    (c / 1e6, 100.0 * c / (self.last_recv_ns - wall0) as f64)
                } else {
                    (0.0, 0.0)
                };
                cpu.push(CpuRow {
                    stage: s.name().into(),
                    pid: st.pid,
                    cpu_ms,
                    cpu_percent: pct,
                });
                counters.push(StageCounterRow {
                    stage: STAGE_NAMES[s.index()].into(),
                    received: st.received,
                    dropped_in: st.dropped_in,
                    rejected: st.rejected,
                    published: st.published,
                    dropped_out: st.dropped_out,
                });
            }
        }
        let span_s = self.last_recv_ns.saturating_sub(self.first_recv_ns) as f64 / 1e9;
        let throughput_hz = if self.seen > 1 && span_s > 0.0 {
            (self.seen - 1) as f64 / span_s
        } else {
            0.0
        };
        LatencyReport {
            frames_seen: self.seen,
            frames_dropped: self.dropped,
            resyncs: self.resyncs,
            first_seq: self.first_seq,
            last_seq: self.last_seq,
            throughput_hz,
            latency,
            cpu,
            counters,
        }
    }
}

impl std::fmt::Display for LatencyReport {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        writeln!(
            f,
            "frames seen {}  dropped {}  resyncs {}  seq {:?}..{:?}  {:.1} Hz",
            self.frames_seen,
            self.frames_dropped,
            self.resyncs,
            self.first_seq,
            self.last_seq,
            self.throughput_hz
        )?;
        writeln!(
            f,
            "{:<30} {:>7} {:>10} {:>10} {:>10} {:>10}",
            "latency (us)", "count", "p50", "p90", "p99", "max"
        )?;
        for r in &self.latency {
            writeln!(
                f,
                "{:<30} {:>7} {:>10} {:>10} {:>10} {:>10}",
                r.name, r.count, r.p50_us, r.p90_us, r.p99_us, r.max_us
            )?;
        }
        writeln!(
            f,
            "{:<10} {:>8} {:>10} {:>8} {:>9} {:>8} {:>9} {:>9} {:>9}",
            "stage",
            "pid",
            "cpu ms",
            "cpu %",
            "received",
            "dropped",
            "rejected",
            "published",
            "drop out"
        )?;
        for (c, k) in self.cpu.iter().zip(&self.counters) {
            writeln!(
                f,
                "{:<10} {:>8} {:>10.1} {:>8.1} {:>9} {:>8} {:>9} {:>9} {:>9}",
                c.stage,
                c.pid,
                c.cpu_ms,
                c.cpu_percent,
                k.received,
                k.dropped_in,
                k.rejected,
                k.published,
                k.dropped_out
            )?;
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use velofcn_msgs::StageStamp;

    fn frame(seq: u64, t0: u64) -> FrameHeader {
        let mut h = FrameHeader::new(seq, t0, 4, 4, 6);
        h.stamps[0] = StageStamp {
            start_ns: t0 + 1_000,
            end_ns: t0 + 3_000,
        };
        h.stamps[1] = StageStamp {
            start_ns: t0 + 4_000,
            end_ns: t0 + 10_000,
        };
        h.stamps[2] = StageStamp {
            start_ns: t0 + 12_000,
            end_ns: t0 + 20_000,
        };
        for (i, st) in h.stats.iter_mut().take(3).enumerate() {
            st.pid = 100 + i as u32;
            st.cpu_ns = seq * 1_000_000 * (i as u64 + 1);
            st.published = seq + 1;
        }
        h
    }

    #[test]
    fn percentiles_gaps_and_accounting_follow_the_stamps() {
        let mut r = LatencyRecorder::new();
        for seq in [0u64, 1, 2, 5, 6] {
            let t0 = 1_000_000_000 + seq * 100_000_000; // 10 Hz
            r.record(&frame(seq, t0), t0 + 25_000);
        }
        let rep = r.report();
        assert_eq!(
            (rep.frames_seen, rep.frames_dropped, rep.resyncs),
            (5, 2, 0)
        );
        let get = |n: &str| rep.latency.iter().find(|x| x.name == n).unwrap().clone();
        assert_eq!(get("stage ingest").p50_us, 2);
        assert_eq!(get("stage infer").p99_us, 6);
        assert_eq!(get("gap ingest->infer").max_us, 1);
        assert_eq!(get("gap infer->detect").p50_us, 2);
        assert_eq!(get("gap detect->consumer").p50_us, 5);
        assert_eq!(get("end-to-end sensor->detect").p90_us, 20);
        assert_eq!(get("end-to-end sensor->consumer").count, 5);
        // Frames 0..6 over 0.6 s: 4 frames after the first in 0.6 s.
        assert!((rep.throughput_hz - 4.0 / 0.6).abs() < 1e-6);
        // infer used 2 ms CPU per seq step: 12 ms over 0.6 s = 2 %.
        let infer = rep.cpu.iter().find(|c| c.stage == "infer").unwrap();
        assert!((infer.cpu_ms - 12.0).abs() < 1e-9);
        assert!((infer.cpu_percent - 2.0).abs() < 1e-9);
        assert_eq!(rep.counters[2].published, 7);
        let text = rep.to_string();
        assert!(text.contains("stage detect") && text.contains("dropped 2"));
        let json = serde_json::to_value(&rep).unwrap();
        assert_eq!(json["frames_dropped"], 2);
    }

    #[test]
    fn missing_stamps_are_not_recorded_and_restart_resyncs() {
        let mut r = LatencyRecorder::new();
        let h = FrameHeader::new(3, 10, 1, 1, 6);
        r.record(&h, 5_000);
        r.record(&FrameHeader::new(0, 10, 1, 1, 6), 6_000);
        let rep = r.report();
        assert_eq!(rep.latency[0].count, 0);
        assert_eq!(rep.resyncs, 1);
        assert_eq!(rep.latency.last().unwrap().count, 2);
        assert!(rep.cpu.is_empty());
    }
}
