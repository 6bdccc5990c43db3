//! The source stage: publishes its samples once per pass, then ends the stream; and where
//! the samples come from ([`SampleSource`]) and how they are paced ([`Pacing`]).

use std::time::{Duration, Instant};

use sinscal::motion::simulator::ImuSimulator;
use sinscal::recording::RecordingReader;
use sinscal::stages::messages::ImuSample;

use crate::protocol::envelope::{kind_of, publish, publish_control};
use crate::protocol::{run_to_end, BoxError, Poll, ProtocolError, Step, DEFAULT_IDLE_TIMEOUT};
use crate::stamps::Stamps;
use crate::topology::Stage;
use crate::transport::{CopySender, Receiver, Sender};
use crate::wire::{MessageKind, ParameterMsg, RawBatchMsg, MAX_BATCH};

/// How the source paces its samples.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Pacing {
    /// As fast as the pipeline takes them (batch mode; the links block, never drop).
    AsFastAsPossible,
    /// Sample k of a pass leaves at `k / rate_hz` after the pass started, as a live IMU
    /// would deliver it.
    RealTime {
        /// Samples per second.
        rate_hz: f64,
    },
    /// Online calibration: the first pass in real time (the live IMU, kept in a buffer as it
    /// arrives), the later passes as fast as the pipeline takes them (read from the buffer).
    Online {
        /// Samples per second of the first pass.
        rate_hz: f64,
    },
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

    /// Samples per message in a pass of this pacing: a full batch as fast as possible, one
    /// sample paced (it leaves the moment it is due).
    pub fn batch_size(self) -> usize {
        if self == Pacing::AsFastAsPossible {
            MAX_BATCH
        } else {
            1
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
/// time. A recording is never held, so a pass over any length of it runs in constant memory;
/// a simulation keeps its samples within [`KEPT_SAMPLES_LIMIT_BYTES`] ([`Simulated`]).
pub trait SampleSource: Send {
    /// Starts pass `pass` from its first sample.
    fn start_pass(&mut self, pass: u32) -> Result<(), BoxError>;
    /// The next sample of the pass; `None` at its end; an error ends the pass (and the run).
    fn next_sample(&mut self) -> Option<Result<ImuSample, BoxError>>;
}

/// The most memory [`Simulated`] spends keeping the first pass's samples for the later passes:
/// 256 MiB, 3.7 million samples (10 hours at 100 Hz; the paper's scheme is 1.16 million,
/// 84 MB). A longer simulation is simulated again in every pass instead, in constant memory.
pub const KEPT_SAMPLES_LIMIT_BYTES: usize = 256 << 20;

/// The simulator of a config. The first pass simulates; its samples are kept and the later
/// passes publish the same samples again from memory, as a lab re-processes its recording
/// (the simulation is most of a pass's work). A simulation too long to keep
/// ([`KEPT_SAMPLES_LIMIT_BYTES`]) is re-created for every pass from its state before the
/// first sample instead, so each pass gets the same samples (the noise stream restarts from
/// the seed) either way.
pub struct Simulated {
    simulator: ImuSimulator,
    limit: u64,
    pass: Option<SimulatedPass>,
    /// The samples of a first pass that ran to its end, once there is one.
    kept: Option<Vec<ImuSample>>,
    /// The samples a pass publishes, when they are few enough to keep (`None`: too many).
    samples_to_keep: Option<usize>,
}

/// Where a pass of [`Simulated`] takes its samples from.
enum SimulatedPass {
    /// Simulating: the simulator, the samples taken so far, and (when they are to be kept)
    /// the samples so far.
    Simulating { simulator: Box<ImuSimulator>, taken: u64, keeping: Option<Vec<ImuSample>> },
    /// Replaying the kept samples: the next one's index.
    Replaying { next: usize },
}

impl Simulated {
    /// Every pass publishes the first `limit` samples (all of them for `None`).
    pub fn new(simulator: ImuSimulator, limit: Option<u64>) -> Self {
        let limit = limit.unwrap_or(u64::MAX);
        let samples = usize::try_from(simulator.sample_count().min(limit)).unwrap_or(usize::MAX);
        let samples_to_keep = (samples <= KEPT_SAMPLES_LIMIT_BYTES / std::mem::size_of::<ImuSample>()).then_some(samples);
        Simulated { simulator, limit, pass: None, kept: None, samples_to_keep }
    }
}

impl SampleSource for Simulated {
    fn start_pass(&mut self, _pass: u32) -> Result<(), BoxError> {
        // Only a pass that ran to its end has left its samples in `kept` (`next_sample`); one
        // that stopped early is simulated again.
        self.pass = Some(match &self.kept {
            Some(_) => SimulatedPass::Replaying { next: 0 },
            None => SimulatedPass::Simulating { simulator: Box::new(self.simulator.clone()), taken: 0, keeping: self.samples_to_keep.map(Vec::with_capacity) },
        });
        Ok(())
    }

    fn next_sample(&mut self) -> Option<Result<ImuSample, BoxError>> {
        match self.pass.as_mut()? {
            SimulatedPass::Replaying { next } => {
                let sample = self.kept.as_ref()?.get(*next).copied()?;
                *next += 1;
                Some(Ok(sample))
            }
            SimulatedPass::Simulating { simulator, taken, keeping } => {
                let sample = if *taken < self.limit { simulator.next() } else { None };
                match (sample, keeping) {
                    (Some(sample), Some(samples)) => samples.push(sample),
                    (None, samples @ Some(_)) => {
                        // The end of the pass: the samples are complete and kept at the next start.
                        self.kept = samples.take();
                    }
                    _ => {}
                }
                *taken += u64::from(sample.is_some());
                sample.map(Ok)
            }
        }
    }
}

/// Samples already in memory (a test's or a bench's, altered or not), the same slice in every pass.
pub struct InMemory<'a> {
    samples: &'a [ImuSample],
    next: usize,
}

impl<'a> InMemory<'a> {
    /// Every pass publishes all of `samples`.
    pub fn new(samples: &'a [ImuSample]) -> Self {
        InMemory { samples, next: 0 }
    }
}

impl SampleSource for InMemory<'_> {
    fn start_pass(&mut self, _pass: u32) -> Result<(), BoxError> {
        self.next = 0;
        Ok(())
    }

    fn next_sample(&mut self) -> Option<Result<ImuSample, BoxError>> {
        let sample = *self.samples.get(self.next)?;
        self.next += 1;
        Some(Ok(sample))
    }
}

