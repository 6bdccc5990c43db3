//! The estimator stage: filters each pass, folds it, and sends the accumulated parameter
//! set back for the next pass; at the end of the stream it hands back the calibration. At a
//! feedback boundary (first pass, closed loop) it ends its propagation block, closes the loop
//! as the library engine does ([`Calibration::feedback_step`]) and sends the compensator the
//! new parameter set and the navigation correction ([`MessageKind::Correction`]).
//!
//! With the gyro-bias pre-calibration ([`Calibration::needs_precalibration`]) stream pass 0
//! is "pass 0": its navigation samples go to the pre-calibration instead of the filter, and
//! its end seeds the accumulated set ([`Calibration::end_precalibration`]) that the update
//! for stream pass 1, the first filter pass, carries. The history rows count filter passes;
//! the progress counts stream passes (the host labels pass 0).

use std::path::Path;
use std::time::{Duration, Instant};

use sinscal::calibration::precalibration::GyroBiasPrecalibration;
use sinscal::calibration::{Calibration, CalibrationError};
use sinscal::model::errors::SensorErrors;
use sinscal::report::CalibrationResult;
use sinscal::stages::estimator::Estimator;

use crate::latency::LatencyRecorder;
use crate::protocol::envelope::{check_sample_order, send_control, send_payload};
use crate::protocol::observer::{observe_update, LiveView, Progress};
use crate::protocol::{next_message, run_to_end, Poll, ProtocolError, Step};
use crate::stamps::{monotonic_now_ns, StampSlot, Stamps};
use crate::topology::{Stage, STAGES};
use crate::transport::{Receiver, Sender};
use crate::wire::{MessageKind, NavBatchMsg, ParameterMsg, ParameterUpdate, FEEDBACK_NAVIGATION, FEEDBACK_PARAMETERS};

/// What the estimator hands back at the end of the stream.
pub struct EstimatorOutcome {
    /// The calibration, every pass folded.
    pub calibration: Calibration,
    /// Samples per pass.
    pub samples: u64,
    /// Length of one pass's data, s.
    pub data_seconds: f64,
    /// Every sample's stamps.
    pub latency: LatencyRecorder,
    /// Samples whose end-to-end latency exceeded the late threshold.
    pub late_samples: u64,
    /// Of those, how many in each pass.
    pub late_by_pass: Vec<u64>,
    /// When each pass ended (`CLOCK_MONOTONIC`): its last sample published, and filtered.
    pub pass_ends: Vec<PassEnd>,
}

/// When a pass ended, `CLOCK_MONOTONIC` ns (comparable across the pipeline's processes).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct PassEnd {
    /// The source published the pass's last sample (0: not stamped).
    pub last_sample_published_ns: u64,
    /// The estimator had filtered it and folded the pass.
    pub folded_ns: u64,
}

impl EstimatorOutcome {
    /// The run's result (the schema of `docs/result.schema.json`) from what the estimator handed back: its samples,
    /// latency series and late count (when `count_late`), the hlog written first when given.
    /// The one place a result is put together, for every host.
    pub fn into_result(mut self, transport: &str, hlog: Option<&Path>, count_late: bool) -> Result<CalibrationResult, ProtocolError> {
        if let Some(path) = hlog {
            write_hlog(path, &mut self.latency)?;
        }
        Ok(CalibrationResult {
            samples: self.samples,
            data_seconds: self.data_seconds,
            transport: transport.into(),
            latency_ns: self.latency.report().0,
            late_samples: count_late.then_some(self.late_samples),
            ..CalibrationResult::from_calibration(&self.calibration).ok_or(ProtocolError::NoPass)?
        })
    }
}

/// Writes the latency histograms as an HdrHistogram interval log to `path`, whole or not at all.
pub fn write_hlog(path: &Path, latency: &mut LatencyRecorder) -> Result<(), ProtocolError> {
    let error = |source| ProtocolError::Write { path: path.to_owned(), source };
    let mut file = sinscal::output_file::OutputFile::create(path).map_err(error)?;
    latency.write_interval_log(&mut file)?;
    file.commit().map_err(error)
}

