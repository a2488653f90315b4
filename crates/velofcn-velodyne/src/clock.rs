//! Sensor time to host time: the packets' own timestamps mapped onto the host's monotonic clock.
//!
//! Every data packet carries the time of its first firing as microseconds past the hour of the sensor's clock
//! (bytes 1200..1204); position packets carry the same clock and the PPS status (byte 202). The sensor clock runs
//! free (or locked to GPS with PPS) and knows nothing of the host's clock, so [`SensorClock`] maps it:
//!
//! 1. **Hour unwrap.** The time past the hour is put on a continuous line: each timestamp is taken in the hour
//!    that puts it nearest (within half an hour) the previous packet's. A timestamp smaller than the previous by
//!    more than half an hour is the hour wrapping (3599.99 s -> 0.01 s is +20 ms, not -3599.98 s): one hour is
//!    added ([`ClockStats::hour_wraps`]). A packet from just before the wrap arriving just after it lands in the
//!    previous hour. The line is kept across a jump, so the unwrap never depends on the host.
//! 2. **Offset.** `offset = host_ns - sensor_ns` of a packet is its transport delay (the packet is received
//!    after it was fired) plus the unknown, fixed difference of the two clocks. Its minimum over recent packets
//!    approximates the delay floor, so `sensor_ns + offset` is when the packet was fired, on the host's clock,
//!    up to that floor (tens of microseconds on a direct link). The minimum is kept over two windows of
//!    [`ClockConfig::window_ns`] of host time (the current one and the one before), so it follows a slow drift
//!    of the sensor's crystal against the host's (50 ppm is 50 us a second) and forgets an old, lucky minimum.
//! 3. **Jumps.** A packet whose offset is below the estimate by more than [`ClockConfig::jump_ns`] (the sensor
//!    clock stepped forward: no packet arrives before it is fired) re-anchors the mapping at once. One above it
//!    by more than that is late, or the sensor clock stepped back (a reset, a GPS/PPS re-sync): the estimate is
//!    kept while such packets last less than [`ClockConfig::confirm_ns`] of host time (a host stall and its
//!    backlog), and the mapping re-anchors at their minimum offset once they last longer (offsets that agree
//!    within the threshold: a draining backlog's do not). Until then such a packet is stamped when it was
//!    received, so stamps never go back and are never an hour off. Each re-anchor is
//!    counted in [`ClockStats::jumps`]. For one window after a position packet's PPS status changes (the clock is
//!    about to be stepped to GPS time, or has left it), the threshold is [`ClockConfig::resync_ns`] instead.
//!
//! The host clock is whatever the caller passes, in nanoseconds: [`crate::ScanBuilder`] uses nanoseconds of
//! [`std::time::Instant`] (CLOCK_MONOTONIC on Linux) since its origin; a pcap replay passes the instant each
//! record is due on the replay clock, so a capture's stamps are mapped as a live sensor's would be.

/// Nanoseconds in an hour.
pub const HOUR_NS: u64 = 3_600_000_000_000;

/// Tuning of [`SensorClock`].
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct ClockConfig {
    /// Length of each of the two windows the minimum offset is kept over (host ns).
    pub window_ns: u64,
    /// A packet's offset this far from the estimate (ns) is a jump (ahead), or a late packet (behind).
    pub jump_ns: u64,
    /// Packets late by more than `jump_ns` for this long (host ns) are a step back of the sensor clock.
    pub confirm_ns: u64,
    /// The jump threshold for one window after a PPS status change (ns).
    pub resync_ns: u64,
}

impl Default for ClockConfig {
    fn default() -> Self {
        ClockConfig {
            window_ns: 1_000_000_000,
            jump_ns: 500_000_000,
            confirm_ns: 200_000_000,
            resync_ns: 5_000_000,
        }
    }
}

