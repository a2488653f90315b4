//! The stage life cycle and the one loop that runs every stage over shared memory.

use std::time::{Duration, Instant};

use anyhow::Result;
use velofcn_ipc::{Bus, IpcError};
use velofcn_msgs::{FrameHeader, Stage, StageStamp, StageStats};
use velofcn_trace::{monotonic_ns, process_cpu_ns};

use crate::runtime::StageEnv;

/// What `process` made of a frame.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Verdict {
    /// The outputs are written: publish them.
    Publish,
    /// The input is malformed for this stage (the reason is logged); the frame is dropped and
    /// counted in [`StageStats::rejected`].
    Reject(&'static str),
}

/// One stage's work, free of iceoryx2: made from the config, then one call of `process` per
/// frame on borrowed views of the input and the output (both in shared memory in the service),
/// then `stop`.
pub trait Task: Sized {
    /// The header slot this stage stamps.
    const STAGE: Stage;
    /// What `process` reads, borrowed.
    type In<'a>;
    /// What `process` writes, borrowed.
    type Out<'a>;
    /// Builds the task from the pipeline config, with `threads` worker threads.
    fn new(config: &velofcn_config::PipelineConfig, threads: usize) -> Result<Self>;
    /// Turns one input into one output, in place. An error stops the process; a malformed input
    /// is a [`Verdict::Reject`] instead.
    fn process(&mut self, input: Self::In<'_>, output: Self::Out<'_>) -> Result<Verdict>;
    /// Called once when the loop ends, with the stage's final counts logged by the loop.
    fn stop(&mut self) {}
}

/// A stage's counters of its input, for its [`StageStats`].
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct InCounts {
    /// Frames received.
    pub received: u64,
    /// Frames lost before this stage read them (sequence gaps, skipped queued frames, unjoined).
    pub dropped: u64,
    /// Samples rejected as malformed.
    pub rejected: u64,
}

/// A stage's counters of its outputs, for its [`StageStats`].
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct OutCounts {
    /// Frames published.
    pub published: u64,
    /// Frames not delivered (no sample to loan, a failed send, or no subscriber).
    pub dropped: u64,
}

/// One input frame as the loop sees it.
#[derive(Debug)]
pub struct InFrame<F> {
    /// The samples (or the scan), read in place.
    pub frame: F,
    /// The header the outputs start from: the input's, or a new one at the source.
    pub header: FrameHeader,
    /// When this stage's work on the frame began (CLOCK_MONOTONIC ns).
    pub start_ns: u64,
    /// The input counters after this frame.
    pub counts: InCounts,
}

/// What an [`Input::next`] gave.
// The frame (with its 320-byte header) moves once per frame, on the stack: boxing it to even the
// variants would allocate in the hot loop.
#[allow(clippy::large_enum_variant)]
#[derive(Debug)]
pub enum Next<F> {
    /// A frame to process.
    Frame(InFrame<F>),
    /// Nothing within the wait: loop again (and look at the stop flag).
    Idle,
    /// The input ended (a finite source): stop.
    End,
}

/// Where a stage's frames come from: a subscriber (or two, joined), or a scan source.
pub trait Input {
    /// A received frame; it holds its samples until dropped.
    type Frame<'a>
    where
        Self: 'a;
    /// Waits up to `timeout` for the next frame.
    fn next(&mut self, env: &StageEnv, timeout: Duration) -> Result<Next<Self::Frame<'_>>>;
    /// The counters so far.
    fn counts(&self) -> InCounts;
}

/// Where a stage's results go: one publisher or several, each written in a loaned sample.
pub trait Output {
    /// The loaned samples of one frame.
    type Loan;
    /// Loans the samples of one frame (a failure is counted by the publisher).
    fn loan(&mut self) -> Result<Self::Loan, IpcError>;
    /// Writes `header` into every sample and sends them.
    fn send(&mut self, loan: Self::Loan, header: &FrameHeader) -> Result<(), IpcError>;
    /// The counters so far.
    fn counts(&self) -> OutCounts;
}

