//! The four stage loops, written once against the transport interface, so the same
//! code runs in threads (crossbeam) and in processes (iceoryx2).
//!
//! Protocol on every feed-forward link, per pass `p`: `StartOfPass(p)`, the samples
//! (sequence numbers from 0), `EndOfPass(p)`; after the last pass, `EndOfStream`. The
//! back edge estimator -> compensator carries the accumulated parameter set at each pass
//! boundary; the compensator waits for it before it compensates pass `p > 0`. The back
//! edge estimator -> source carries the verdict at each pass end (another pass, or the
//! end of the stream): the source waits for it, so a calibration runs as many passes as
//! it needs (`--passes auto`).
//! That wait is what makes the result independent of timing, and so bit-identical to
//! the in-process loop.
//!
//! Samples travel in fixed-size batches ([`Batch`]): as fast as possible the source fills
//! them ([`MAX_BATCH`] samples), which divides every hop's per-message cost; paced in real
//! time it sends each sample alone the moment it is due, so no sample waits for others.
//! The stamps are per message: every sample of a batch is counted in the latency series
//! with its batch's hop times (and its own estimator-done time).
//!
//! Zero copy: every stage reads its input where the transport put it (a receive guard)
//! and writes its output straight into a slot loaned from its output link, which it then
//! commits; for iceoryx2 both are shared memory (see `sinscal_pipeline::transport`).

use std::path::Path;
use std::time::{Duration, Instant};

use anyhow::{anyhow, bail, Context, Result};
use sinscal::calibration::Calibration;
use sinscal::compensator::Compensator;
use sinscal::errors::SensorErrors;
use sinscal::estimator::Estimator;
use sinscal::history::HistoryRow;
use sinscal::messages::{ImuSample, NavSample};
use sinscal::navigator::{Navigator, NavigatorSettings};
use sinscal::recording::RecordingReader;
use sinscal::report::CalibrationResult;
use sinscal::simulator::ImuGeometry;
use sinscal::simulator::ImuSimulator;
use sinscal_pipeline::latency::LatencyRecorder;
use sinscal_pipeline::stamps::Stamps;
use sinscal_pipeline::topology::{Stage, STAGES};
use sinscal_pipeline::transport::{CopySender, Message, Received, Receiver, Sender};
use sinscal_pipeline::wire::{Batch, CompensatedBatchMsg, Envelope, MessageKind, NavBatchMsg, ParameterMsg, ParameterUpdate, RawBatchMsg, WirePayload, MAX_BATCH};

use crate::live::LiveView;

/// How long a stage waits for its next message before it counts as hung: long enough
/// for a pass boundary (the estimator folding and the compensator waiting), short enough
/// to end a run whose upstream is stuck.
pub const DEFAULT_IDLE_TIMEOUT: Duration = Duration::from_secs(60);
/// One wait of a receive loop; between waits the loop checks the idle timeout.
const RECEIVE_SLICE: Duration = Duration::from_millis(200);