/// How often the estimator reports progress (a supervisor takes silence for a hang).
const PROGRESS_INTERVAL: Duration = Duration::from_millis(500);
/// Samples between looks at the clock for the progress report.
const PROGRESS_CHECK_EVERY: u64 = 128;

/// The estimator stage over its links: navigation in, parameter updates out. Every sample's
/// stamps go into the latency recorder; a sample whose end-to-end latency exceeds
/// `late_threshold` (when given) counts as late.
pub struct EstimatorStage<'a, R: ?Sized, S: ?Sized, V: ?Sized> {
    rx: &'a mut R,
    params: &'a mut S,
    verdicts: &'a mut V,
    progress: &'a mut dyn Progress,
    calibration: Calibration,
    estimator: Estimator,
    /// The pre-calibration running in this stream pass (pass 0), if any.
    precalibrator: Option<GyroBiasPrecalibration>,
    /// The parameter set the compensator applies now (the pass's, until a feedback).
    applied: SensorErrors,
    latency: LatencyRecorder,
    done_slot: Option<StampSlot>,
    published_slot: Option<StampSlot>,
    late_threshold_ns: Option<u64>,
    late_samples: u64,
    late_by_pass: Vec<u64>,
    pass_ends: Vec<PassEnd>,
    last_published_ns: u64,
    last_report: Instant,
    expected_seq: u64,
    measured: u64,
    samples: u64,
    data_seconds: f64,
    done: bool,
}