/// A stage process's whole life: sets up the process ([`crate::runtime::setup`] with `name`,
/// `about` and its `[process.<name>]` table), builds the task, opens the bus and the ports
/// (`open`), then [`run`]s them. `process` hands the task its views of one frame.
pub fn serve<T, I, O>(
    name: &'static str,
    about: &'static str,
    pick: fn(&velofcn_config::PipelineConfig) -> &velofcn_config::ProcessConfig,
    open: impl FnOnce(&Bus, &velofcn_config::PipelineConfig) -> Result<(I, O)>,
    process: impl FnMut(&mut T, &I::Frame<'_>, &mut O::Loan) -> Result<Verdict>,
) -> Result<()>
where
    T: Task,
    I: Input,
    O: Output,
{
    let env = crate::runtime::setup(name, about, pick)?;
    let c = &env.config;
    let task = T::new(c, env.threads)?;
    let bus = Bus::new(&name.replace('-', "_"), &c.ipc.prefix)?;
    let (input, output) = open(&bus, c)?;
    run(&env, &bus, task, input, output, process)
}

/// How long one wait for input lasts before the loop looks at its stop flag again.
const WAIT: Duration = Duration::from_millis(100);

/// Runs `task` until Ctrl-C or the end of its input: waits, loans, processes, stamps and
/// publishes each frame; a frame that cannot be loaned, is rejected or fails to send is
/// dropped and counted, never lost silently. Dead nodes' resources are cleaned once a second.
pub fn run<T, I, O>(
    env: &StageEnv,
    bus: &Bus,
    mut task: T,
    mut input: I,
    mut output: O,
    mut process: impl FnMut(&mut T, &I::Frame<'_>, &mut O::Loan) -> Result<Verdict>,
) -> Result<()>
where
    T: Task,
    I: Input,
    O: Output,
{
    let (pid, slot) = (std::process::id(), T::STAGE.index());
    let mut rejected = 0u64;
    let mut last_cleanup = Instant::now();
    tracing::info!(stage = T::STAGE.name(), "running");
    while !env.stopping() {
        if last_cleanup.elapsed() > Duration::from_secs(1) {
            bus.cleanup_dead_nodes();
            last_cleanup = Instant::now();
        }
        let f = match input.next(env, WAIT)? {
            Next::Frame(f) => f,
            Next::Idle => continue,
            Next::End => break,
        };
        let seq = f.header.seq;
        let _span = tracing::info_span!("frame", stage = T::STAGE.name(), seq).entered();
        let mut loan = match output.loan() {
            Ok(l) => l,
            Err(e) => {
                tracing::warn!(seq, error = %e, "frame dropped: no sample to loan");
                continue;
            }
        };
        if let Verdict::Reject(why) = process(&mut task, &f.frame, &mut loan)? {
            rejected += 1;
            tracing::warn!(seq, rejected, "frame rejected: {why}");
            continue;
        }
        let mut h = f.header;
        let out = output.counts();
        h.stats[slot] = StageStats {
            pid,
            generation: env.generation,
            cpu_ns: process_cpu_ns(),
            received: f.counts.received,
            dropped_in: f.counts.dropped,
            rejected: f.counts.rejected + rejected,
            published: out.published + 1,
            dropped_out: out.dropped,
        };
        h.stamps[slot] = StageStamp {
            start_ns: f.start_ns,
            end_ns: monotonic_ns(),
        };
        // The input samples go back before the outputs leave, so that a slow consumer of this
        // stage never holds them.
        drop(f);
        if let Err(e) = output.send(loan, &h) {
            tracing::warn!(seq, error = %e, "frame dropped: send failed");
        }
    }
    task.stop();
    let (i, o) = (input.counts(), output.counts());
    tracing::info!(
        stage = T::STAGE.name(),
        received = i.received,
        dropped_in = i.dropped,
        rejected = i.rejected + rejected,
        published = o.published,
        dropped_out = o.dropped,
        "stopped"
    );
    Ok(())
}