/// Something the estimator reports while it runs.
pub trait Progress {
    /// `done` samples of `pass` have been filtered.
    fn pass_progress(&mut self, pass: u32, done: u64);
    /// `pass` has ended.
    fn pass_done(&mut self, pass: u32);
    /// True when [`Self::history`] wants the rows (they are computed only then).
    fn wants_history(&self) -> bool {
        false
    }
    /// The state after one velocity update; an error (a failed write) ends the run, so a
    /// history never silently loses a row.
    fn history(&mut self, _row: &HistoryRow) -> Result<()> {
        Ok(())
    }
    /// The running state, with each progress report and at each pass end, for live views
    /// (`crate::live`); nothing by default.
    fn live(&mut self, _view: &LiveView<'_>) {}
}

/// Hands `progress` the history row of the estimator's update, if `nav` made one (its
/// measurement count passed `*measured`) and `progress` wants it. Every host calls this after
/// each navigation sample, so every transport writes the same history.
pub fn observe_update(progress: &mut dyn Progress, pass: u32, accumulated: &SensorErrors, estimator: &Estimator, nav: &NavSample, measured: &mut u64) -> Result<()> {
    if estimator.measurements() > *measured {
        *measured = estimator.measurements();
        if progress.wants_history() {
            progress.history(&HistoryRow::from_estimator(pass, accumulated, estimator, nav))?;
        }
    }
    Ok(())
}

/// No progress reporting.
pub struct Silent;

impl Progress for Silent {
    fn pass_progress(&mut self, _pass: u32, _done: u64) {}
    fn pass_done(&mut self, _pass: u32) {}
}

/// Waits for the next message on `rx`, up to `idle_timeout` in all; it is read in place.
pub fn receive<M: Message, R: Receiver<M> + ?Sized>(rx: &mut R, idle_timeout: Duration) -> Result<Received<R::Guard>> {
    let started = Instant::now();
    loop {
        if let Some(message) = rx.recv(RECEIVE_SLICE)? {
            return Ok(message);
        }
        if started.elapsed() >= idle_timeout {
            bail!("no message on link {:?} for {:?}: the upstream stage is hung", rx.link(), idle_timeout);
        }
    }
}

/// The kind of a received envelope, or an error naming the link.
fn kind_of<T: WirePayload>(message: &Envelope<T>, link: &str) -> Result<MessageKind> {
    let kind = message.kind().with_context(|| format!("on link {link:?}"))?;
    if kind == MessageKind::Error {
        bail!("upstream of link {link:?} failed (error code {})", message.error_code);
    }
    Ok(kind)
}

fn check_sample_order(link: &str, expected: u64, received: u64, pass: u32) -> Result<()> {
    if expected != received {
        bail!("link {link:?}, pass {pass}: sample {received} arrived where {expected} was due");
    }
    Ok(())
}

/// Checks that a batch continues the sample sequence at `expected`; returns the next.
fn check_batch_order<T: Copy + Default>(link: &str, expected: u64, batch: &Batch<T>, seq_of: impl Fn(&T) -> u64, pass: u32) -> Result<u64> {
    let mut next = expected;
    for item in batch.as_slice() {
        check_sample_order(link, next, seq_of(item), pass)?;
        next += 1;
    }
    Ok(next)
}

/// Sends a control message of `kind` (no payload) with `stamps`, built in a loan.
fn send_control<T: WirePayload, S: Sender<Envelope<T>> + ?Sized>(tx: &mut S, kind: MessageKind, stamps: Stamps) -> Result<()> {
    let mut out = tx.loan()?;
    out.set_header(kind, stamps);
    tx.commit(out)?;
    Ok(())
}

/// Publishes a control message (no samples) of the raw link, and a copy to each tap.
fn publish_control<S: Sender<RawBatchMsg> + ?Sized>(tx: &mut S, taps: &mut [&mut dyn CopySender<RawBatchMsg>], kind: MessageKind, stamps: Stamps) -> Result<()> {
    let mut out = tx.loan()?;
    out.payload.clear();
    publish(tx, taps, out, kind, stamps)
}

/// Stamps the loaned `out` as `kind`, hands each tap a copy of it and publishes it.
fn publish<S: Sender<RawBatchMsg> + ?Sized>(
    tx: &mut S,
    taps: &mut [&mut dyn CopySender<RawBatchMsg>],
    mut out: S::Loan,
    kind: MessageKind,
    stamps: Stamps,
) -> Result<()> {
    out.set_header(kind, stamps);
    for tap in taps.iter_mut() {
        tap.send_copy(&out)?;
    }
    tx.commit(out)?;
    Ok(())
}

/// Sends a sample message with `stamps`, its payload written in place by `write`.
fn send_sample<T: WirePayload, S: Sender<Envelope<T>> + ?Sized>(tx: &mut S, stamps: Stamps, write: impl FnOnce(&mut T) -> Result<()>) -> Result<()> {
    let mut out = tx.loan()?;
    out.set_header(MessageKind::Sample, stamps);
    write(&mut out.payload)?;
    tx.commit(out)?;
    Ok(())
}

/// How the source paces its samples.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Pacing {
    /// As fast as the pipeline takes them (batch mode; the links block, never drop).
    AsFastAsPossible,
    /// Sample k of a pass leaves at `k / rate_hz` after the pass started, as a live IMU
    /// would deliver it.
    RealTime { rate_hz: f64 },
    /// Online calibration: the first pass in real time (the live IMU, kept in a buffer as it
    /// arrives), the later passes as fast as the pipeline takes them (read from the buffer).
    Online { rate_hz: f64 },
}