/// A recording on disk, read again from its start for every pass (block by block for a
/// binary, row by row for a CSV).
pub struct Replayed {
    reader: RecordingReader,
    limit: u64,
    taken: u64,
}

impl Replayed {
    /// Every pass publishes the first `limit` samples (all of them for `None`).
    pub fn new(reader: RecordingReader, limit: Option<u64>) -> Self {
        Replayed { reader, limit: limit.unwrap_or(u64::MAX), taken: 0 }
    }
}

impl SampleSource for Replayed {
    fn start_pass(&mut self, _pass: u32) -> Result<(), BoxError> {
        self.taken = 0;
        Ok(self.reader.rewind()?)
    }

    fn next_sample(&mut self) -> Option<Result<ImuSample, BoxError>> {
        if self.taken >= self.limit {
            return None;
        }
        self.taken += 1;
        self.reader.next().map(|sample| sample.map_err(BoxError::from))
    }
}

/// Where the source stands.
#[derive(Clone, Copy, Debug)]
enum State {
    /// Pass `pass` is to start.
    Start { pass: u32 },
    /// Publishing pass `pass`: `published` samples so far.
    Samples { pass: u32, pacing: Pacing, started: Instant, published: u64 },
    /// Pass `pass` has ended: the estimator's verdict is due (another pass, or the end).
    PassEnded { pass: u32 },
    /// The stream ended after `passes` passes.
    Done { passes: u32 },
}

