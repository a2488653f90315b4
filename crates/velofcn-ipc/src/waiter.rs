//! Waking on new samples with an iceoryx2 WaitSet (no busy polling).

use std::time::Duration;

use iceoryx2::prelude::*;

use crate::{IpcError, WaitSetError, Wakeable};

/// The most subscribers one [`Waiter::wait_into`] call waits on (a stage has one or two inputs).
pub const MAX_SOURCES: usize = 4;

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
    ///
    /// # Panics
    /// With more than [`MAX_SOURCES`] sources (a caller's mistake, never an input's).
    pub fn wait_into(
        &self,
        sources: &[&dyn Wakeable],
        timeout: Duration,
        woke: &mut [bool],
    ) -> Result<(), IpcError> {
        woke.fill(false);
        assert!(
            sources.len() <= MAX_SOURCES,
            "a Waiter waits on at most {MAX_SOURCES} sources"
        );
        // A fixed array, not a Vec: a stage waits once a frame and must not allocate.
        let mut guards: [Option<_>; MAX_SOURCES] = std::array::from_fn(|_| None);
        for (g, s) in guards.iter_mut().zip(sources) {
            *g = Some(
                self.waitset
                    .attach_notification(s.listener())
                    .map_err(|e| IpcError::WaitSet(WaitSetError::Attach(e)))?,
            );
        }
        self.waitset
            .wait_and_process_once_with_timeout(
                |id| {
                    for (w, g) in woke.iter_mut().zip(&guards) {
                        if g.as_ref().is_some_and(|g| id.has_event_from(g)) {
                            *w = true;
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
