//! The navigator stage: re-aligns at each pass start, then navigates; it passes a feedback
//! boundary on to the estimator and removes the navigation errors of the correction that
//! follows it (in-band from the compensator, ahead of the next sample).

use std::time::Duration;

use nalgebra::Vector3;
use sinscal::stages::navigator::{Navigator, NavigatorSettings};

use crate::protocol::envelope::{send_control, send_sample};
use crate::protocol::{next_message, run_to_end, Poll, ProtocolError, Step};
use crate::topology::Stage;
use crate::transport::{Receiver, Sender};
use crate::wire::{CompensatedBatchMsg, MessageKind, NavBatchMsg};

/// The navigator stage over its links: compensated in, navigation out.
pub struct NavigatorStage<'a, R: ?Sized, S: ?Sized> {
    settings: NavigatorSettings,
    rx: &'a mut R,
    tx: &'a mut S,
    navigator: Navigator,
    done: bool,
}

impl<'a, R, S> NavigatorStage<'a, R, S>
where
    R: Receiver<CompensatedBatchMsg> + ?Sized,
    S: Sender<NavBatchMsg> + ?Sized,
{
    /// The stage before its first message.
    pub fn new(settings: NavigatorSettings, rx: &'a mut R, tx: &'a mut S) -> Self {
        NavigatorStage { settings, rx, tx, navigator: Navigator::new(settings), done: false }
    }
}

impl<R, S> Step for NavigatorStage<'_, R, S>
where
    R: Receiver<CompensatedBatchMsg> + ?Sized,
    S: Sender<NavBatchMsg> + ?Sized,
{
    fn name(&self) -> &'static str {
        Stage::Navigator.name()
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
        let stamps = *message.stamps();
        match kind {
            MessageKind::StartOfPass => {
                self.navigator = Navigator::new(self.settings);
                send_control(self.tx, MessageKind::StartOfPass, stamps)?;
            }
            MessageKind::Sample => {
                let navigator = &mut self.navigator;
                send_sample(self.tx, stamps, |navigated| {
                    navigated.clear();
                    for sample in message.payload.as_slice() {
                        let nav = navigator.process(sample).map_err(|error| ProtocolError::Navigation { pass, seq: sample.seq, error })?;
                        navigated.push(nav);
                    }
                    Ok(())
                })?
            }
            MessageKind::EndOfPass => send_control(self.tx, MessageKind::EndOfPass, stamps)?,
            MessageKind::Boundary => send_control(self.tx, MessageKind::Boundary, stamps)?,
            MessageKind::Correction => {
                for correction in message.payload.as_slice() {
                    self.navigator.correct(&Vector3::from(correction.dtheta_rad), &Vector3::from(correction.dvel_m_per_s));
                }
            }
            MessageKind::EndOfStream => {
                send_control(self.tx, MessageKind::EndOfStream, stamps)?;
                self.tx.finish()?;
                self.done = true;
            }
            MessageKind::Error => unreachable!("next_message turns errors into Err"),
        }
        Ok(Poll::Busy)
    }
}

/// The navigator stage run to its end of stream (a host with a thread for it).
pub fn run_navigator<R, S>(settings: NavigatorSettings, rx: &mut R, tx: &mut S, idle_timeout: Duration) -> Result<(), ProtocolError>
where
    R: Receiver<CompensatedBatchMsg> + ?Sized,
    S: Sender<NavBatchMsg> + ?Sized,
{
    run_to_end(&mut NavigatorStage::new(settings, rx, tx), idle_timeout)
}
