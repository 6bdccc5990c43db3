//! The compensator stage: applies the accumulated parameter set, replaced at each pass start
//! and, with a closed-loop feedback, at each of the first pass's feedback instants: before the
//! first sample at or after one it sends what it compensated so far and a
//! [`MessageKind::Boundary`], waits for the estimator's [`MessageKind::Correction`] (the
//! estimator has filtered every sample before the boundary by then), applies its parameter
//! set and hands its navigation correction to the navigator in-band, ahead of that sample.

use std::time::Duration;

use sinscal::calibration::feedback::feedback_reached;
use sinscal::calibration::Calibration;
use sinscal::model::errors::SensorErrors;
use sinscal::model::geometry::ImuGeometry;
use sinscal::stages::compensator::Compensator;
use sinscal::stages::messages::ImuSample;

use crate::protocol::envelope::{check_batch_order, send_control, send_payload, send_sample};
use crate::protocol::{next_message, run_to_end, Poll, ProtocolError, Step};
use crate::stamps::Stamps;
use crate::topology::Stage;
use crate::transport::{Receiver, Sender};
use crate::wire::{Batch, CompensatedBatchMsg, MessageKind, ParameterMsg, RawBatchMsg, FEEDBACK_NAVIGATION, FEEDBACK_PARAMETERS};

/// When the compensator closes the loop: in stream pass `pass`, the first filter pass (1
/// when a gyro-bias pre-calibration runs in stream pass 0, else 0), before the first sample
/// at or after each of the data times `times_s` (none: open loop).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct FeedbackPlan {
    /// The stream pass that closes the loop.
    pub pass: u32,
    /// Its feedback instants, data times, s.
    pub times_s: Vec<f64>,
}

impl FeedbackPlan {
    /// The plan of the calibration the estimator runs, before its first pass
    /// ([`Calibration::feedback_due_s`], [`Calibration::needs_precalibration`]).
    pub fn of(calibration: &Calibration) -> Self {
        FeedbackPlan { pass: u32::from(calibration.needs_precalibration()), times_s: calibration.feedback_due_s().to_vec() }
    }
}

/// Where the compensator stands.
#[derive(Clone, Copy, Debug)]
enum State {
    /// Taking raw messages.
    Running,
    /// Pass `stamps.pass` started; its parameter update is due before anything else.
    AwaitingUpdate {
        stamps: Stamps,
    },
    /// A feedback is due before sample `next` of the raw batch `pending` (stamped `stamps`):
    /// the estimator's correction is due before anything else.
    AwaitingCorrection {
        stamps: Stamps,
    },
    Done,
}

/// The compensator stage over its links: raw in, parameter updates in, compensated out.
pub struct CompensatorStage<'a, R: ?Sized, P: ?Sized, S: ?Sized> {
    rx: &'a mut R,
    params: &'a mut P,
    tx: &'a mut S,
    compensator: Compensator,
    expected_seq: u64,
    state: State,
    /// The stream pass that closes the loop, and its feedback instants (data times, s).
    feedback_pass: u32,
    feedback_s: Vec<f64>,
    /// The next feedback instant due this pass.
    due: usize,
    /// The raw batch being worked through around a feedback, from sample `next` on.
    pending: Batch<ImuSample>,
    next: usize,
}

