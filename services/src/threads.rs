//! The threads host: the four stage loops in four threads of this process, joined by
//! crossbeam bounded channels behind the same transport interface as iceoryx2.

use std::thread;
use std::time::Duration;

use anyhow::{anyhow, Context, Result};
use sinscal::calibration::Calibration;
use sinscal::navigator::NavigatorSettings;
use sinscal_pipeline::latency::LatencyRecorder;
use sinscal_pipeline::topology::Link;
use sinscal_pipeline::transport::threads::{channel, ChannelReceiver, ChannelSender};
use sinscal_pipeline::transport::{CopySender, Message};
use sinscal_pipeline::wire::RawBatchMsg;

use crate::stages::{
    run_baseline, run_compensator, run_estimator, run_navigator, run_source, EstimatorOutcome, Pacing, Progress, SampleSource, BASELINE_STAGES, DEFAULT_IDLE_TIMEOUT,
};

/// Messages a feed-forward link holds before its sender blocks.
pub const LINK_CAPACITY: usize = 1024;

fn link<T: Message>(link: Link, capacity: usize) -> (ChannelSender<T>, ChannelReceiver<T>) {
    channel(link.name(), capacity, link.sender_options(), link.receiver_options())
}

/// How a threads run is driven.
#[derive(Clone, Copy, Debug)]
pub struct ThreadsOptions {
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

/// Run a whole calibration with one thread per stage; with the baseline's recorder if asked.
pub fn run(
    source: &mut dyn SampleSource,
    navigator: NavigatorSettings,
    calibration: Calibration,
    options: ThreadsOptions,
    progress: &mut dyn Progress,
) -> Result<(EstimatorOutcome, Option<LatencyRecorder>)> {
    let (mut raw_tx, mut raw_rx) = link(Link::Raw, LINK_CAPACITY);
    let (mut compensated_tx, mut compensated_rx) = link(Link::Compensated, LINK_CAPACITY);
    let (mut nav_tx, nav_rx) = link(Link::Nav, LINK_CAPACITY);
    let (params_tx, mut params_rx) = link(Link::Params, 2);
    let (verdicts_tx, mut verdicts_rx) = link(Link::Passes, 2);
    let (mut baseline_tx, mut baseline_rx) = channel::<RawBatchMsg>(BASELINE_STAGES[1], LINK_CAPACITY, Link::Raw.sender_options(), Link::Raw.receiver_options());
    thread::scope(|scope| {
        let baseline = options
            .baseline
            .then(|| thread::Builder::new().name("baseline".into()).spawn_scoped(scope, move || run_baseline(&mut baseline_rx, DEFAULT_IDLE_TIMEOUT)))
            .transpose()?;
        let with_baseline = baseline.is_some();
        let source = thread::Builder::new().name("imu".into()).spawn_scoped(scope, move || {
            let mut taps: Vec<&mut dyn CopySender<RawBatchMsg>> = Vec::new();
            if with_baseline {
                taps.push(&mut baseline_tx);
            }
            run_source(source, &mut verdicts_rx, options.pacing, &mut raw_tx, &mut taps).map(|_passes| ())
        })?;
        let compensator = thread::Builder::new()
            .name("compensator".into())
            .spawn_scoped(scope, move || run_compensator(&mut raw_rx, &mut params_rx, &mut compensated_tx, DEFAULT_IDLE_TIMEOUT))?;
        let navigator = thread::Builder::new()
            .name("navigator".into())
            .spawn_scoped(scope, move || run_navigator(navigator, &mut compensated_rx, &mut nav_tx, DEFAULT_IDLE_TIMEOUT))?;
        // The estimator's ends of its links close when it returns, so that on a failure the
        // upstream stages stop at once (their peer is gone) instead of waiting on full links.
        let outcome = {
            let (mut nav_rx, mut params_tx, mut verdicts_tx) = (nav_rx, params_tx, verdicts_tx);
            run_estimator(calibration, &mut nav_rx, &mut params_tx, &mut verdicts_tx, DEFAULT_IDLE_TIMEOUT, options.late_threshold, progress)
        };
        // Report the first stage that failed, upstream first: its failure explains the rest;
        // but a divergence is the estimator's own finding, and the upstream failures it
        // causes (their peer gone) are its consequence (the scope still joins them).
        if !outcome.as_ref().is_err_and(crate::is_divergence) {
            for (name, handle) in [("imu", source), ("compensator", compensator), ("navigator", navigator)] {
                handle.join().map_err(|_| anyhow!("stage {name} panicked"))?.with_context(|| format!("stage {name} failed"))?;
            }
        }
        let baseline = match baseline {
            Some(handle) => Some(handle.join().map_err(|_| anyhow!("the baseline thread panicked"))?.context("baseline hop failed")?),
            None => None,
        };
        Ok((outcome.context("stage estimator failed")?, baseline))
    })
}
