//! Process setup shared by every velofcn process: the Ctrl-C flag, CPU pinning, signals to
//! child processes.

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};

/// Why process setup failed.
#[derive(Debug, thiserror::Error)]
pub enum ProcessError {
    /// The Ctrl-C / SIGTERM handler could not be installed (one is installed already).
    #[error("installing the Ctrl-C handler: {0}")]
    Signal(#[from] ctrlc::Error),
    /// A CPU index beyond what `cpu_set_t` holds.
    #[error("cpu {0} out of range (0..{max})", max = libc::CPU_SETSIZE)]
    CpuRange(usize),
    /// `sched_setaffinity` refused the set (for example a CPU this machine does not have).
    #[error("sched_setaffinity({cpus:?}) failed: {source}")]
    Affinity {
        /// The CPUs asked for.
        cpus: Vec<usize>,
        /// The OS error.
        source: std::io::Error,
    },
}

/// Installs the process's one Ctrl-C / SIGTERM handler (ctrlc is the only owner of these
/// signals: iceoryx2's own handling is disabled in `velofcn_ipc::Bus`). The flag turns true on
/// the first signal.
pub fn stop_flag() -> Result<Arc<AtomicBool>, ProcessError> {
    let stop = Arc::new(AtomicBool::new(false));
    let s = stop.clone();
    ctrlc::set_handler(move || s.store(true, Ordering::SeqCst))?;
    Ok(stop)
}

/// Pins the calling process to `cpus` (Linux `sched_setaffinity`); empty does nothing.
pub fn pin_to_cpus(cpus: &[usize]) -> Result<(), ProcessError> {
    if cpus.is_empty() {
        return Ok(());
    }
    // SAFETY: an all-zero cpu_set_t is the empty set.
    let mut set: libc::cpu_set_t = unsafe { std::mem::zeroed() };
    for &c in cpus {
        if c >= libc::CPU_SETSIZE as usize {
            return Err(ProcessError::CpuRange(c));
        }
        // SAFETY: `c` is below CPU_SETSIZE, so the bit lies inside `set`.
        unsafe { libc::CPU_SET(c, &mut set) };
    }
    // SAFETY: `set` is a valid cpu_set_t of the size given; pid 0 is the calling process.
    let rc = unsafe { libc::sched_setaffinity(0, size_of_val(&set), &set) };
    if rc != 0 {
        return Err(ProcessError::Affinity {
            cpus: cpus.to_vec(),
            source: std::io::Error::last_os_error(),
        });
    }
    Ok(())
}

/// Sends signal `sig` (for example `libc::SIGINT`) to process `pid`; `false` if it could not
/// be delivered (the process is gone).
pub fn signal(pid: u32, sig: i32) -> bool {
    let Ok(pid) = i32::try_from(pid) else {
        return false;
    };
    // SAFETY: kill(2) takes plain integers; a pid that is gone gives ESRCH, nothing else.
    unsafe { libc::kill(pid, sig) == 0 }
}

/// SIGINT, for [`signal`].
pub const SIGINT: i32 = libc::SIGINT;
/// SIGKILL, for [`signal`].
pub const SIGKILL: i32 = libc::SIGKILL;

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn pinning_checks_its_cpus() {
        assert!(pin_to_cpus(&[]).is_ok());
        assert!(matches!(
            pin_to_cpus(&[1 << 20]),
            Err(ProcessError::CpuRange(_))
        ));
        // CPU 0 exists everywhere; pinning to all CPUs again undoes it.
        let all: Vec<usize> =
            (0..std::thread::available_parallelism().map_or(1, |n| n.get())).collect();
        assert!(pin_to_cpus(&[0]).is_ok());
        assert!(pin_to_cpus(&all).is_ok());
    }

    #[test]
    fn signals_reach_a_child_and_not_a_dead_pid() {
        let mut child = std::process::Command::new("sleep")
            .arg("30")
            .spawn()
            .unwrap();
        assert!(signal(child.id(), SIGKILL));
        child.wait().unwrap();
        assert!(!signal(u32::MAX, SIGINT));
    }
}
