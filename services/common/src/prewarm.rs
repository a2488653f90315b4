//! Busy cores just before a paced frame is due (`[infer] prewarm_ms`).
//!
//! At 10 Hz infer sleeps about 85 ms of every 100. On the development machine (a 2-core AMD EPYC virtual
//! machine) a forward that follows such a sleep takes 19.5-21 ms instead of 12.3-13.2 back to back, every layer
//! slower alike: the cores come back from idle at a low clock and need 10-20 ms of work to get it back
//! (`fcn-bench forward --sparse --threads 2 --idle-ms 85`). Keeping both cores busy for 20 ms before the
//! forward (`--spin-ms 20`) brings it to 12.8-13.1 ms. In the pipeline (10 Hz, simulated scans) 40 ms brings
//! infer's p50 from 17.1 to 12 ms and the end-to-end p99 down by 3.5-4.5 ms, for about 40% more of a core; the
//! shipped config sets it (services/README.md, "Idle cores at 10 Hz"), the library default is off.
//!
//! [`Prewarm`] predicts when the next frame is due from the arrivals so far (a running mean of the gaps under
//! one second) and, from `lead` before that time until `lead` after it, keeps the cores busy: the caller spins
//! on its input ([`Prewarm::spinning`]) and a helper thread spins beside it. Each spin yields to any other
//! runnable thread, so ingest's projection on the same cores is not held up. The cost is at most `2 * lead` of CPU
//! per frame and per core; as the spin ends when the frame comes, about `lead`, less what the others run. With `lead` zero nothing spins and no thread is started.

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

/// Gaps of a second or more are pauses of the stream, not its period.
const MAX_PERIOD: Duration = Duration::from_secs(1);

/// What the helper thread reads.
#[derive(Debug)]
struct Shared {
    /// Spin until this many nanoseconds after `epoch` (0: do not spin).
    until_ns: AtomicU64,
    stop: AtomicBool,
}

/// The frame-period predictor and the helper thread; see the module docs.
#[derive(Debug)]
pub struct Prewarm {
    lead: Duration,
    epoch: Instant,
    last: Option<Instant>,
    period: Option<Duration>,
    shared: Arc<Shared>,
    helper: Option<JoinHandle<()>>,
}

impl Prewarm {
    /// A predictor that spins `lead` either side of each due time; `lead` zero: never.
    pub fn new(lead: Duration) -> std::io::Result<Self> {
        let epoch = Instant::now();
        let shared = Arc::new(Shared {
            until_ns: AtomicU64::new(0),
            stop: AtomicBool::new(false),
        });
        let helper = if lead.is_zero() {
            None
        } else {
            let s = Arc::clone(&shared);
            Some(
                std::thread::Builder::new()
                    .name("prewarm".into())
                    .spawn(move || helper(&s, epoch))?,
            )
        };
        Ok(Self {
            lead,
            epoch,
            last: None,
            period: None,
            shared,
            helper,
        })
    }

    /// Records a frame's arrival at `now` and stops the spinning.
    pub fn arrived(&mut self, now: Instant) {
        self.stop();
        if let Some(last) = self.last {
            let gap = now.saturating_duration_since(last);
            if gap < MAX_PERIOD {
                self.period = Some(match self.period {
                    None => gap,
                    Some(p) => (p * 7 + gap) / 8,
                });
            }
        }
        self.last = Some(now);
    }

    /// The window `[due - lead, due + lead)` around the next frame's predicted arrival, once two frames have
    /// given a period; `None` while off or unknown.
    pub fn window(&self) -> Option<(Instant, Instant)> {
        let due = self.last? + self.period?;
        (!self.lead.is_zero()).then(|| (due.checked_sub(self.lead).unwrap_or(due), due + self.lead))
    }

    /// Starts the helper spinning until `end` (call when the window opens); the caller then spins on its own
    /// input, calling [`Prewarm::arrived`] when a frame comes.
    pub fn spinning(&self, end: Instant) {
        let ns = end.saturating_duration_since(self.epoch).as_nanos();
        self.shared.until_ns.store(
            u64::try_from(ns).unwrap_or(u64::MAX).max(1),
            Ordering::Relaxed,
        );
        if let Some(h) = &self.helper {
            h.thread().unpark();
        }
    }

    /// Stops the helper's spinning (a frame came, or the window closed without one).
    pub fn stop(&self) {
        self.shared.until_ns.store(0, Ordering::Relaxed);
    }

    /// The predicted period, once known.
    pub fn period(&self) -> Option<Duration> {
        self.period
    }
}

impl Drop for Prewarm {
    fn drop(&mut self) {
        self.shared.stop.store(true, Ordering::Relaxed);
        if let Some(h) = self.helper.take() {
            h.thread().unpark();
            // A helper that panicked has nothing left to clean up.
            let _ = h.join();
        }
    }
}

/// One busy-wait step: a spin hint, then the core to any runnable thread.
pub fn spin_once() {
    std::hint::spin_loop();
    std::thread::yield_now();
}

/// The helper: spins while told to, else parks (woken by [`Prewarm::spinning`] or the drop).
fn helper(s: &Shared, epoch: Instant) {
    while !s.stop.load(Ordering::Relaxed) {
        let until = s.until_ns.load(Ordering::Relaxed);
        let now = u64::try_from(epoch.elapsed().as_nanos()).unwrap_or(u64::MAX);
        if now < until {
            spin_once();
        } else {
            std::thread::park_timeout(Duration::from_millis(200));
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_window_follows_the_period_and_pauses_do_not_count() {
        let mut p = Prewarm::new(Duration::from_millis(10)).unwrap();
        let t0 = Instant::now();
        assert_eq!(p.window(), None);
        p.arrived(t0);
        assert_eq!(p.window(), None, "one arrival gives no period");
        p.arrived(t0 + Duration::from_millis(100));
        assert_eq!(p.period(), Some(Duration::from_millis(100)));
        let (a, b) = p.window().unwrap();
        assert_eq!(a, t0 + Duration::from_millis(190));
        assert_eq!(b, t0 + Duration::from_millis(210));
        // A 5 s pause is not a period; the next gap of 200 ms moves the mean by an eighth.
        p.arrived(t0 + Duration::from_millis(5100));
        assert_eq!(p.period(), Some(Duration::from_millis(100)));
        p.arrived(t0 + Duration::from_millis(5300));
        assert_eq!(p.period(), Some(Duration::from_micros(112_500)));
    }

    #[test]
    fn the_helper_spins_until_told_and_stops_on_arrival() {
        let mut p = Prewarm::new(Duration::from_millis(5)).unwrap();
        p.spinning(Instant::now() + Duration::from_secs(5));
        assert!(p.shared.until_ns.load(Ordering::Relaxed) > 0);
        p.arrived(Instant::now());
        assert_eq!(p.shared.until_ns.load(Ordering::Relaxed), 0);
        drop(p); // joins the helper: the test ends, so it stopped
    }

    #[test]
    fn off_starts_no_thread_and_has_no_window() {
        let mut p = Prewarm::new(Duration::ZERO).unwrap();
        let t0 = Instant::now();
        p.arrived(t0);
        p.arrived(t0 + Duration::from_millis(100));
        assert!(p.helper.is_none());
        assert_eq!(p.window(), None);
    }
}