/// What the clock mapping saw.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, serde::Serialize)]
pub struct ClockStats {
    /// Data packets mapped.
    pub packets: u64,
    /// Hour wraps of the sensor's time past the hour.
    pub hour_wraps: u64,
    /// Re-anchors: jumps of the sensor clock against the host's (a reset, a step), the first anchor excluded.
    pub jumps: u64,
    /// Packets later than the jump threshold that did not turn out to be a jump.
    pub late: u64,
    /// Timestamps that are no time past the hour (>= 3600 s), not mapped.
    pub invalid: u64,
    /// The last position packet's PPS status (0 none, 1 synchronizing, 2 locked, 3 error), if any came.
    pub pps_status: Option<u8>,
    /// PPS status changes seen in position packets.
    pub pps_changes: u64,
    /// The current offset estimate, host ns minus unwrapped sensor ns.
    pub offset_ns: Option<i64>,
}

/// Maps sensor timestamps (microseconds past the hour) onto a host clock; see the [module docs](self).
#[derive(Clone, Debug, Default)]
pub struct SensorClock {
    config: ClockConfig,
    /// Hour index of the last packet on the unwrapped line (starts at 1, so that a late packet of the hour
    /// before the first has somewhere to go).
    hour: u64,
    /// The highest hour index so far (wraps are counted against it, so a late packet does not count twice).
    top_hour: u64,
    /// The last packet's unwrapped sensor time (ns).
    last: Option<u64>,
    offset: Option<i64>,
    /// The current window: its start (host ns) and minimum offset.
    current: Option<(u64, i64)>,
    /// The previous window's minimum offset.
    previous: Option<i64>,
    /// Late packets in a row: since when (host ns), and their minimum offset.
    suspect: Option<(u64, i64)>,
    /// Until when (host ns) the resync threshold applies.
    resync_until: Option<u64>,
    stats: ClockStats,
}

impl SensorClock {
    /// A clock with the default tuning.
    pub fn new() -> Self {
        Self::with_config(ClockConfig::default())
    }

    /// A clock with `config`.
    pub fn with_config(config: ClockConfig) -> Self {
        SensorClock {
            config,
            ..Default::default()
        }
    }

    /// Counters and the current offset.
    pub fn stats(&self) -> ClockStats {
        ClockStats {
            offset_ns: self.offset,
            ..self.stats
        }
    }

    /// The last data packet's timestamp on the unwrapped line (ns; the first packet's hour is hour 1).
    pub fn last_sensor_ns(&self) -> Option<u64> {
        self.last
    }

    /// Puts a time past the hour on the unwrapped line, next to the previous packet's.
    fn unwrap(&mut self, toh_us: u32) -> u64 {
        let t = u64::from(toh_us) * 1000;
        let Some(last) = self.last else {
            self.hour = 1;
            self.top_hour = 1;
            return HOUR_NS + t;
        };
        let mut s = self.hour * HOUR_NS + t;
        if s + HOUR_NS / 2 < last {
            s += HOUR_NS;
        } else if s > last + HOUR_NS / 2 && self.hour > 0 {
            s -= HOUR_NS;
        }
        let hour = s / HOUR_NS;
        if hour > self.top_hour {
            self.stats.hour_wraps += hour - self.top_hour;
            self.top_hour = hour;
        }
        self.hour = hour;
        s
    }

    fn anchor(&mut self, host_ns: u64, offset: i64) {
        self.offset = Some(offset);
        self.current = Some((host_ns, offset));
        self.previous = None;
        self.suspect = None;
    }

    fn jump(&mut self, host_ns: u64, offset: i64) {
        self.stats.jumps += 1;
        self.resync_until = None;
        self.anchor(host_ns, offset);
    }

    /// Notes a position packet's PPS status (byte 202); a change arms the resync threshold for one window.
    pub fn observe_pps(&mut self, pps_status: u8, host_ns: u64) {
        if self.stats.pps_status.is_some_and(|s| s != pps_status) {
            self.stats.pps_changes += 1;
            self.resync_until = Some(host_ns.saturating_add(self.config.window_ns));
        }
        self.stats.pps_status = Some(pps_status);
    }

