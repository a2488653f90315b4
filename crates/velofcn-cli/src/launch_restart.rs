//! The launcher's restart policy: the pause before a restart (doubling after each failed start,
//! capped), the tail of a stage's stderr (so that the launcher can say why a stage died), and the
//! error, with its exit status, of a launcher that gives up.

use std::collections::VecDeque;
use std::io::{BufRead, BufReader, Write};
use std::process::ChildStderr;
use std::sync::{Arc, Mutex};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use velofcn_config::LaunchConfig;

/// Exit status of `velofcn launch` when a stage failed `[launch] max_failed_starts` starts in a row.
pub const EXIT_CRASH_LOOP: u8 = 3;
/// Exit status of `velofcn launch` when a stage died under `restart = "never"` or past `max_restarts`.
pub const EXIT_GAVE_UP: u8 = 4;

/// The launcher gave up on a stage; `code` is the process's exit status.
#[derive(Debug)]
pub struct GaveUp {
    /// [`EXIT_CRASH_LOOP`] or [`EXIT_GAVE_UP`].
    pub code: u8,
    /// What happened, with the stage's own last error.
    pub message: String,
}

impl std::fmt::Display for GaveUp {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.message)
    }
}

impl std::error::Error for GaveUp {}

/// The pause before the next start of a process that has failed `failed_starts` starts in a row
/// (0: it ran fine and then died): `restart_delay_ms`, doubled for each failed start after the
/// first, at most `restart_delay_max_ms`.
pub fn restart_delay(policy: &LaunchConfig, failed_starts: u32) -> Duration {
    let doublings = failed_starts.saturating_sub(1).min(32);
    let ms = policy
        .restart_delay_ms
        .saturating_mul(1u64 << doublings)
        .min(policy.restart_delay_max_ms.max(policy.restart_delay_ms));
    Duration::from_millis(ms)
}

/// Lines of a stage's stderr kept for the message when it dies.
const TAIL_LINES: usize = 40;

/// A child's stderr, forwarded line by line to the launcher's stderr by a thread that keeps its
/// last lines.
pub struct StderrTail {
    lines: Arc<Mutex<VecDeque<String>>>,
    reader: Option<JoinHandle<()>>,
}

impl StderrTail {
    /// Starts forwarding `stderr`.
    pub fn capture(stderr: ChildStderr) -> Self {
        let lines = Arc::new(Mutex::new(VecDeque::with_capacity(TAIL_LINES)));
        let kept = Arc::clone(&lines);
        let reader = std::thread::Builder::new()
            .name("stage-stderr".into())
            .spawn(move || {
                let mut r = BufReader::new(stderr);
                let mut buf = Vec::new();
                let mut backtrace = false;
                // A blocking read per line: the thread sleeps while the stage is quiet.
                while r.read_until(b'\n', &mut buf).is_ok_and(|n| n > 0) {
                    let _ = std::io::stderr().lock().write_all(&buf);
                    let line = strip_ansi(String::from_utf8_lossy(&buf).trim_end());
                    // A backtrace (RUST_BACKTRACE) is forwarded, not kept: the tail keeps the
                    // error before it.
                    backtrace |= line.trim().eq_ignore_ascii_case("stack backtrace:");
                    if backtrace {
                        buf.clear();
                        continue;
                    }
                    let mut q = kept.lock().unwrap_or_else(|e| e.into_inner());
                    if q.len() == TAIL_LINES {
                        q.pop_front();
                    }
                    q.push_back(line);
                    buf.clear();
                }
            })
            .ok();
        Self { lines, reader }
    }

    /// Waits (at most `timeout`) until the dead child's last lines are read.
    pub fn finish(&mut self, timeout: Duration) {
        let end = Instant::now() + timeout;
        while self.reader.as_ref().is_some_and(|r| !r.is_finished()) && Instant::now() < end {
            std::thread::sleep(Duration::from_millis(5));
        }
        if self.reader.as_ref().is_some_and(|r| r.is_finished())
            && let Some(r) = self.reader.take()
        {
            let _ = r.join();
        }
    }

    /// The stage's last error: from its last line that starts with `Error:` (a `main` that
    /// returned an error) or holds `panicked at` to the end (at most 12 lines), else its last
    /// `ERROR` log line, else its last line; the lines joined by " | ". `None` if it wrote nothing.
    pub fn last_error(&self) -> Option<String> {
        let q = self.lines.lock().unwrap_or_else(|e| e.into_inner());
        let lines: Vec<&str> = q
            .iter()
            .map(|l| l.trim())
            .filter(|l| !l.is_empty())
            .collect();
        last_error(&lines)
    }
}

fn last_error(lines: &[&str]) -> Option<String> {
    if let Some(i) = lines
        .iter()
        .rposition(|l| l.starts_with("Error:") || l.contains("panicked at"))
    {
        return Some(lines[i..lines.len().min(i + 12)].join(" | "));
    }
    if let Some(l) = lines.iter().rfind(|l| l.contains("ERROR")) {
        return Some(l.to_string());
    }
    lines.last().map(|l| l.to_string())
}

/// `s` without ANSI escape sequences (the stages' logs are coloured).
fn strip_ansi(s: &str) -> String {
    let mut out = String::with_capacity(s.len());
    let mut chars = s.chars();
    while let Some(c) = chars.next() {
        if c != '\u{1b}' {
            out.push(c);
            continue;
        }
        // CSI: ESC [ parameters, then a final byte in @..~
        if chars.next() == Some('[') {
            for c in chars.by_ref() {
                if ('@'..='~').contains(&c) {
                    break;
                }
            }
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_pause_doubles_after_each_failed_start_up_to_the_cap() {
        let p = LaunchConfig {
            restart_delay_ms: 200,
            restart_delay_max_ms: 5000,
            ..LaunchConfig::default()
        };
        let ms: Vec<u128> = (0..8).map(|n| restart_delay(&p, n).as_millis()).collect();
        assert_eq!(ms, [200, 200, 400, 800, 1600, 3200, 5000, 5000]);
        assert_eq!(restart_delay(&p, u32::MAX).as_millis(), 5000);
    }

    #[test]
    fn the_last_error_is_the_stage_s_error_report() {
        let lines = [
            "2026-01-01T00:00:00Z  INFO starting",
            "Error: opening the source",
            "Caused by:",
            "/data/kitti: No such file or directory",
        ];
        assert_eq!(
            last_error(&lines).unwrap(),
            "Error: opening the source | Caused by: | /data/kitti: No such file or directory"
        );
        assert_eq!(
            last_error(&["a", "x ERROR boom", "b"]).unwrap(),
            "x ERROR boom"
        );
        assert_eq!(last_error(&["a", "b"]).unwrap(), "b");
        assert_eq!(
            last_error(&["a", "thread 'main' panicked at src/x.rs:1:1:", "boom"]).unwrap(),
            "thread 'main' panicked at src/x.rs:1:1: | boom"
        );
        assert_eq!(last_error(&[]), None);
        assert_eq!(
            strip_ansi("\u{1b}[2m2026\u{1b}[0m \u{1b}[31mERROR\u{1b}[0m x"),
            "2026 ERROR x"
        );
    }
}
