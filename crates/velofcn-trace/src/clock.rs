//! CLOCK_MONOTONIC stamps and process CPU time.

use std::time::Duration;

/// Nanoseconds of CLOCK_MONOTONIC, the clock every stage stamps with.
///
/// `std::time::Instant` reads CLOCK_MONOTONIC on Linux but hides the value; stamps must be
/// comparable across processes, so the raw value is read with `clock_gettime`.
pub fn monotonic_ns() -> u64 {
    clock_ns(CLOCK_MONOTONIC)
}

/// CPU time (user + system) this process used so far, nanoseconds.
pub fn process_cpu_ns() -> u64 {
    clock_ns(CLOCK_PROCESS_CPUTIME_ID)
}

/// A duration in nanoseconds from stamps (saturating).
pub fn since_ns(start_ns: u64) -> Duration {
    Duration::from_nanos(monotonic_ns().saturating_sub(start_ns))
}

const CLOCK_MONOTONIC: libc::clockid_t = libc::CLOCK_MONOTONIC;
const CLOCK_PROCESS_CPUTIME_ID: libc::clockid_t = libc::CLOCK_PROCESS_CPUTIME_ID;

fn clock_ns(id: libc::clockid_t) -> u64 {
    let mut ts = libc::timespec {
        tv_sec: 0,
        tv_nsec: 0,
    };
    // SAFETY: `ts` is a valid, writable timespec; both clock ids exist on every Linux kernel.
    let rc = unsafe { libc::clock_gettime(id, &mut ts) };
    if rc != 0 {
        return 0;
    }
    (ts.tv_sec as u64)
        .saturating_mul(1_000_000_000)
        .saturating_add(ts.tv_nsec as u64)
}

/// CPU time of another process from `/proc/<pid>/stat` (utime + stime), nanoseconds, assuming
/// the usual 100 clock ticks per second. `None` when the process is gone.
pub fn cpu_ns_of_pid(pid: u32) -> Option<u64> {
    let stat = std::fs::read_to_string(format!("/proc/{pid}/stat")).ok()?;
    // The command name (field 2) is in parentheses and may contain spaces.
    let rest = &stat[stat.rfind(')')? + 2..];
    let f: Vec<&str> = rest.split(' ').collect();
    // After the name: state(3) ... utime is field 14, stime 15 → indices 11, 12 here.
    let utime: u64 = f.get(11)?.parse().ok()?;
    let stime: u64 = f.get(12)?.parse().ok()?;
    Some((utime + stime) * 10_000_000)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn monotonic_matches_instant_rate_and_is_ordered() {
        let a = monotonic_ns();
        let t = std::time::Instant::now();
        std::thread::sleep(Duration::from_millis(20));
        let b = monotonic_ns();
        let el = t.elapsed().as_nanos() as i64;
        assert!(b > a);
        assert!(((b - a) as i64 - el).abs() < 5_000_000, "{} vs {el}", b - a);
    }

    #[test]
    fn cpu_time_grows_with_work() {
        let a = process_cpu_ns();
        let mut x = 0u64;
        let t = std::time::Instant::now();
        while t.elapsed() < Duration::from_millis(30) {
            x = std::hint::black_box(x.wrapping_mul(6364136223846793005).wrapping_add(1));
        }
        let b = process_cpu_ns();
        assert!(b - a >= 10_000_000, "{}", b - a);
        let own = cpu_ns_of_pid(std::process::id()).unwrap();
        assert!(own <= b + 20_000_000);
        assert!(cpu_ns_of_pid(u32::MAX).is_none());
    }
}
