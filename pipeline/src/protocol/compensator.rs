//! The compensator stage: applies the accumulated parameter set, replaced at each pass start.

use std::time::Duration;

use sinscal::compensator::Compensator;
use sinscal::errors::SensorErrors;
use sinscal::simulator::ImuGeometry;

use crate::protocol::envelope::{check_batch_order, kind_of, send_control, send_sample};
use crate::protocol::{run_to_end, Poll, ProtocolError, Step};
use crate::stamps::Stamps;
use crate::topology::Stage;
use crate::transport::{Receiver, Sender};
use crate::wire::{CompensatedBatchMsg, MessageKind, ParameterMsg, RawBatchMsg};

/// Where the compensator stands.
#[derive(Clone, Copy, Debug)]
enum State {
    /// Taking raw messages.
    Running,
    /// Pass `stamps.pass` started; its parameter update is due before anything else.
    AwaitingUpdate {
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
}

impl<'a, R, P, S> CompensatorStage<'a, R, P, S>
where
    R: Receiver<RawBatchMsg> + ?Sized,
    P: Receiver<ParameterMsg> + ?Sized,
    S: Sender<CompensatedBatchMsg> + ?Sized,
{
    /// The stage before its first message (a perfect IMU's parameters until an update).
    pub fn new(rx: &'a mut R, params: &'a mut P, tx: &'a mut S) -> Self {
        CompensatorStage { rx, params, tx, compensator: Compensator::new(SensorErrors::zero()), expected_seq: 0, state: State::Running }
    }

    /// Takes the update of the pass starting with `stamps`, if it is there.
    fn take_update(&mut self, stamps: Stamps, wait: Duration) -> Result<Poll, ProtocolError> {
        let Some(update) = self.params.recv(wait)? else { return Ok(Poll::Idle) };
        kind_of(&update, self.params.link())?;
        if update.payload.pass != stamps.pass {
            return Err(ProtocolError::WrongUpdate { link: self.params.link().to_owned(), update: update.payload.pass, pass: stamps.pass });
        }
        self.compensator = Compensator::new(SensorErrors::from_state(&update.payload.state)).with_geometry(ImuGeometry::from_state(&update.payload.geometry));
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
            State::AwaitingUpdate { .. } => self.params.link(),
            _ => self.rx.link(),
        }
    }

    fn poll(&mut self, wait: Duration) -> Result<Poll, ProtocolError> {
        match self.state {
            State::Done => return Ok(Poll::Done),
            State::AwaitingUpdate { stamps } => return self.take_update(stamps, wait),
            State::Running => {}
        }
        let Some(message) = self.rx.recv(wait)? else { return Ok(Poll::Idle) };
        let stamps = *message.stamps();
        let pass = message.stamps.pass;
        match kind_of(&message, self.rx.link())? {
            MessageKind::StartOfPass => {
                self.expected_seq = 0;
                if pass > 0 {
                    self.state = State::AwaitingUpdate { stamps };
                    // Usually there already: take it in this poll.
                    return self.take_update(stamps, Duration::ZERO).map(|_| Poll::Busy);
                }
                send_control(self.tx, MessageKind::StartOfPass, stamps)?;
            }
            MessageKind::Sample => {
                self.expected_seq = check_batch_order(self.rx.link(), self.expected_seq, &message.payload, |s| s.seq, pass)?;
                let compensator = &mut self.compensator;
                send_sample(self.tx, stamps, |compensated| {
                    compensated.clear();
                    for sample in message.payload.as_slice() {
                        compensated.push(compensator.process(sample));
                    }
                    Ok(())
                })?;
            }
            MessageKind::EndOfPass => send_control(self.tx, MessageKind::EndOfPass, stamps)?,
            MessageKind::EndOfStream => {
                send_control(self.tx, MessageKind::EndOfStream, stamps)?;
                self.tx.finish()?;
                self.state = State::Done;
            }
            MessageKind::Error => unreachable!("kind_of turns errors into Err"),
        }
        Ok(Poll::Busy)
    }
}

/// The compensator stage run to its end of stream (a host with a thread for it).
pub fn run_compensator<R, P, S>(rx: &mut R, params: &mut P, tx: &mut S, idle_timeout: Duration) -> Result<(), ProtocolError>
where
    R: Receiver<RawBatchMsg> + ?Sized,
    P: Receiver<ParameterMsg> + ?Sized,
    S: Sender<CompensatedBatchMsg> + ?Sized,
{
    run_to_end(&mut CompensatorStage::new(rx, params, tx), idle_timeout)
}