    /// Maps a data packet's timestamp `toh_us`, received at `host_ns`, to when it was fired on the host clock
    /// (ns). `None` for a timestamp that is no time past the hour.
    pub fn observe(&mut self, toh_us: u32, host_ns: u64) -> Option<u64> {
        if toh_us >= 3_600_000_000 {
            self.stats.invalid += 1;
            return None;
        }
        self.stats.packets += 1;
        let s = self.unwrap(toh_us);
        self.last = Some(s);
        let d = host_ns as i64 - s as i64;
        let Some(offset) = self.offset else {
            self.anchor(host_ns, d);
            return Some(host_ns);
        };
        let threshold = match self.resync_until {
            Some(until) if host_ns <= until => self.config.resync_ns,
            Some(_) => {
                self.resync_until = None;
                self.config.jump_ns
            }
            None => self.config.jump_ns,
        } as i64;
        let dev = d - offset;
        if dev < -threshold {
            // The sensor clock stepped forward.
            self.jump(host_ns, d);
        } else if dev > threshold {
            // Late, or the sensor clock stepped back: a jump once it lasts.
            // A run of late packets is one step only while their offsets agree (a backlog drains towards the
            // estimate, a step stays put); another offset starts a new run.
            let (since, min) = match self.suspect {
                Some((since, min)) if (d - min).abs() <= threshold => (since, min.min(d)),
                _ => (host_ns, d),
            };
            if host_ns.saturating_sub(since) >= self.config.confirm_ns {
                self.jump(host_ns, min);
            } else {
                // Until it is known which, the packet is stamped when it was received: never earlier than a
                // stamp before it, and not an hour off if the sensor clock did step back.
                self.stats.late += 1;
                self.suspect = Some((since, min));
                return Some(host_ns);
            }
        } else {
            self.suspect = None;
            match &mut self.current {
                Some((start, min)) if host_ns.saturating_sub(*start) < self.config.window_ns => {
                    *min = (*min).min(d)
                }
                current => {
                    self.previous = current.map(|(_, m)| m);
                    *current = Some((host_ns, d));
                }
            }
            let cur = self.current.map_or(d, |(_, m)| m);
            self.offset = Some(self.previous.map_or(cur, |p| p.min(cur)));
        }
        self.to_host(s)
    }