impl<'a, R, P, S> CompensatorStage<'a, R, P, S>
where
    R: Receiver<RawBatchMsg> + ?Sized,
    P: Receiver<ParameterMsg> + ?Sized,
    S: Sender<CompensatedBatchMsg> + ?Sized,
{
    /// The stage before its first message (a perfect IMU's parameters until an update).
    pub fn new(rx: &'a mut R, params: &'a mut P, tx: &'a mut S) -> Self {
        CompensatorStage {
            rx,
            params,
            tx,
            compensator: Compensator::new(SensorErrors::zero()),
            expected_seq: 0,
            state: State::Running,
            feedback_pass: 0,
            feedback_s: Vec::new(),
            due: 0,
            pending: Batch::default(),
            next: 0,
        }
    }

    /// The same stage, closing the loop as `feedback` says ([`FeedbackPlan::of`] the
    /// estimator's calibration).
    pub fn with_feedback(self, feedback: FeedbackPlan) -> Self {
        CompensatorStage { feedback_pass: feedback.pass, feedback_s: feedback.times_s, ..self }
    }

    /// True when the next feedback instant of this pass falls before one of `samples`.
    fn feedback_due_in(&self, samples: &[ImuSample]) -> bool {
        self.feedback_s.get(self.due).is_some_and(|&time_s| samples.iter().any(|sample| feedback_reached(sample, time_s)))
    }

    /// Compensates `pending` from sample `next` up to the next feedback due (sending them as
    /// one message), then, if one is due, sends the boundary and waits for the correction.
    fn work_pending(&mut self, stamps: Stamps) -> Result<Poll, ProtocolError> {
        let samples = self.pending.as_slice();
        let start = self.next;
        let due_s = self.feedback_s.get(self.due).copied();
        let end = start + samples[start..].iter().take_while(|sample| due_s.is_none_or(|time_s| !feedback_reached(sample, time_s))).count();
        if end > start {
            send_compensated(self.tx, &mut self.compensator, Stamps { seq: samples[start].seq, ..stamps }, &samples[start..end])?;
        }
        self.next = end;
        self.state = if end < samples.len() {
            send_control(self.tx, MessageKind::Boundary, Stamps { seq: samples[end].seq, ..stamps })?;
            State::AwaitingCorrection { stamps }
        } else {
            State::Running
        };
        Ok(Poll::Busy)
    }

    /// Takes the estimator's correction at the feedback due, if it is there, and goes on
    /// with the pending batch.
    fn take_correction(&mut self, stamps: Stamps, wait: Duration) -> Result<Poll, ProtocolError> {
        let Some((message, kind)) = next_message(self.params, wait)? else { return Ok(Poll::Idle) };
        let correction = message.payload;
        drop(message);
        if kind != MessageKind::Correction || correction.pass != stamps.pass {
            return Err(ProtocolError::Unexpected {
                link: self.params.link().to_owned(),
                what: format!("a {kind:?} of pass {} where the correction of pass {} was due", correction.pass, stamps.pass),
            });
        }
        if correction.feedback & FEEDBACK_PARAMETERS != 0 {
            self.compensator.set_errors(SensorErrors::from_state(&correction.state));
        }
        if correction.feedback & FEEDBACK_NAVIGATION != 0 {
            send_payload(self.tx, MessageKind::Correction, stamps, |batch| {
                batch.clear();
                let [p0, p1, p2, v0, v1, v2] = correction.navigation;
                batch.push(ImuSample { dtheta_rad: [p0, p1, p2], dvel_m_per_s: [v0, v1, v2], ..ImuSample::default() });
                Ok(())
            })?;
        }
        self.due += 1;
        self.work_pending(stamps)
    }

    /// Takes the update of the pass starting with `stamps`, if it is there.
    fn take_update(&mut self, stamps: Stamps, wait: Duration) -> Result<Poll, ProtocolError> {
        let Some((update, _)) = next_message(self.params, wait)? else { return Ok(Poll::Idle) };
        if update.payload.pass != stamps.pass {
            return Err(ProtocolError::WrongUpdate { link: self.params.link().to_owned(), update: update.payload.pass, pass: stamps.pass });
        }
        let u = &update.payload;
        self.compensator = Compensator::new(SensorErrors::from_state(&u.state))
            .with_geometry(ImuGeometry::from_state(&u.geometry))
            .with_linear_thermal(u.thermal_reference_c, &u.thermal);
        send_control(self.tx, MessageKind::StartOfPass, stamps)?;
        self.state = State::Running;
        Ok(Poll::Busy)
    }
}

