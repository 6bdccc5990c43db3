//! The receiving end of an iceoryx2 link, and the waker a sender notifies.

use super::*;

/// The receiver's sleeping place: a WaitSet on the link's event listener.
pub(super) struct Waker {
    pub(super) _event: EventService,
    pub(super) listener: Listener<ipc::Service>,
    pub(super) waitset: WaitSet<ipc::Service>,
    pub(super) signal: SignalHandling,
}

impl Waker {
    pub(super) fn new(event: EventService, signal: SignalHandling, link: &str) -> Result<Self, TransportError> {
        let listener = event.listener_builder().create().map_err(|e| TransportError::iceoryx("create listener", link, e))?;
        // The WaitSet's own signal handling stays off: it would consume a signal without
        // saying which; `wait` asks `signal` before and after instead (a signal interrupts
        // the wait).
        let waitset = WaitSetBuilder::new()
            .signal_handling_mode(SignalHandlingMode::Disabled)
            .create::<ipc::Service>()
            .map_err(|e| TransportError::iceoryx("create waitset", link, e))?;
        Ok(Self { _event: event, listener, waitset, signal })
    }

    /// Sleeps until notified, a signal or `timeout`, then consumes the notifications.
    fn wait(&self, timeout: Duration, link: &str) -> Result<(), TransportError> {
        let stop = |signal| TransportError::TerminationRequested { link: link.to_owned(), signal };
        if let Some(signal) = self.signal.termination_requested() {
            return Err(stop(signal));
        }
        let guard = self.waitset.attach_notification(&self.listener).map_err(|e| TransportError::iceoryx("attach listener", link, e))?;
        let result = self.waitset.wait_and_process_once_with_timeout(|_| CallbackProgression::Continue, timeout).map_err(|e| TransportError::iceoryx("wait", link, e))?;
        drop(guard);
        self.listener.try_wait(|_| {}).map_err(|e| TransportError::iceoryx("consume notifications", link, e))?;
        match result {
            // Another signal (SIGCONT after a SIGSTOP, say) only woke the wait early.
            WaitSetRunResult::Interrupt | WaitSetRunResult::TerminationRequest => self.signal.termination_requested().map_or(Ok(()), |signal| Err(stop(signal))),
            WaitSetRunResult::StopRequest | WaitSetRunResult::AllEventsHandled => Ok(()),
        }
    }
}

/// What the receiver learnt about its publisher.
pub(super) enum PeerState {
    /// Alive, or not there yet.
    Fine,
    /// It was there and closed the link.
    Closed,
}

/// Receiving end of an iceoryx2 link.
pub struct IpcReceiver<M: Message + ZeroCopySend + Debug> {
    pub(super) ack: Notifier<ipc::Service>,
    pub(super) link: String,
    pub(super) incoming: IncomingChecker,
    pub(super) options: ReceiverOptions,
    pub(super) signal: SignalHandling,
    pub(super) config: Config,
    pub(super) service: DataService<M>,
    pub(super) subscriber: Subscriber<ipc::Service, M, ()>,
    pub(super) waker: Option<Waker>,
    pub(super) next_liveness_check: Instant,
    pub(super) publisher_seen: bool,
}

impl<M: Message + ZeroCopySend + Debug> Debug for IpcReceiver<M> {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.debug_struct("IpcReceiver").field("link", &self.link).field("peer", &self.options.peer).field("wait", &self.options.wait).finish_non_exhaustive()
    }
}

impl<M: Message + ZeroCopySend + Debug> IpcReceiver<M> {
    /// Checks and stamps `msg`; acknowledges an end of stream to the sender.
    fn accept(&mut self, msg: IpcGuard<M>) -> Result<Received<IpcGuard<M>>, TransportError> {
        let msg = self.incoming.accept(msg)?;
        if msg.is_end_of_stream() {
            self.ack.notify().map_err(|e| TransportError::iceoryx("acknowledge end of stream", &self.link, e))?;
        }
        Ok(msg)
    }

    fn take(&self) -> Result<Option<IpcGuard<M>>, TransportError> {
        self.subscriber.receive().map_err(|e| TransportError::iceoryx("receive", &self.link, e))
    }

    fn check_peer(&mut self) -> Result<PeerState, TransportError> {
        if let Some(signal) = self.signal.termination_requested() {
            return Err(TransportError::TerminationRequested { link: self.link.clone(), signal });
        }
        let mut publishers = Vec::new();
        self.service.dynamic_config().list_publishers(|p| {
            publishers.push(p.node_id);
            CallbackProgression::Continue
        });
        if publishers.is_empty() {
            return Ok(if self.publisher_seen { PeerState::Closed } else { PeerState::Fine });
        }
        self.publisher_seen = true;
        match publishers.into_iter().find_map(|node| death_of(&self.config, node, &self.link, &self.options.peer)) {
            Some(dead) => Err(dead),
            None => Ok(PeerState::Fine),
        }
    }
}

impl<M: Message + ZeroCopySend + Debug> Receiver<M> for IpcReceiver<M> {
    type Guard = IpcGuard<M>;

    fn recv(&mut self, timeout: Duration) -> Result<Option<Received<IpcGuard<M>>>, TransportError> {
        let deadline = deadline_after(timeout);
        loop {
            if let Some(msg) = self.take()? {
                return self.accept(msg).map(Some);
            }
            let left = remaining(deadline);
            if left.is_zero() {
                return Ok(None);
            }
            let now = Instant::now();
            if now >= self.next_liveness_check {
                self.next_liveness_check = instant_after(now, self.options.liveness_interval);
                if let PeerState::Closed = self.check_peer()? {
                    // Whatever it sent before leaving is still readable; only then is it gone.
                    return match self.take()? {
                        Some(msg) => self.accept(msg).map(Some),
                        None => Err(TransportError::PeerGone { link: self.link.clone(), peer: self.options.peer.clone() }),
                    };
                }
            }
            match &self.waker {
                Some(waker) => {
                    let until_check = self.next_liveness_check.saturating_duration_since(now);
                    waker.wait(left.min(until_check), &self.link)?;
                }
                None => core::hint::spin_loop(),
            }
        }
    }

    fn link(&self) -> &str {
        &self.link
    }
}