    /// An unwrapped sensor time (ns) on the host clock, with the current offset.
    pub fn to_host(&self, sensor_ns: u64) -> Option<u64> {
        let offset = self.offset?;
        Some((sensor_ns as i64).saturating_add(offset).max(0) as u64)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const MS: u64 = 1_000_000;

    #[test]
    fn the_hour_wrap_is_unwrapped() {
        let mut c = SensorClock::new();
        let host0 = 5_000 * MS;
        // 3599.98 s, 3599.99 s, then 0.00 s, 0.01 s past the hour, received 1 ms after each
        let toh = [3_599_980_000u32, 3_599_990_000, 0, 10_000];
        let got: Vec<u64> = toh
            .iter()
            .enumerate()
            .map(|(i, &t)| c.observe(t, host0 + i as u64 * 10 * MS + MS).unwrap())
            .collect();
        for w in got.windows(2) {
            assert_eq!(w[1] - w[0], 10 * MS, "{got:?}");
        }
        assert_eq!(c.stats().hour_wraps, 1);
        assert_eq!(c.stats().jumps, 0);
        assert_eq!(c.last_sensor_ns(), Some(2 * HOUR_NS + 10 * MS));
        // a late packet from before the wrap lands in the previous hour
        let late = c.observe(3_599_995_000, host0 + 31 * MS).unwrap();
        assert_eq!(late, got[1] + 5 * MS);
        let next = c.observe(20_000, host0 + 41 * MS).unwrap();
        assert_eq!(next, got[3] + 10 * MS);
        assert_eq!(
            c.stats().hour_wraps,
            1,
            "the late packet does not count a second wrap"
        );
    }

    #[test]
    fn the_offset_is_the_minimum_delay() {
        let mut c = SensorClock::new();
        // delays 3, 1, 2 ms: the mapped time is the sensor time plus the 1 ms floor
        let mut last = 0;
        for (i, delay) in [3u64, 1, 2, 5, 2].iter().enumerate() {
            let fired = 1_000 * MS + i as u64 * 10 * MS;
            last = c
                .observe((fired / 1000) as u32, fired + delay * MS + 77)
                .unwrap();
        }
        let fired = 1_000 * MS + 4 * 10 * MS;
        // the offset holds the clocks' difference (77 ns here) plus the floor; the first packet anchors at 3 ms
        assert_eq!(last, fired + MS + 77);
        assert_eq!(
            c.stats().offset_ns,
            Some((fired + MS + 77) as i64 - (HOUR_NS + fired) as i64)
        );
    }

    #[test]
    fn jumps_are_detected_and_counted_but_late_packets_are_not() {
        let mut c = SensorClock::new();
        let mut host = 10_000 * MS;
        let mut toh = 100_000_000u32; // 100 s
        let feed = |c: &mut SensorClock, host: &mut u64, toh: &mut u32, n: usize, delay: u64| {
            let mut out = Vec::new();
            for _ in 0..n {
                out.push(c.observe(*toh, *host + delay).unwrap());
                *host += MS;
                *toh += 1000;
            }
            out
        };
        let a = feed(&mut c, &mut host, &mut toh, 50, 0);
        // a 100 ms stall: the packets come 100 ms late, then the backlog drains
        let b = feed(&mut c, &mut host, &mut toh, 5, 100 * MS);
        assert_eq!(b[0], a[49] + MS, "a late packet keeps its firing time");
        assert_eq!(c.stats().jumps, 0);
        // a stall longer than the jump threshold but shorter than the confirmation: late, no jump, stamped when
        // received
        let l = feed(&mut c, &mut host, &mut toh, 100, 600 * MS);
        assert_eq!(c.stats().jumps, 0);
        assert_eq!(c.stats().late, 100);
        assert_eq!(l[0], host - 100 * MS + 600 * MS);
        // the sensor resets: its clock goes back to 0 s past the hour
        toh = 0;
        let r = feed(&mut c, &mut host, &mut toh, 400, 0);
        assert_eq!(c.stats().jumps, 1);
        let host_now = host - MS;
        assert_eq!(*r.last().unwrap(), host_now, "re-anchored on the new clock");
        // the sensor steps forward by 10 s: at once
        toh += 10_000_000;
        let f = feed(&mut c, &mut host, &mut toh, 3, 0);
        assert_eq!(c.stats().jumps, 2);
        assert_eq!(f[0], host - 3 * MS);
        assert_eq!(c.stats().invalid, 0);
        assert_eq!(c.observe(3_600_000_000, host), None);
        assert_eq!(c.stats().invalid, 1);
    }

    #[test]
    fn a_pps_change_lowers_the_threshold_for_a_window() {
        let mut c = SensorClock::new();
        c.observe_pps(0, 0);
        for i in 0..10u64 {
            c.observe((1_000_000 + i * 1000) as u32, i * MS).unwrap();
        }
        c.observe_pps(2, 10 * MS);
        assert_eq!(c.stats().pps_changes, 1);
        // GPS lock steps the sensor clock 20 ms forward: a jump with the lowered threshold
        let t = c
            .observe((1_000_000 + 10_000 + 20_000) as u32, 10 * MS)
            .unwrap();
        assert_eq!(c.stats().jumps, 1);
        assert_eq!(t, 10 * MS);
    }
}