impl Pacing {
    /// The pacing of pass `pass`.
    pub fn for_pass(self, pass: u32) -> Pacing {
        match self {
            Pacing::Online { rate_hz } if pass == 0 => Pacing::RealTime { rate_hz },
            Pacing::Online { .. } => Pacing::AsFastAsPossible,
            other => other,
        }
    }

    fn wait_for(self, pass_start: Instant, index: u64) {
        if let Pacing::RealTime { rate_hz } = self {
            let due = pass_start + Duration::from_secs_f64(index as f64 / rate_hz);
            let now = Instant::now();
            if due > now {
                std::thread::sleep(due - now);
            }
        }
    }
}

/// Where a source's samples come from: the same samples in every pass, streamed one at a
/// time and never held, so a pass over any length of data runs in constant memory.
pub trait SampleSource: Send {
    /// The samples of `pass`, from the first; an error ends the pass (and the run).
    fn pass(&mut self, pass: u32) -> Result<Box<dyn Iterator<Item = Result<ImuSample>> + '_>>;
}

/// The simulator of a config: re-created for every pass from its state before the first
/// sample, so each pass gets the same samples (the noise stream restarts from the seed).
pub struct Simulated {
    simulator: ImuSimulator,
    limit: u64,
}

impl Simulated {
    /// Every pass publishes the first `limit` samples (all of them for `None`).
    pub fn new(simulator: ImuSimulator, limit: Option<u64>) -> Self {
        Simulated { simulator, limit: limit.unwrap_or(u64::MAX) }
    }
}

impl SampleSource for Simulated {
    fn pass(&mut self, _pass: u32) -> Result<Box<dyn Iterator<Item = Result<ImuSample>> + '_>> {
        Ok(Box::new(self.simulator.clone().take(self.limit.try_into().unwrap_or(usize::MAX)).map(Ok)))
    }
}

/// A recording on disk, read again from its start for every pass (block by block for a
/// binary, row by row for a CSV).
pub struct Replayed {
    reader: RecordingReader,
    limit: u64,
}

impl Replayed {
    /// Every pass publishes the first `limit` samples (all of them for `None`).
    pub fn new(reader: RecordingReader, limit: Option<u64>) -> Self {
        Replayed { reader, limit: limit.unwrap_or(u64::MAX) }
    }
}

impl SampleSource for Replayed {
    fn pass(&mut self, _pass: u32) -> Result<Box<dyn Iterator<Item = Result<ImuSample>> + '_>> {
        self.reader.rewind()?;
        let limit = self.limit.try_into().unwrap_or(usize::MAX);
        Ok(Box::new(self.reader.by_ref().take(limit).map(|sample| sample.map_err(anyhow::Error::from))))
    }
}

/// The source: publishes its samples once per pass, and after each pass waits on
/// `verdicts` for the estimator's word: another pass, or the end of the stream.
/// Each message also goes to every tap: the baseline hop (a bare hop with the same
/// payload and wake-up method, measured in the same run to show what the pipeline adds)
/// or the recorder. Taps have links of their own, each with one receiver, so that a
/// late-connecting tap can never make the pipeline's link lose a sample.
pub fn run_source<S: Sender<RawBatchMsg> + ?Sized, V: Receiver<ParameterMsg> + ?Sized>(
    source: &mut dyn SampleSource,
    verdicts: &mut V,
    pacing: Pacing,
    tx: &mut S,
    taps: &mut [&mut dyn CopySender<RawBatchMsg>],
) -> Result<u32> {
    let mut pass = 0;
    loop {
        let pacing = pacing.for_pass(pass);
        let batch_size = if pacing == Pacing::AsFastAsPossible { MAX_BATCH } else { 1 };
        publish_control(tx, taps, MessageKind::StartOfPass, Stamps::new(0, pass))?;
        let pass_start = Instant::now();
        let mut samples = source.pass(pass)?;
        let mut published = 0;
        loop {
            // The samples are read straight into the link's loan; each tap gets a copy.
            let mut out = tx.loan()?;
            out.payload.clear();
            while out.payload.as_slice().len() < batch_size {
                match samples.next() {
                    Some(sample) => out.payload.push(sample?),
                    None => break,
                };
            }
            let Some(first) = out.payload.as_slice().first() else { break };
            let first_seq = first.seq;
            pacing.wait_for(pass_start, published);
            published += out.payload.as_slice().len() as u64;
            publish(tx, taps, out, MessageKind::Sample, Stamps::new(first_seq, pass))?;
        }
        publish_control(tx, taps, MessageKind::EndOfPass, Stamps::new(published, pass))?;
        // The estimator first works through what the links hold.
        let verdict = receive(verdicts, DEFAULT_IDLE_TIMEOUT).context("waiting for the estimator's verdict on the pass")?;
        match kind_of(&verdict, verdicts.link())? {
            MessageKind::EndOfStream => break,
            _ if verdict.payload.pass == pass + 1 => pass += 1,
            _ => bail!("the estimator asked for pass {} after pass {pass}", verdict.payload.pass),
        }
    }
    let passes = pass + 1;
    publish_control(tx, taps, MessageKind::EndOfStream, Stamps::new(0, passes))?;
    // Over iceoryx2 a sender that exits at once can lose what its receiver has not yet
    // taken: wait until each receiver has read the end of stream.
    tx.finish()?;
    for tap in taps.iter_mut() {
        tap.finish()?;
    }
    Ok(passes)
}

