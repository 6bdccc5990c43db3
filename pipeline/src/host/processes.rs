//! The processes host: one stage in this process, its ends of the links on iceoryx2.
//!
//! A [`StageProcess`] opens the ends of its stage's links, receivers first (a sender waits
//! for its receivers to connect: the readiness handshake of [`crate::transport::ipc`]), each
//! [`Tracked`] so that a supervisor watching this process sees what it is doing, and runs the
//! stage to its end of stream. The `sinscal-<service>` binaries are this host with a command
//! line around it.

use std::fmt::Debug;
use std::sync::Arc;
use std::time::Duration;

use sinscal::calibration::Calibration;
use sinscal::stages::messages::ImuSample;
use sinscal::stages::navigator::NavigatorSettings;

use crate::error::TransportError;
use crate::host::supervised::progress_file::{Activity, ProgressFile};
use crate::latency::LatencyRecorder;
use crate::protocol::{
    run_baseline, run_compensator, run_estimator, run_navigator, run_recorder, run_source, EstimatorOutcome, FeedbackPlan, Pacing, Progress, ProtocolError, SampleSource,
    BASELINE_STAGES,
};
use crate::topology::Link;
use crate::transport::ipc::{IpcContext, IpcReceiver, IpcSender};
use crate::transport::{CopySender, Message, Received, Receiver, ReceiverOptions, Sender, SenderOptions, WaitMode};
use crate::wire::RawBatchMsg;
use iceoryx2::prelude::ZeroCopySend;

/// Node name of the recording tap.
pub const RECORD_NODE: &str = "record";
/// The link the source publishes its copy for the recorder on.
pub const RECORD_LINK: &str = "raw-tap";
/// Link name of the baseline hop.
pub const BASELINE_LINK: &str = "baseline";

/// A link end that counts its messages and, when the supervisor gave this process a
/// progress file, shows each one there together with what the stage is doing (waiting to
/// receive, waiting to send, working), so the supervisor can tell which stage stopped.
pub struct Tracked<T> {
    inner: T,
    progress: Option<Arc<ProgressFile>>,
    count: u64,
}

impl<T> Tracked<T> {
    /// `inner`, shown in `progress` if given.
    pub fn new(progress: &Option<Arc<ProgressFile>>, inner: T) -> Self {
        Tracked { inner, progress: progress.clone(), count: 0 }
    }

    /// Messages sent or received so far.
    pub fn count(&self) -> u64 {
        self.count
    }

    fn set(&self, activity: Activity) {
        if let Some(p) = &self.progress {
            p.set_activity(activity);
        }
    }

    fn counted(&mut self) {
        self.count += 1;
        if let Some(p) = &self.progress {
            p.add(1);
        }
    }
}

impl<M: Message, T: Sender<M>> Sender<M> for Tracked<T> {
    type Loan = T::Loan;

    fn loan(&mut self) -> Result<Self::Loan, TransportError> {
        // A loan waits for a free slot when the link is full: that is waiting to send.
        self.set(Activity::Sending);
        let loan = self.inner.loan()?;
        self.set(Activity::Working);
        Ok(loan)
    }
    fn commit(&mut self, loan: Self::Loan) -> Result<(), TransportError> {
        self.set(Activity::Sending);
        self.inner.commit(loan)?;
        self.set(Activity::Working);
        self.counted();
        Ok(())
    }
    fn finish(&mut self) -> Result<(), TransportError> {
        self.set(Activity::Sending);
        self.inner.finish()
    }
    fn link(&self) -> &str {
        self.inner.link()
    }
}

impl<M: Message, T: Receiver<M>> Receiver<M> for Tracked<T> {
    type Guard = T::Guard;

    fn recv(&mut self, timeout: Duration) -> Result<Option<Received<Self::Guard>>, TransportError> {
        self.set(Activity::Receiving);
        // Still waiting when nothing came: the stage will wait again at once.
        let message = self.inner.recv(timeout)?;
        if message.is_some() {
            self.set(Activity::Working);
            self.counted();
        }
        Ok(message)
    }
    fn link(&self) -> &str {
        self.inner.link()
    }
}

/// What the compensator and the navigator did, in messages.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Forwarded {
    /// Messages published downstream.
    pub sent: u64,
    /// Parameter updates taken (compensator only).
    pub updates: u64,
}

/// The taps a source publishes a copy of every message on.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Taps {
    /// The bare baseline hop ([`BASELINE_LINK`]).
    pub baseline: bool,
    /// The recorder ([`RECORD_LINK`]).
    pub record: bool,
}

/// One stage of a pipeline in this process, over iceoryx2.
pub struct StageProcess<'c> {
    ctx: &'c IpcContext,
    wait: WaitMode,
    progress: Option<Arc<ProgressFile>>,
    idle_timeout: Duration,
}

