//! Waking on new samples with an iceoryx2 WaitSet (no busy polling).

use std::time::Duration;

use iceoryx2::prelude::*;

use crate::{IpcError, WaitSetError, Wakeable};

/// A WaitSet with signal handling disabled (the process's `ctrlc` handler owns Ctrl-C; a
/// bounded timeout lets the caller look at its stop flag).
pub struct Waiter {
    waitset: WaitSet<ipc::Service>,
}

impl std::fmt::Debug for Waiter {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Waiter").finish_non_exhaustive()
    }
}

impl Waiter {
    /// Creates the WaitSet.
    pub fn new() -> Result<Self, IpcError> {
        let waitset = WaitSetBuilder::new()
            .signal_handling_mode(SignalHandlingMode::Disabled)
            .create::<ipc::Service>()
            .map_err(|e| IpcError::WaitSet(WaitSetError::Create(e)))?;
        Ok(Self { waitset })
    }

    /// Sleeps until one of `sources` is notified or `timeout` passes. Returns, per source,
    /// whether it was notified; the notifications are consumed, the samples are not (the caller
    /// drains each subscriber with `receive`).
    pub fn wait(
        &self,
        sources: &[&dyn Wakeable],
        timeout: Duration,
    ) -> Result<Vec<bool>, IpcError> {
        let mut woke = vec![false; sources.len()];
        self.wait_into(sources, timeout, &mut woke)?;
        Ok(woke)
    }

    /// Like [`Waiter::wait`], writing into `woke` (`woke.len() == sources.len()`), so a loop
    /// allocates nothing.
    pub fn wait_into(
        &self,
        sources: &[&dyn Wakeable],
        timeout: Duration,
        woke: &mut [bool],
    ) -> Result<(), IpcError> {
        woke.fill(false);
        let mut guards = Vec::with_capacity(sources.len());
        for s in sources {
            guards.push(
                self.waitset
                    .attach_notification(s.listener())
                    .map_err(|e| IpcError::WaitSet(WaitSetError::Attach(e)))?,
            );
        }
        self.waitset
            .wait_and_process_once_with_timeout(
                |id| {
                    for (i, g) in guards.iter().enumerate() {
                        if id.has_event_from(g) {
                            woke[i] = true;
                        }
                    }
                    CallbackProgression::Continue
                },
                timeout,
            )
            .map_err(|e| IpcError::WaitSet(WaitSetError::Run(e)))?;
        drop(guards);
        for (s, w) in sources.iter().zip(woke.iter()) {
            if *w {
                s.listener()
                    .try_wait(|_| {})
                    .map_err(|e| IpcError::WaitSet(WaitSetError::Drain(e)))?;
            }
        }
        Ok(())
    }
}