/// Stage names of the baseline hop's latency recorder.
pub const BASELINE_STAGES: [&str; 2] = ["imu", "baseline"];

/// The recording tap: keeps the samples of the first pass the source publishes.
pub fn run_recorder<R: Receiver<RawBatchMsg> + ?Sized>(rx: &mut R, idle_timeout: Duration) -> Result<Vec<ImuSample>> {
    let mut samples = Vec::new();
    loop {
        let message = receive(rx, idle_timeout)?;
        match kind_of(&message, rx.link())? {
            MessageKind::Sample if message.stamps.pass == 0 => samples.extend_from_slice(message.payload.as_slice()),
            MessageKind::EndOfStream => return Ok(samples),
            _ => {}
        }
    }
}

/// The baseline hop's latency from its recorder.
pub fn baseline_hop(latency: &LatencyRecorder) -> sinscal::report::LatencySummary {
    let key = format!("hop:{}->{}", BASELINE_STAGES[0], BASELINE_STAGES[1]);
    latency.report().0.remove(&key).unwrap_or_default()
}

/// The baseline receiver: takes every message off its link, does no work, and records
/// the hop latency (the link stamps the arrival).
pub fn run_baseline<R: Receiver<RawBatchMsg> + ?Sized>(rx: &mut R, idle_timeout: Duration) -> Result<LatencyRecorder> {
    let mut latency = LatencyRecorder::new(&BASELINE_STAGES)?;
    loop {
        let message = receive(rx, idle_timeout)?;
        match kind_of(&message, rx.link())? {
            MessageKind::Sample => {
                for _ in message.payload.as_slice() {
                    latency.record(message.stamps());
                }
            }
            MessageKind::EndOfStream => return Ok(latency),
            _ => {}
        }
    }
}

/// The compensator: applies the accumulated parameter set, replaced at each pass start.
pub fn run_compensator<R, P, S>(rx: &mut R, params: &mut P, tx: &mut S, idle_timeout: Duration) -> Result<()>
where
    R: Receiver<RawBatchMsg> + ?Sized,
    P: Receiver<ParameterMsg> + ?Sized,
    S: Sender<CompensatedBatchMsg> + ?Sized,
{
    let mut compensator = Compensator::new(SensorErrors::zero());
    let mut expected_seq = 0;
    loop {
        let message = receive(rx, idle_timeout)?;
        let pass = message.stamps.pass;
        match kind_of(&message, rx.link())? {
            MessageKind::StartOfPass => {
                if pass > 0 {
                    let update = receive(params, idle_timeout).context("waiting for the parameter update")?;
                    kind_of(&update, params.link())?;
                    if update.payload.pass != pass {
                        bail!("parameter update for pass {} arrived at the start of pass {pass}", update.payload.pass);
                    }
                    compensator = Compensator::new(SensorErrors::from_state(&update.payload.state)).with_geometry(ImuGeometry::from_state(&update.payload.geometry));
                }
                expected_seq = 0;
                send_control(tx, MessageKind::StartOfPass, *message.stamps())?;
            }
            MessageKind::Sample => {
                expected_seq = check_batch_order(rx.link(), expected_seq, &message.payload, |s| s.seq, pass)?;
                send_sample(tx, *message.stamps(), |compensated| {
                    compensated.clear();
                    for sample in message.payload.as_slice() {
                        compensated.push(compensator.process(sample));
                    }
                    Ok(())
                })?;
            }
            MessageKind::EndOfPass => send_control(tx, MessageKind::EndOfPass, *message.stamps())?,
            MessageKind::EndOfStream => {
                send_control(tx, MessageKind::EndOfStream, *message.stamps())?;
                tx.finish()?;
                return Ok(());
            }
            MessageKind::Error => unreachable!("kind_of turns errors into Err"),
        }
    }
}