impl<'c> StageProcess<'c> {
    /// The stage of node `ctx`, waiting as `wait` says, shown in `progress` if given; a
    /// stage waits up to `idle_timeout` for each input message.
    pub fn new(ctx: &'c IpcContext, wait: WaitMode, progress: Option<Arc<ProgressFile>>, idle_timeout: Duration) -> Self {
        StageProcess { ctx, wait, progress, idle_timeout }
    }

    fn receiver<M: Message + ZeroCopySend + Debug>(&self, name: &str, options: ReceiverOptions) -> Result<Tracked<IpcReceiver<M>>, ProtocolError> {
        Ok(Tracked::new(&self.progress, self.ctx.receiver(name, options.wait(self.wait))?))
    }

    fn sender<M: Message + ZeroCopySend + Debug>(&self, name: &str, options: SenderOptions) -> Result<Tracked<IpcSender<M>>, ProtocolError> {
        Ok(Tracked::new(&self.progress, self.ctx.sender(name, options)?))
    }

    /// The source: the passes of `samples` the estimator asks for (link `passes`) on link
    /// `raw` (and a copy on each tap asked for); returns the messages published on `raw`
    /// and the passes.
    pub fn source(&self, samples: &mut dyn SampleSource, pacing: Pacing, taps: Taps) -> Result<(u64, u32), ProtocolError> {
        let mut verdicts = self.receiver(Link::Passes.name(), Link::Passes.receiver_options())?;
        let mut tx = self.sender(Link::Raw.name(), Link::Raw.sender_options())?;
        let tap = |wanted: bool, link: &str, peer: &str| -> Result<Option<IpcSender<RawBatchMsg>>, ProtocolError> {
            Ok(if wanted { Some(self.ctx.sender(link, Link::Raw.sender_options().peer(peer))?) } else { None })
        };
        let mut baseline = tap(taps.baseline, BASELINE_LINK, BASELINE_STAGES[1])?;
        let mut record = tap(taps.record, RECORD_LINK, RECORD_NODE)?;
        let mut copies: Vec<&mut dyn CopySender<RawBatchMsg>> = Vec::new();
        copies.extend(baseline.as_mut().map(|t| t as &mut dyn CopySender<RawBatchMsg>));
        copies.extend(record.as_mut().map(|t| t as &mut dyn CopySender<RawBatchMsg>));
        let passes = run_source(samples, &mut verdicts, pacing, &mut tx, &mut copies)?;
        Ok((tx.count(), passes))
    }

    /// The compensator: `raw` and `params` in, `compensated` out; closing the loop as
    /// `feedback` says ([`FeedbackPlan::of`] the estimator's calibration).
    pub fn compensator(&self, feedback: FeedbackPlan) -> Result<Forwarded, ProtocolError> {
        let mut rx = self.receiver(Link::Raw.name(), Link::Raw.receiver_options())?;
        let mut params = self.receiver(Link::Params.name(), Link::Params.receiver_options())?;
        let mut tx = self.sender(Link::Compensated.name(), Link::Compensated.sender_options())?;
        run_compensator(&mut rx, &mut params, &mut tx, feedback, self.idle_timeout)?;
        Ok(Forwarded { sent: tx.count(), updates: params.count() })
    }

    /// The navigator: `compensated` in, `nav` out.
    pub fn navigator(&self, settings: NavigatorSettings) -> Result<Forwarded, ProtocolError> {
        let mut rx = self.receiver(Link::Compensated.name(), Link::Compensated.receiver_options())?;
        let mut tx = self.sender(Link::Nav.name(), Link::Nav.sender_options())?;
        run_navigator(settings, &mut rx, &mut tx, self.idle_timeout)?;
        Ok(Forwarded { sent: tx.count(), updates: 0 })
    }

    /// The estimator: `nav` in, `params` and `passes` (the verdicts) out.
    pub fn estimator(&self, calibration: Calibration, late_threshold: Option<Duration>, progress: &mut dyn Progress) -> Result<EstimatorOutcome, ProtocolError> {
        let mut rx = self.receiver(Link::Nav.name(), Link::Nav.receiver_options())?;
        let mut params = self.sender(Link::Params.name(), Link::Params.sender_options())?;
        let mut verdicts = self.sender(Link::Passes.name(), Link::Passes.sender_options())?;
        run_estimator(calibration, &mut rx, &mut params, &mut verdicts, self.idle_timeout, late_threshold, progress)
    }

    /// The recorder: the first pass of the source's record tap.
    pub fn recorder(&self) -> Result<Vec<ImuSample>, ProtocolError> {
        let mut rx = self.receiver::<RawBatchMsg>(RECORD_LINK, Link::Raw.receiver_options())?;
        run_recorder(&mut rx, self.idle_timeout)
    }

    /// The baseline hop: the source's baseline tap, its latency.
    pub fn baseline(&self) -> Result<LatencyRecorder, ProtocolError> {
        let mut rx = self.receiver::<RawBatchMsg>(BASELINE_LINK, Link::Raw.receiver_options())?;
        run_baseline(&mut rx, self.idle_timeout)
    }
}
