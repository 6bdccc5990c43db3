//! The calibration protocol: the four stage loops, written once against the transport
//! interface, so the same code runs in one thread ([`crate::host::in_process`]), in threads
//! ([`crate::host::threads`]) and in processes (iceoryx2, [`crate::host::processes`]).
//!
//! Protocol on every feed-forward link, per pass `p`: `StartOfPass(p)`, the samples
//! (sequence numbers from 0), `EndOfPass(p)`; after the last pass, `EndOfStream`. The
//! back edge estimator -> compensator carries the accumulated parameter set at each pass
//! boundary; the compensator waits for it before it compensates pass `p > 0`. The back
//! edge estimator -> source carries the verdict at each pass end (another pass, or the
//! end of the stream): the source waits for it, so a calibration runs as many passes as
//! it needs (`--passes auto`). With the gyro-bias pre-calibration stream pass 0 is "pass 0"
//! (the estimator feeds it the navigation samples instead of the filter, and its update
//! seeds pass 1) and the filter passes follow from stream pass 1 ([`estimator`]).
//! With a closed-loop feedback the first filter pass also stops at each
//! feedback instant (the compensator finds them in the data times): the compensator sends a
//! `Boundary` down and waits for the estimator's `Correction` on the parameter link, and
//! forwards its navigation part to the navigator ahead of the next sample. Those waits are
//! what make the result independent of timing, and so bit-identical on every host.
//!
//! Samples travel in fixed-size batches ([`crate::wire::Batch`]): as fast as possible the
//! source fills them ([`crate::wire::MAX_BATCH`] samples), which divides every hop's
//! per-message cost; paced in real time it sends each sample alone the moment it is due, so
//! no sample waits for others. The stamps are per message: every sample of a batch is
//! counted in the latency series with its batch's hop times (and its own estimator-done
//! time).
//!
//! Zero copy: every stage reads its input where the transport put it (a receive guard)
//! and writes its output straight into a slot loaned from its output link, which it then
//! commits; for iceoryx2 both are shared memory (see [`crate::transport`]).
//!
//! # Steps
//!
//! Each stage is a state machine ([`Step`]): one [`Step::poll`] handles at most one
//! message in and one out, waiting up to the time given for its input. A host that gives a
//! stage a thread of its own calls [`run_to_end`] (wait in slices, give up after the idle
//! timeout); the in-process host polls all four without waiting, round-robin, so each link
//! holds a message or two and one thread runs the very code the others run.
//!
//! - [`envelope`]: message kinds, sequence checks, control and sample messages in a loan;
//! - [`source`]: where samples come from ([`source::SampleSource`]), the pacing, the source stage;
//! - [`compensator`], [`navigator`], [`estimator`]: the other three stages;
//! - [`taps`]: the source's taps (recorder, baseline hop);
//! - [`observer`]: what the estimator reports (progress, history, live views);
//! - [`error`]: why a stage stopped, [`ProtocolError`].

use std::time::{Duration, Instant};

use crate::protocol::envelope::kind_of;
use crate::transport::{Message, Received, Receiver};
use crate::wire::{Envelope, MessageKind, WirePayload};

mod compensator;
mod envelope;
mod error;
mod estimator;
mod navigator;
mod observer;
mod source;
mod taps;

pub use compensator::{run_compensator, CompensatorStage, FeedbackPlan};
pub use error::{BoxError, ProtocolError};
pub use estimator::{run_estimator, write_hlog, EstimatorOutcome, EstimatorStage, PassEnd};
pub use navigator::{run_navigator, NavigatorStage};
pub use observer::{observe_update, LiveView, Progress, Silent};
pub use source::{run_source, InMemory, Pacing, Replayed, SampleSource, Simulated, SourceStage};
pub use taps::{baseline_hop, run_baseline, run_recorder, BASELINE_STAGES};

/// How long a stage waits for its next message before it counts as hung: long enough
/// for a pass boundary (the estimator folding and the compensator waiting), short enough
/// to end a run whose upstream is stuck.
pub const DEFAULT_IDLE_TIMEOUT: Duration = Duration::from_secs(60);
/// One wait of a blocking host; between waits it checks the idle timeout.
pub const RECEIVE_SLICE: Duration = Duration::from_millis(200);

/// What one poll of a stage did.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Poll {
    /// It handled a message (or sent one).
    Busy,
    /// Its input had nothing within the wait.
    Idle,
    /// It has sent its end of stream; polling again does nothing.
    Done,
}

/// A stage of the protocol as a state machine.
pub trait Step {
    /// The stage's name (as [`crate::topology::Stage::name`]).
    fn name(&self) -> &'static str;
    /// Handles at most one message, waiting up to `wait` for it.
    fn poll(&mut self, wait: Duration) -> Result<Poll, ProtocolError>;
    /// The link the stage waits on now (for errors).
    fn waiting_on(&self) -> &str;
}

/// Polls `stage` until it is done, waiting for each input up to `idle_timeout` in all.
pub fn run_to_end(stage: &mut dyn Step, idle_timeout: Duration) -> Result<(), ProtocolError> {
    let mut idle_since: Option<Instant> = None;
    loop {
        match stage.poll(RECEIVE_SLICE.min(idle_timeout))? {
            Poll::Done => return Ok(()),
            Poll::Busy => idle_since = None,
            Poll::Idle => {
                let since = *idle_since.get_or_insert_with(Instant::now);
                if since.elapsed() >= idle_timeout {
                    return Err(ProtocolError::Hung { link: stage.waiting_on().to_owned(), waited: idle_timeout });
                }
            }
        }
    }
}

/// A message read in place where its link put it, with its kind ([`next_message`]).
pub type Incoming<G> = (Received<G>, MessageKind);

/// The opening of a stage's poll on its input `rx`: the next message, read in place, with its
/// kind, waiting up to `wait` for it (`None`: nothing came, the poll is idle). An upstream's
/// failure is an `Err` naming the link ([`envelope::kind_of`]).
pub fn next_message<T: WirePayload, R: Receiver<Envelope<T>> + ?Sized>(rx: &mut R, wait: Duration) -> Result<Option<Incoming<R::Guard>>, ProtocolError> {
    let Some(message) = rx.recv(wait)? else { return Ok(None) };
    let kind = kind_of(&message, rx.link())?;
    Ok(Some((message, kind)))
}

/// Waits for the next message on `rx`, up to `idle_timeout` in all; it is read in place.
pub fn receive<M: Message, R: Receiver<M> + ?Sized>(rx: &mut R, idle_timeout: Duration) -> Result<Received<R::Guard>, ProtocolError> {
    let started = Instant::now();
    loop {
        if let Some(message) = rx.recv(RECEIVE_SLICE.min(idle_timeout))? {
            return Ok(message);
        }
        if started.elapsed() >= idle_timeout {
            return Err(ProtocolError::Hung { link: rx.link().to_owned(), waited: idle_timeout });
        }
    }
}