impl<'a, R, S, V> EstimatorStage<'a, R, S, V>
where
    R: Receiver<NavBatchMsg> + ?Sized,
    S: Sender<ParameterMsg> + ?Sized,
    V: Sender<ParameterMsg> + ?Sized,
{
    /// The stage before its first message, running `calibration`: navigation from `rx`,
    /// the parameter updates to `params`, the verdict on each pass to `verdicts`.
    pub fn new(
        calibration: Calibration,
        rx: &'a mut R,
        params: &'a mut S,
        verdicts: &'a mut V,
        late_threshold: Option<Duration>,
        progress: &'a mut dyn Progress,
    ) -> Result<Self, ProtocolError> {
        Ok(EstimatorStage {
            rx,
            params,
            verdicts,
            progress,
            estimator: calibration.estimator(),
            precalibrator: None,
            applied: *calibration.accumulated(),
            calibration,
            latency: LatencyRecorder::new(&STAGES)?,
            done_slot: Stage::Estimator.leave_slot(),
            published_slot: Stage::Imu.leave_slot(),
            late_threshold_ns: late_threshold.map(|t| t.as_nanos() as u64),
            late_samples: 0,
            late_by_pass: Vec::new(),
            pass_ends: Vec::new(),
            last_published_ns: 0,
            last_report: Instant::now(),
            expected_seq: 0,
            measured: 0,
            samples: 0,
            data_seconds: 0.0,
            done: false,
        })
    }

    /// What the stage hands back, once it is done.
    pub fn outcome(self) -> Result<EstimatorOutcome, ProtocolError> {
        if !self.done {
            return Err(ProtocolError::EndedEarly { done: self.calibration.passes_done(), passes: self.calibration.passes() });
        }
        let EstimatorStage { calibration, samples, data_seconds, latency, late_samples, late_by_pass, pass_ends, .. } = self;
        Ok(EstimatorOutcome { calibration, samples, data_seconds, latency, late_samples, late_by_pass, pass_ends })
    }

    /// Filters the navigation samples of one message.
    fn filter(&mut self, pass: u32, mut stamps: Stamps, batch: &[sinscal::stages::messages::NavSample]) -> Result<(), ProtocolError> {
        self.last_published_ns = self.published_slot.and_then(|slot| stamps.get(slot)).unwrap_or(0);
        // The samples of one message share every stamp but this stage's own "done" stamp: the
        // series upstream of it are recorded once for the batch (the same histograms).
        if let Some(slot) = self.done_slot {
            self.latency.record_batch_upstream(&stamps, slot, batch.len() as u64);
        }
        for nav in batch {
            check_sample_order(self.rx.link(), self.expected_seq, nav.seq, pass)?;
            self.expected_seq += 1;
            match &mut self.precalibrator {
                Some(precalibrator) => precalibrator.process(nav),
                None => {
                    self.estimator.process(nav)?;
                    let filter_pass = self.filter_pass(pass);
                    observe_update(self.progress, filter_pass, self.calibration.accumulated(), &self.estimator, nav, &mut self.measured)?;
                }
            }
            self.data_seconds = nav.time_s;
            match self.done_slot {
                Some(slot) => {
                    stamps.stamp(slot);
                    self.latency.record_through(&stamps, slot);
                }
                None => self.latency.record(&stamps),
            }
            let mut late = 0;
            if let (Some(threshold), Some(from), Some(to)) = (self.late_threshold_ns, self.published_slot, self.done_slot) {
                late = u64::from(stamps.elapsed_ns(from, to).is_some_and(|ns| ns > threshold));
                self.late_samples += late;
                let in_pass = self.late_by_pass.last_mut().ok_or_else(|| ProtocolError::Unexpected {
                    link: self.rx.link().to_owned(),
                    what: format!("a sample of pass {pass} before the start of its pass"),
                })?;
                *in_pass += late;
            }
            self.progress.stamped(&stamps, late == 1);
            if self.expected_seq.is_multiple_of(PROGRESS_CHECK_EVERY) && self.last_report.elapsed() >= PROGRESS_INTERVAL {
                self.progress.pass_progress(pass, self.expected_seq);
                // The live views show no running filter in the pre-calibration (the set so far).
                let view = LiveView::new(
                    self.filter_pass(pass),
                    self.expected_seq,
                    self.data_seconds,
                    &self.calibration,
                    self.precalibrator.is_none().then_some(&self.estimator),
                    &self.latency,
                    self.late_samples,
                );
                self.progress.live(&view);
                self.last_report = Instant::now();
            }
        }
        Ok(())
    }

    /// The filter pass (the calibration's history index) of stream pass `pass`: one less
    /// once a pre-calibration ran in stream pass 0.
    fn filter_pass(&self, pass: u32) -> u32 {
        pass.saturating_sub(u32::from(self.calibration.precalibration().is_some()))
    }

    /// Folds pass `pass` (or ends the pre-calibration) and sends the update for the next
    /// one, if there is one.
    fn end_pass(&mut self, pass: u32) -> Result<(), ProtocolError> {
        self.samples = self.expected_seq;
        match self.precalibrator.take() {
            Some(precalibrator) => self.calibration.end_precalibration(precalibrator.finish().map_err(CalibrationError::from)?),
            None => {
                let finished = std::mem::replace(&mut self.estimator, self.calibration.estimator());
                let estimate = self.calibration.relative_to_pass_start(&self.applied, finished.finish());
                self.calibration.end_pass(estimate)?;
                self.progress.pass_folded(&self.calibration).map_err(ProtocolError::Observer)?;
            }
        }
        self.pass_ends.push(PassEnd { last_sample_published_ns: self.last_published_ns, folded_ns: monotonic_now_ns() });
        self.progress.pass_done(pass);
        self.progress.live(&LiveView::new(self.filter_pass(pass), self.expected_seq, self.data_seconds, &self.calibration, None, &self.latency, self.late_samples));
        if self.calibration.is_done() {
            send_control(self.verdicts, MessageKind::EndOfStream, Stamps::new(0, pass + 1))?;
            self.verdicts.finish()?;
        } else {
            let calibration = &self.calibration;
            let update = ParameterUpdate {
                pass: pass + 1,
                state: calibration.accumulated().to_state(),
                sigma: calibration.last_sigma_state().unwrap_or_default(),
                geometry: calibration.accumulated_geometry().to_state(),
                thermal: *calibration.accumulated_thermal(),
                thermal_reference_c: calibration.thermal_reference_c().unwrap_or(0.0),
                ..ParameterUpdate::default()
            };
            // The same update to the compensator and, as the verdict "another pass", to the source.
            send_update(self.params, MessageKind::Sample, &update)?;
            send_update(self.verdicts, MessageKind::Sample, &update)?;
        }
        Ok(())
    }
}