impl<R, P, S> Step for CompensatorStage<'_, R, P, S>
where
    R: Receiver<RawBatchMsg> + ?Sized,
    P: Receiver<ParameterMsg> + ?Sized,
    S: Sender<CompensatedBatchMsg> + ?Sized,
{
    fn name(&self) -> &'static str {
        Stage::Compensator.name()
    }

    fn waiting_on(&self) -> &str {
        match self.state {
            State::AwaitingUpdate { .. } | State::AwaitingCorrection { .. } => self.params.link(),
            _ => self.rx.link(),
        }
    }

    fn poll(&mut self, wait: Duration) -> Result<Poll, ProtocolError> {
        match self.state {
            State::Done => return Ok(Poll::Done),
            State::AwaitingUpdate { stamps } => return self.take_update(stamps, wait),
            State::AwaitingCorrection { stamps } => return self.take_correction(stamps, wait),
            State::Running => {}
        }
        let Some((message, kind)) = next_message(self.rx, wait)? else { return Ok(Poll::Idle) };
        let stamps = *message.stamps();
        let pass = message.stamps.pass;
        match kind {
            MessageKind::StartOfPass => {
                self.expected_seq = 0;
                // Only the first filter pass closes the loop (`Calibration::closes_loop`).
                self.due = if pass == self.feedback_pass { 0 } else { self.feedback_s.len() };
                if pass > 0 {
                    self.state = State::AwaitingUpdate { stamps };
                    // Usually there already: take it in this poll.
                    return self.take_update(stamps, Duration::ZERO).map(|_| Poll::Busy);
                }
                send_control(self.tx, MessageKind::StartOfPass, stamps)?;
            }
            MessageKind::Sample => {
                self.expected_seq = check_batch_order(self.rx.link(), self.expected_seq, &message.payload, |s| s.seq, pass)?;
                // Only a batch that a feedback instant falls in is copied and split.
                if self.feedback_due_in(message.payload.as_slice()) {
                    self.pending = message.payload;
                    self.next = 0;
                    drop(message);
                    return self.work_pending(stamps);
                }
                send_compensated(self.tx, &mut self.compensator, stamps, message.payload.as_slice())?;
            }
            MessageKind::EndOfPass => send_control(self.tx, MessageKind::EndOfPass, stamps)?,
            MessageKind::EndOfStream => {
                send_control(self.tx, MessageKind::EndOfStream, stamps)?;
                self.tx.finish()?;
                self.state = State::Done;
            }
            MessageKind::Error => unreachable!("next_message turns errors into Err"),
            kind @ (MessageKind::Boundary | MessageKind::Correction) => {
                return Err(ProtocolError::Unexpected { link: self.rx.link().to_owned(), what: format!("a {kind:?} on the raw link") })
            }
        }
        Ok(Poll::Busy)
    }
}

/// Compensates `samples` into one message on `tx`, stamped `stamps`.
fn send_compensated<S: Sender<CompensatedBatchMsg> + ?Sized>(
    tx: &mut S,
    compensator: &mut Compensator,
    stamps: Stamps,
    samples: &[ImuSample],
) -> Result<(), ProtocolError> {
    send_sample(tx, stamps, |compensated| {
        compensated.clear();
        for sample in samples {
            compensated.push(compensator.process(sample));
        }
        Ok(())
    })
}

/// The compensator stage run to its end of stream (a host with a thread for it).
/// `feedback`: when it closes the loop ([`CompensatorStage::with_feedback`]).
pub fn run_compensator<R, P, S>(rx: &mut R, params: &mut P, tx: &mut S, feedback: FeedbackPlan, idle_timeout: Duration) -> Result<(), ProtocolError>
where
    R: Receiver<RawBatchMsg> + ?Sized,
    P: Receiver<ParameterMsg> + ?Sized,
    S: Sender<CompensatedBatchMsg> + ?Sized,
{
    run_to_end(&mut CompensatorStage::new(rx, params, tx).with_feedback(feedback), idle_timeout)
}