/// The navigator: re-aligns at each pass start, then navigates.
pub fn run_navigator<R, S>(settings: NavigatorSettings, rx: &mut R, tx: &mut S, idle_timeout: Duration) -> Result<()>
where
    R: Receiver<CompensatedBatchMsg> + ?Sized,
    S: Sender<NavBatchMsg> + ?Sized,
{
    let mut navigator = Navigator::new(settings);
    loop {
        let message = receive(rx, idle_timeout)?;
        let pass = message.stamps.pass;
        let stamps = *message.stamps();
        match kind_of(&message, rx.link())? {
            MessageKind::StartOfPass => {
                navigator = Navigator::new(settings);
                send_control(tx, MessageKind::StartOfPass, stamps)?;
            }
            MessageKind::Sample => send_sample(tx, stamps, |navigated| {
                navigated.clear();
                for sample in message.payload.as_slice() {
                    let nav = navigator.process(sample).map_err(|e| anyhow!("pass {pass}, sample {}: {e}", sample.seq))?;
                    navigated.push(nav);
                }
                Ok(())
            })?,
            MessageKind::EndOfPass => send_control(tx, MessageKind::EndOfPass, stamps)?,
            MessageKind::EndOfStream => {
                send_control(tx, MessageKind::EndOfStream, stamps)?;
                tx.finish()?;
                return Ok(());
            }
            MessageKind::Error => unreachable!("kind_of turns errors into Err"),
        }
    }
}

/// What the estimator hands back at the end of the stream.
pub struct EstimatorOutcome {
    pub calibration: Calibration,
    /// Samples per pass.
    pub samples: u64,
    /// Length of one pass's data, s.
    pub data_seconds: f64,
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
    /// The run's result (SPEC section 8) from what the estimator handed back: its samples,
    /// latency series and late count (when `count_late`), the hlog written first when given.
    /// The one place a result is put together, for every transport.
    pub fn into_result(mut self, transport: &str, hlog: Option<&Path>, count_late: bool) -> Result<CalibrationResult> {
        if let Some(path) = hlog {
            write_hlog(path, &mut self.latency)?;
        }
        Ok(CalibrationResult {
            samples: self.samples,
            data_seconds: self.data_seconds,
            transport: transport.into(),
            latency_ns: self.latency.report().0,
            late_samples: count_late.then_some(self.late_samples),
            ..CalibrationResult::from_calibration(&self.calibration).context("no pass ran")?
        })
    }
}

/// Writes the latency histograms as an HdrHistogram interval log to `path`.
pub fn write_hlog(path: &Path, latency: &mut LatencyRecorder) -> Result<()> {
    let mut file = std::fs::File::create(path).with_context(|| format!("cannot create {}", path.display()))?;
    latency.write_interval_log(&mut file)?;
    Ok(())
}

/// Sends `update` on a parameter link (the estimator sends the same update to the
/// compensator and, as its verdict "another pass", to the source).
fn send_update<S: Sender<ParameterMsg> + ?Sized>(tx: &mut S, update: &ParameterUpdate) -> Result<()> {
    send_sample(tx, Stamps::new(0, update.pass), |payload| {
        *payload = *update;
        Ok(())
    })
}

/// How often the estimator reports progress (a supervisor takes silence for a hang).
const PROGRESS_INTERVAL: Duration = Duration::from_millis(500);
/// Samples between looks at the clock for the progress report.
const PROGRESS_CHECK_EVERY: u64 = 128;