impl<R: ?Sized, S, V: ?Sized> EstimatorStage<'_, R, S, V>
where
    S: Sender<ParameterMsg> + ?Sized,
{
    /// Closes the loop at a feedback boundary of pass `pass` (nothing to feed back while
    /// the alignment runs) and sends the compensator what changed.
    fn close_loop(&mut self, pass: u32) -> Result<(), ProtocolError> {
        let mut correction = ParameterUpdate { pass, ..ParameterUpdate::default() };
        if self.estimator.is_navigating() {
            self.estimator.end_block();
            if let Some(step) = self.calibration.feedback_step(&self.applied, &mut self.estimator) {
                self.applied = step.errors;
                correction.feedback = FEEDBACK_PARAMETERS;
                correction.state = step.errors.to_state();
                if let Some((phi, dv)) = step.navigation {
                    correction.feedback |= FEEDBACK_NAVIGATION;
                    correction.navigation = [phi.x, phi.y, phi.z, dv.x, dv.y, dv.z];
                }
            }
        }
        send_update(self.params, MessageKind::Correction, &correction)
    }
}

/// Sends `update` on a parameter link, as a message of `kind`.
fn send_update<S: Sender<ParameterMsg> + ?Sized>(tx: &mut S, kind: MessageKind, update: &ParameterUpdate) -> Result<(), ProtocolError> {
    send_payload(tx, kind, Stamps::new(0, update.pass), |payload| {
        *payload = *update;
        Ok(())
    })
}

impl<R, S, V> Step for EstimatorStage<'_, R, S, V>
where
    R: Receiver<NavBatchMsg> + ?Sized,
    S: Sender<ParameterMsg> + ?Sized,
    V: Sender<ParameterMsg> + ?Sized,
{
    fn name(&self) -> &'static str {
        Stage::Estimator.name()
    }

    fn waiting_on(&self) -> &str {
        self.rx.link()
    }

    fn poll(&mut self, wait: Duration) -> Result<Poll, ProtocolError> {
        if self.done {
            return Ok(Poll::Done);
        }
        let Some((message, kind)) = next_message(self.rx, wait)? else { return Ok(Poll::Idle) };
        let pass = message.stamps.pass;
        match kind {
            MessageKind::StartOfPass => {
                self.precalibrator = self.calibration.precalibrator();
                self.estimator = self.calibration.estimator();
                self.applied = *self.calibration.accumulated();
                self.expected_seq = 0;
                self.measured = 0;
                self.late_by_pass.push(0);
            }
            MessageKind::Sample => self.filter(pass, *message.stamps(), message.payload.as_slice())?,
            MessageKind::EndOfPass => self.end_pass(pass)?,
            MessageKind::Boundary => self.close_loop(pass)?,
            MessageKind::Correction => return Err(ProtocolError::Unexpected { link: self.rx.link().to_owned(), what: "a correction on the navigation link".into() }),
            MessageKind::EndOfStream => {
                if !self.calibration.is_done() {
                    return Err(ProtocolError::EndedEarly { done: self.calibration.passes_done(), passes: self.calibration.passes() });
                }
                self.done = true;
            }
            MessageKind::Error => unreachable!("next_message turns errors into Err"),
        }
        Ok(Poll::Busy)
    }
}

/// The estimator stage run to its end of stream (a host with a thread for it).
pub fn run_estimator<R, S, V>(
    calibration: Calibration,
    rx: &mut R,
    params: &mut S,
    verdicts: &mut V,
    idle_timeout: Duration,
    late_threshold: Option<Duration>,
    progress: &mut dyn Progress,
) -> Result<EstimatorOutcome, ProtocolError>
where
    R: Receiver<NavBatchMsg> + ?Sized,
    S: Sender<ParameterMsg> + ?Sized,
    V: Sender<ParameterMsg> + ?Sized,
{
    let mut stage = EstimatorStage::new(calibration, rx, params, verdicts, late_threshold, progress)?;
    run_to_end(&mut stage, idle_timeout)?;
    stage.outcome()
}
