//! The threads host: the four stages in four threads of this process, joined by crossbeam
//! bounded channels behind the same transport interface as iceoryx2.

use std::thread;
use std::time::Duration;

use sinscal::calibration::Calibration;
use sinscal::stages::navigator::NavigatorSettings;

use crate::latency::LatencyRecorder;
use crate::protocol::{
    run_baseline, run_compensator, run_estimator, run_navigator, run_source, EstimatorOutcome, FeedbackPlan, Pacing, Progress, ProtocolError, SampleSource,
    BASELINE_STAGES, DEFAULT_IDLE_TIMEOUT,
};
use crate::topology::{Link, Stage};
use crate::transport::threads::{channel, ChannelReceiver, ChannelSender};
use crate::transport::{CopySender, Message};
use crate::wire::RawBatchMsg;

/// Messages a feed-forward link holds before its sender blocks.
pub const LINK_CAPACITY: usize = 1024;

fn link<T: Message>(link: Link, capacity: usize) -> (ChannelSender<T>, ChannelReceiver<T>) {
    channel(link.name(), capacity, link.sender_options(), link.receiver_options())
}

/// How a threads run is driven.
#[derive(Clone, Copy, Debug)]
pub struct ThreadsOptions {
    /// How the source paces its samples.
    pub pacing: Pacing,
    /// Run a bare baseline hop (a fifth thread) beside the pipeline.
    pub baseline: bool,
    /// Count samples later than this end to end.
    pub late_threshold: Option<Duration>,
}

impl Default for ThreadsOptions {
    fn default() -> Self {
        ThreadsOptions { pacing: Pacing::AsFastAsPossible, baseline: false, late_threshold: None }
    }
}

/// Spawns `work` on a thread named after `stage`.
fn spawn<'scope, T: Send + 'scope>(
    scope: &'scope thread::Scope<'scope, '_>,
    stage: &'static str,
    work: impl FnOnce() -> Result<T, ProtocolError> + Send + 'scope,
) -> Result<thread::ScopedJoinHandle<'scope, Result<T, ProtocolError>>, ProtocolError> {
    thread::Builder::new().name(stage.into()).spawn_scoped(scope, work).map_err(|source| ProtocolError::Spawn { stage, source })
}

/// Joins the thread of `stage`, its failure named after it.
fn join<T>(stage: &'static str, handle: thread::ScopedJoinHandle<'_, Result<T, ProtocolError>>) -> Result<T, ProtocolError> {
    handle.join().map_err(|_| ProtocolError::Panicked { stage })?.map_err(|error| error.in_stage(stage))
}

/// Runs a whole calibration with one thread per stage; with the baseline's recorder if asked.
pub fn run(
    source: &mut dyn SampleSource,
    navigator: NavigatorSettings,
    calibration: Calibration,
    options: ThreadsOptions,
    progress: &mut dyn Progress,
) -> Result<(EstimatorOutcome, Option<LatencyRecorder>), ProtocolError> {
    let (mut raw_tx, mut raw_rx) = link(Link::Raw, LINK_CAPACITY);
    let (mut compensated_tx, mut compensated_rx) = link(Link::Compensated, LINK_CAPACITY);
    let (mut nav_tx, nav_rx) = link(Link::Nav, LINK_CAPACITY);
    let (params_tx, mut params_rx) = link(Link::Params, 2);
    let (verdicts_tx, mut verdicts_rx) = link(Link::Passes, 2);
    let (mut baseline_tx, mut baseline_rx) = channel::<RawBatchMsg>(BASELINE_STAGES[1], LINK_CAPACITY, Link::Raw.sender_options(), Link::Raw.receiver_options());
    thread::scope(|scope| {
        let baseline = options.baseline.then(|| spawn(scope, BASELINE_STAGES[1], move || run_baseline(&mut baseline_rx, DEFAULT_IDLE_TIMEOUT))).transpose()?;
        let with_baseline = baseline.is_some();
        let source = spawn(scope, Stage::Imu.name(), move || {
            let mut taps: Vec<&mut dyn CopySender<RawBatchMsg>> = Vec::new();
            if with_baseline {
                taps.push(&mut baseline_tx);
            }
            run_source(source, &mut verdicts_rx, options.pacing, &mut raw_tx, &mut taps)
        })?;
        let feedback = FeedbackPlan::of(&calibration);
        let compensator =
            spawn(scope, Stage::Compensator.name(), move || run_compensator(&mut raw_rx, &mut params_rx, &mut compensated_tx, feedback, DEFAULT_IDLE_TIMEOUT))?;
        let navigator = spawn(scope, Stage::Navigator.name(), move || run_navigator(navigator, &mut compensated_rx, &mut nav_tx, DEFAULT_IDLE_TIMEOUT))?;
        // The estimator's ends of its links close when it returns, so that on a failure the
        // upstream stages stop at once (their peer is gone) instead of waiting on full links.
        let outcome = {
            let (mut nav_rx, mut params_tx, mut verdicts_tx) = (nav_rx, params_tx, verdicts_tx);
            run_estimator(calibration, &mut nav_rx, &mut params_tx, &mut verdicts_tx, DEFAULT_IDLE_TIMEOUT, options.late_threshold, progress)
        };
        // Report the first stage that failed, upstream first: its failure explains the rest;
        // but a divergence is the estimator's own finding, and the upstream failures it
        // causes (their peer gone) are its consequence (the scope still joins them).
        if !outcome.as_ref().is_err_and(ProtocolError::is_divergence) {
            join(Stage::Imu.name(), source)?;
            for (stage, handle) in [(Stage::Compensator, compensator), (Stage::Navigator, navigator)] {
                join(stage.name(), handle)?;
            }
        }
        let baseline = baseline.map(|handle| join(BASELINE_STAGES[1], handle)).transpose()?;
        Ok((outcome.map_err(|error| error.in_stage(Stage::Estimator.name()))?, baseline))
    })
}