/// The source stage: publishes its samples once per pass, and after each pass waits on
/// `verdicts` for the estimator's word: another pass (an update naming it), or the end of
/// the stream. Each message also goes to every tap: the baseline hop (a bare hop with the
/// same payload and wake-up method, measured in the same run to show what the pipeline adds)
/// or the recorder. Taps have links of their own, each with one receiver, so that a
/// late-connecting tap can never make the pipeline's link lose a sample.
pub struct SourceStage<'a, 't, S: Sender<RawBatchMsg> + ?Sized, V: Receiver<ParameterMsg> + ?Sized> {
    source: &'a mut dyn SampleSource,
    verdicts: &'a mut V,
    pacing: Pacing,
    batch: usize,
    tx: &'a mut S,
    taps: &'a mut [&'t mut dyn CopySender<RawBatchMsg>],
    state: State,
}

impl<'a, 't, S: Sender<RawBatchMsg> + ?Sized, V: Receiver<ParameterMsg> + ?Sized> SourceStage<'a, 't, S, V> {
    /// The source of `source`'s samples onto `tx`, paced by `pacing`, for as many passes
    /// as `verdicts` asks.
    pub fn new(source: &'a mut dyn SampleSource, verdicts: &'a mut V, pacing: Pacing, tx: &'a mut S, taps: &'a mut [&'t mut dyn CopySender<RawBatchMsg>]) -> Self {
        SourceStage { source, verdicts, pacing, batch: MAX_BATCH, tx, taps, state: State::Start { pass: 0 } }
    }

    /// At most `samples` samples per message (1 to [`MAX_BATCH`]) where the pacing allows
    /// batches: to measure what a message costs.
    pub fn batch(mut self, samples: usize) -> Self {
        self.batch = samples.clamp(1, MAX_BATCH);
        self
    }

    /// The passes published, once the stream has ended.
    pub fn passes(&self) -> Option<u32> {
        match self.state {
            State::Done { passes } => Some(passes),
            _ => None,
        }
    }

    /// Publishes the next message of pass `pass`: a batch of samples, or its end.
    fn publish_samples(&mut self, pass: u32, pacing: Pacing, started: Instant, published: u64) -> Result<State, ProtocolError> {
        // The samples are read straight into the link's loan; each tap gets a copy.
        let mut out = self.tx.loan()?;
        out.payload.clear();
        while out.payload.as_slice().len() < pacing.batch_size().min(self.batch) {
            match self.source.next_sample() {
                Some(sample) => out.payload.push(sample.map_err(ProtocolError::Source)?),
                None => break,
            };
        }
        let Some(first) = out.payload.as_slice().first() else {
            // The pass is over (the loan goes back unsent).
            drop(out);
            publish_control(self.tx, self.taps, MessageKind::EndOfPass, Stamps::new(published, pass))?;
            return Ok(State::PassEnded { pass });
        };
        let first_seq = first.seq;
        pacing.wait_for(started, published);
        let published = published + out.payload.as_slice().len() as u64;
        publish(self.tx, self.taps, out, MessageKind::Sample, Stamps::new(first_seq, pass))?;
        Ok(State::Samples { pass, pacing, started, published })
    }

    /// Takes the estimator's verdict on pass `pass`, if it is there (the estimator first
    /// works through what the links hold).
    fn take_verdict(&mut self, pass: u32, wait: Duration) -> Result<Option<State>, ProtocolError> {
        let Some(verdict) = self.verdicts.recv(wait)? else { return Ok(None) };
        match kind_of(&verdict, self.verdicts.link())? {
            MessageKind::EndOfStream => {
                let passes = pass + 1;
                publish_control(self.tx, self.taps, MessageKind::EndOfStream, Stamps::new(0, passes))?;
                // Over iceoryx2 a sender that exits at once can lose what its receiver has
                // not yet taken: wait until each receiver has read the end of stream.
                self.tx.finish()?;
                for tap in self.taps.iter_mut() {
                    tap.finish()?;
                }
                Ok(Some(State::Done { passes }))
            }
            _ if verdict.payload.pass == pass + 1 => Ok(Some(State::Start { pass: pass + 1 })),
            _ => Err(ProtocolError::WrongVerdict { link: self.verdicts.link().to_owned(), asked: verdict.payload.pass, pass }),
        }
    }
}

impl<S: Sender<RawBatchMsg> + ?Sized, V: Receiver<ParameterMsg> + ?Sized> Step for SourceStage<'_, '_, S, V> {
    fn name(&self) -> &'static str {
        Stage::Imu.name()
    }