/// The estimator: filters each pass, folds it, and sends the accumulated parameter set
/// back for the next pass. Every sample's stamps go into the latency recorder; a sample
/// whose end-to-end latency exceeds `late_threshold` (when given) counts as late.
pub fn run_estimator<R, S, V>(
    mut calibration: Calibration,
    rx: &mut R,
    params: &mut S,
    verdicts: &mut V,
    idle_timeout: Duration,
    late_threshold: Option<Duration>,
    progress: &mut dyn Progress,
) -> Result<EstimatorOutcome>
where
    R: Receiver<NavBatchMsg> + ?Sized,
    S: Sender<ParameterMsg> + ?Sized,
    V: Sender<ParameterMsg> + ?Sized,
{
    let mut latency = LatencyRecorder::new(&STAGES)?;
    let done_slot = Stage::Estimator.leave_slot();
    let published_slot = Stage::Imu.leave_slot();
    let late_threshold_ns = late_threshold.map(|t| t.as_nanos() as u64);
    let mut late_samples = 0;
    let mut late_by_pass = Vec::new();
    let mut pass_ends = Vec::new();
    let mut last_published_ns = 0;
    let mut last_report = Instant::now();
    let mut estimator = calibration.estimator();
    let mut expected_seq = 0;
    let mut measured = 0;
    let mut samples = 0;
    let mut data_seconds = 0.0;
    loop {
        let message = receive(rx, idle_timeout)?;
        let pass = message.stamps.pass;
        match kind_of(&message, rx.link())? {
            MessageKind::StartOfPass => {
                estimator = calibration.estimator();
                expected_seq = 0;
                measured = 0;
                late_by_pass.push(0);
            }
            MessageKind::Sample => {
                let mut stamps = *message.stamps();
                last_published_ns = published_slot.and_then(|slot| stamps.get(slot)).unwrap_or(0);
                for nav in message.payload.as_slice() {
                    check_sample_order(rx.link(), expected_seq, nav.seq, pass)?;
                    expected_seq += 1;
                    estimator.process(nav)?;
                    observe_update(progress, pass, calibration.accumulated(), &estimator, nav, &mut measured)?;
                    data_seconds = nav.time_s;
                    if let Some(slot) = done_slot {
                        stamps.stamp(slot);
                    }
                    latency.record(&stamps);
                    if let (Some(threshold), Some(from), Some(to)) = (late_threshold_ns, published_slot, done_slot) {
                        let late = u64::from(stamps.elapsed_ns(from, to).is_some_and(|ns| ns > threshold));
                        late_samples += late;
                        *late_by_pass.last_mut().context("a sample before the start of its pass")? += late;
                    }
                    if expected_seq % PROGRESS_CHECK_EVERY == 0 && last_report.elapsed() >= PROGRESS_INTERVAL {
                        progress.pass_progress(pass, expected_seq);
                        progress.live(&LiveView::new(pass, expected_seq, data_seconds, &calibration, Some(&estimator), &latency, late_samples));
                        last_report = Instant::now();
                    }
                }
            }
            MessageKind::EndOfPass => {
                samples = expected_seq;
                let finished = std::mem::replace(&mut estimator, calibration.estimator());
                calibration.end_pass(finished.finish())?;
                pass_ends.push(PassEnd { last_sample_published_ns: last_published_ns, folded_ns: sinscal_pipeline::stamps::monotonic_now_ns() });
                progress.pass_done(pass);
                progress.live(&LiveView::new(pass, expected_seq, data_seconds, &calibration, None, &latency, late_samples));
                if calibration.is_done() {
                    send_control(verdicts, MessageKind::EndOfStream, Stamps::new(0, pass + 1))?;
                    verdicts.finish()?;
                } else {
                    let update = ParameterUpdate {
                        pass: pass + 1,
                        state: calibration.accumulated().to_state(),
                        sigma: calibration.last_sigma_state().unwrap_or_default(),
                        geometry: calibration.accumulated_geometry().to_state(),
                        ..ParameterUpdate::default()
                    };
                    send_update(params, &update)?;
                    send_update(verdicts, &update)?;
                }
            }
            MessageKind::EndOfStream => {
                if !calibration.is_done() {
                    bail!("the stream ended after {} passes, before the calibration was done ({} passes)", calibration.passes_done(), calibration.passes());
                }
                return Ok(EstimatorOutcome { calibration, samples, data_seconds, latency, late_samples, late_by_pass, pass_ends });
            }
            MessageKind::Error => unreachable!("kind_of turns errors into Err"),
        }
    }
}
