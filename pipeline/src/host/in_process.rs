//! The in-process host: the four stages in this thread, over the plain queues of
//! [`crate::transport::local`], polled round-robin.
//!
//! The same protocol as the other hosts, not a second implementation: each stage is the
//! state machine the threads and the processes run ([`crate::protocol::Step`]); here one
//! poll of each in turn handles one message, so every queue holds a message or two and
//! memory does not grow with the data. A round in which no stage could go on before the end
//! of the stream is an error naming what each one waits for (it cannot happen in a correct
//! protocol: some message is always due).

use std::time::Duration;

use sinscal::calibration::Calibration;
use sinscal::stages::messages::ImuSample;
use sinscal::stages::navigator::NavigatorSettings;

use crate::protocol::{
    CompensatorStage, EstimatorOutcome, EstimatorStage, FeedbackPlan, InMemory, NavigatorStage, Pacing, Poll, Progress, ProtocolError, SampleSource, Silent, SourceStage,
    Step,
};
use crate::topology::Link;
use crate::transport::local::{queue, LocalReceiver, LocalSender};
use crate::transport::Message;
use crate::wire::MAX_BATCH;

fn link<T: Message>(link: Link) -> (LocalSender<T>, LocalReceiver<T>) {
    queue(link.name(), link.sender_options(), link.receiver_options())
}

/// Runs a whole calibration of `source`'s samples in this thread, as fast as possible.
pub fn run(
    source: &mut dyn SampleSource,
    navigator: NavigatorSettings,
    calibration: Calibration,
    progress: &mut dyn Progress,
) -> Result<EstimatorOutcome, ProtocolError> {
    run_batched(source, navigator, calibration, progress, MAX_BATCH)
}

/// Every remaining pass of `calibration` (the gyro-bias pre-calibration first, if it is to run)
/// over the same `samples`, in this thread, silently: the library's whole calibration as a
/// test, a bench or an example calls it. The calibration comes back, every pass folded.
pub fn calibrate(samples: &[ImuSample], calibration: Calibration) -> Result<Calibration, ProtocolError> {
    let navigator = calibration.navigator_settings();
    Ok(run(&mut InMemory::new(samples), navigator, calibration, &mut Silent)?.calibration)
}

/// [`run`] with at most `batch` samples per message (benches: the cost of a message).
pub fn run_batched(
    source: &mut dyn SampleSource,
    navigator: NavigatorSettings,
    calibration: Calibration,
    progress: &mut dyn Progress,
    batch: usize,
) -> Result<EstimatorOutcome, ProtocolError> {
    let (mut raw_tx, mut raw_rx) = link(Link::Raw);
    let (mut compensated_tx, mut compensated_rx) = link(Link::Compensated);
    let (mut nav_tx, mut nav_rx) = link(Link::Nav);
    let (mut params_tx, mut params_rx) = link(Link::Params);
    let (mut verdicts_tx, mut verdicts_rx) = link(Link::Passes);
    let mut source = SourceStage::new(source, &mut verdicts_rx, Pacing::AsFastAsPossible, &mut raw_tx, &mut []).batch(batch);
    let mut compensator = CompensatorStage::new(&mut raw_rx, &mut params_rx, &mut compensated_tx).with_feedback(FeedbackPlan::of(&calibration));
    let mut navigator = NavigatorStage::new(navigator, &mut compensated_rx, &mut nav_tx);
    let mut estimator = EstimatorStage::new(calibration, &mut nav_rx, &mut params_tx, &mut verdicts_tx, None, progress)?;
    round_robin(&mut [&mut source, &mut compensator, &mut navigator, &mut estimator])?;
    estimator.outcome()
}

/// Polls every stage in turn, without waiting, until all are done.
pub fn round_robin(stages: &mut [&mut dyn Step]) -> Result<(), ProtocolError> {
    loop {
        let (mut busy, mut done) = (false, 0);
        for stage in stages.iter_mut() {
            match stage.poll(Duration::ZERO).map_err(|error| error.in_stage(stage.name()))? {
                Poll::Busy => busy = true,
                Poll::Done => done += 1,
                Poll::Idle => {}
            }
        }
        if done == stages.len() {
            return Ok(());
        }
        if !busy {
            let waiting: Vec<String> = stages.iter().map(|s| format!("{} waits on {:?}", s.name(), s.waiting_on())).collect();
            return Err(ProtocolError::Stuck { waiting: waiting.join(", ") });
        }
    }
}