    fn waiting_on(&self) -> &str {
        match self.state {
            State::PassEnded { .. } => self.verdicts.link(),
            _ => self.tx.link(),
        }
    }

    fn poll(&mut self, wait: Duration) -> Result<Poll, ProtocolError> {
        self.state = match self.state {
            State::Start { pass } => {
                publish_control(self.tx, self.taps, MessageKind::StartOfPass, Stamps::new(0, pass))?;
                self.source.start_pass(pass).map_err(ProtocolError::Source)?;
                State::Samples { pass, pacing: self.pacing.for_pass(pass), started: Instant::now(), published: 0 }
            }
            State::Samples { pass, pacing, started, published } => self.publish_samples(pass, pacing, started, published)?,
            State::PassEnded { pass } => match self.take_verdict(pass, wait)? {
                Some(next) => next,
                None => return Ok(Poll::Idle),
            },
            State::Done { .. } => return Ok(Poll::Done),
        };
        Ok(Poll::Busy)
    }
}

/// The source stage run to its end of stream (a host with a thread for it); returns the
/// passes it published.
pub fn run_source<S: Sender<RawBatchMsg> + ?Sized, V: Receiver<ParameterMsg> + ?Sized>(
    source: &mut dyn SampleSource,
    verdicts: &mut V,
    pacing: Pacing,
    tx: &mut S,
    taps: &mut [&mut dyn CopySender<RawBatchMsg>],
) -> Result<u32, ProtocolError> {
    let mut stage = SourceStage::new(source, verdicts, pacing, tx, taps);
    run_to_end(&mut stage, DEFAULT_IDLE_TIMEOUT)?;
    stage.passes().ok_or(ProtocolError::NoPass)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn pass_of(source: &mut Simulated, pass: u32) -> Vec<ImuSample> {
        source.start_pass(pass).unwrap();
        std::iter::from_fn(|| source.next_sample().map(|sample| sample.unwrap())).collect()
    }

    fn simulator() -> ImuSimulator {
        let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../config/short.toml");
        sinscal::config::Config::from_file(&path).unwrap().simulator().unwrap()
    }

    /// Every pass publishes the samples a fresh simulator gives, whether the later passes come
    /// from memory or from the simulator again; a limit holds in every pass.
    #[test]
    fn every_pass_publishes_the_simulators_samples() {
        let fresh: Vec<ImuSample> = simulator().take(5_000).collect();
        let mut kept = Simulated::new(simulator(), Some(5_000));
        assert_eq!(kept.samples_to_keep, Some(5_000));
        let mut simulated_again = Simulated { samples_to_keep: None, ..Simulated::new(simulator(), Some(5_000)) };
        for pass in 0..3 {
            assert_eq!(pass_of(&mut kept, pass), fresh, "kept, pass {pass}");
            assert_eq!(pass_of(&mut simulated_again, pass), fresh, "simulated again, pass {pass}");
        }
        assert!(kept.kept.is_some() && simulated_again.kept.is_none());
    }

    /// A pass that stops before its end keeps nothing: the next pass simulates again, whole.
    #[test]
    fn a_pass_stopped_early_is_simulated_again() {
        let mut source = Simulated::new(simulator(), Some(2_000));
        source.start_pass(0).unwrap();
        for _ in 0..100 {
            source.next_sample().unwrap().unwrap();
        }
        assert_eq!(pass_of(&mut source, 1), simulator().take(2_000).collect::<Vec<_>>());
        assert!(source.kept.is_some());
    }
}
