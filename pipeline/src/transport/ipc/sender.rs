//! The sending end of an iceoryx2 link, and when a blocked sender gives up.

use super::*;

/// Decides when a sender that cannot deliver gives up: stall timeout, dead receiver,
/// termination request. Used by the backpressure handler (receiver buffer full) and by
/// [`IpcSender::send`] (receiver registered but not yet connected).
pub(super) struct StallWatch<M: Message + ZeroCopySend + Debug> {
    pub(super) link: String,
    pub(super) peer: String,
    pub(super) stall_timeout: Option<Duration>,
    pub(super) liveness_interval: Duration,
    pub(super) signal: SignalHandling,
    pub(super) config: Config,
    /// An own handle to the link's service, to map subscribers to their nodes.
    pub(super) service: DataService<M>,
    /// Blocked time at which to check the receivers next.
    pub(super) next_check: Cell<Duration>,
}

impl<M: Message + ZeroCopySend + Debug> StallWatch<M> {
    /// Call when a new blocking episode starts.
    pub(super) fn restart(&self) {
        self.next_check.set(self.liveness_interval);
    }

    /// Why to give up after being blocked for `blocked`, if there is a reason: the receiver
    /// `receiver` (or, for `None`, any receiver) died, the stall timeout passed, or
    /// termination was requested. Looks at the receivers only once per liveness interval.
    pub(super) fn check(&self, blocked: Duration, receiver: Option<u128>) -> Option<TransportError> {
        if self.stall_timeout.is_some_and(|t| blocked >= t) {
            return Some(TransportError::PeerStalled { link: self.link.clone(), peer: self.peer.clone(), waited: blocked });
        }
        if blocked < self.next_check.get() {
            return None;
        }
        self.next_check.set(blocked + self.liveness_interval);
        if let Some(dead) = self.dead_receiver(receiver) {
            return Some(dead);
        }
        self.signal.termination_requested().map(|signal| TransportError::TerminationRequested { link: self.link.clone(), signal })
    }

    fn dead_receiver(&self, receiver: Option<u128>) -> Option<TransportError> {
        let mut nodes = Vec::new();
        self.service.dynamic_config().list_subscribers(|s| {
            if receiver.is_none_or(|id| id == s.subscriber_id.value()) {
                nodes.push(s.node_id);
            }
            CallbackProgression::Continue
        });
        nodes.into_iter().find_map(|node| death_of(&self.config, node, &self.link, &self.peer))
    }
}

/// Sending end of an iceoryx2 link.
pub struct IpcSender<M: Message + ZeroCopySend + Debug> {
    pub(super) acks: Listener<ipc::Service>,
    pub(super) link: String,
    pub(super) out: OutgoingStamper,
    pub(super) watch: StallWatch<M>,
    pub(super) options: SenderOptions,
    pub(super) signal: SignalHandling,
    pub(super) service: DataService<M>,
    pub(super) publisher: Publisher<ipc::Service, M, ()>,
    pub(super) notifier: Notifier<ipc::Service>,
    pub(super) failure: Arc<Mutex<Option<TransportError>>>,
    pub(super) connected: bool,
    /// Messages delivered before which "reached nobody" can mean "not connected yet": the
    /// largest buffer a receiver of the link can have.
    pub(super) resend_window: u64,
}

impl<M: Message + ZeroCopySend + Debug> Debug for IpcSender<M> {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.debug_struct("IpcSender").field("link", &self.link).field("peer", &self.options.peer).field("connected", &self.connected).finish_non_exhaustive()
    }
}

impl<M: Message + ZeroCopySend + Debug> IpcSender<M> {
    /// The readiness handshake: waits until the expected number of receivers is connected.
    /// [`Sender::send`] does this on first use; call it earlier to fail fast or to know the
    /// pipeline is up.
    pub fn wait_connected(&mut self) -> Result<(), TransportError> {
        let start = Instant::now();
        let expected = self.options.expected_receivers;
        loop {
            let connected = self.receiver_count();
            if connected >= expected {
                self.publisher.update_connections().map_err(|e| TransportError::iceoryx("connect publisher", &self.link, e))?;
                self.connected = true;
                return Ok(());
            }
            let waited = start.elapsed();
            if waited >= self.options.connect_timeout {
                return Err(TransportError::NotConnected { link: self.link.clone(), peer: self.options.peer.clone(), expected, connected, waited });
            }
            if let Some(signal) = self.signal.termination_requested() {
                return Err(TransportError::TerminationRequested { link: self.link.clone(), signal });
            }
            std::thread::sleep(HANDSHAKE_POLL);
        }
    }

    /// Subscribers currently registered on the link (dead ones until they are removed).
    pub fn receiver_count(&self) -> usize {
        self.service.dynamic_config().number_of_subscribers()
    }

    fn failure_or(&self, error: SendError) -> TransportError {
        self.failure.lock().unwrap_or_else(PoisonError::into_inner).take().unwrap_or_else(|| TransportError::iceoryx("send", &self.link, error))
    }
}

impl<M: Message + ZeroCopySend + Debug> IpcSender<M> {
    /// Waits, after a message reached no receiver, until a resend may reach it (`Ok`), or
    /// fails: a receiver left ([`TransportError::PeerGone`]), died, stalled, or termination
    /// was requested. `blocked_since` spans the attempts for one message.
    fn wait_to_resend(&self, delivered: usize, blocked_since: &mut Option<Instant>) -> Result<(), TransportError> {
        let expected = self.options.expected_receivers;
        if delivered > 0 || self.receiver_count() < expected {
            return Err(TransportError::PeerGone { link: self.link.clone(), peer: self.options.peer.clone() });
        }
        let since = *blocked_since.get_or_insert_with(|| {
            self.watch.restart();
            Instant::now()
        });
        if let Some(why) = self.watch.check(since.elapsed(), None) {
            return Err(why);
        }
        std::thread::sleep(HANDSHAKE_POLL);
        Ok(())
    }
}

impl<M: Message + ZeroCopySend + Debug> Sender<M> for IpcSender<M> {
    type Loan = IpcLoan<M>;

    fn loan(&mut self) -> Result<IpcLoan<M>, TransportError> {
        let sample = self.publisher.loan_uninit().map_err(|e| TransportError::iceoryx("loan", &self.link, e))?;
        // SAFETY: the sample is a chunk of this publisher's shared-memory data segment, which
        // the OS zero-filled when it was mapped and in which only this publisher writes, and
        // only messages of type `M`: its bytes are zeros or an earlier `M`, all initialized.
        // `M` is an `Envelope` of a `WirePayload`, whose contract is that every bit pattern
        // is a value (plain integers and floats; the kind is a `u32` checked on receipt).
        // The trait's contract tells the caller the content is unspecified.
        Ok(unsafe { sample.assume_init() })
    }

    /// Publishes the loaned sample in place. Delivered to no receiver although the expected
    /// ones are registered means a receiver has not opened the link yet and its buffer is
    /// full: within the resend window the message is offered again in a new sample (it
    /// reached nobody, so this cannot duplicate it) until the receiver connects, dies, or
    /// the stall timeout passes.
    fn commit(&mut self, mut loan: IpcLoan<M>) -> Result<(), TransportError> {
        if !self.connected {
            self.wait_connected()?;
        }
        self.out.prepare(loan.payload_mut());
        let resend = (self.out.committed() <= self.resend_window).then(|| *loan.payload());
        let expected = self.options.expected_receivers;
        let mut blocked_since: Option<Instant> = None;
        let mut delivered = loan.send().map_err(|e| self.failure_or(e))?;
        while delivered < expected {
            self.wait_to_resend(delivered, &mut blocked_since)?;
            if let Some(msg) = resend {
                let sample = self.publisher.loan_uninit().map_err(|e| TransportError::iceoryx("loan", &self.link, e))?;
                delivered = sample.write_payload(msg).send().map_err(|e| self.failure_or(e))?;
            }
        }
        self.out.commit();
        self.notifier.notify().map_err(|e| TransportError::iceoryx("notify", &self.link, e))?;
        Ok(())
    }

    /// Waits until every expected receiver has acknowledged the end of stream or left the
    /// link, at most [`SenderOptions::linger`]; see the module docs.
    fn finish(&mut self) -> Result<(), TransportError> {
        let start = Instant::now();
        let mut acknowledged = 0u64;
        self.watch.restart();
        loop {
            self.acks
                .timed_wait(|activation| acknowledged += activation.count, HANDSHAKE_POLL)
                .map_err(|e| TransportError::iceoryx("wait for acknowledgement", &self.link, e))?;
            let expected = self.options.expected_receivers as u64;
            if acknowledged >= expected || self.receiver_count() == 0 {
                return Ok(());
            }
            let waited = start.elapsed();
            if waited >= self.options.linger {
                return Err(TransportError::NotDrained { link: self.link.clone(), peer: self.options.peer.clone(), waited });
            }
            match self.watch.check(waited, None) {
                Some(TransportError::PeerStalled { .. }) | None => {}
                Some(why) => return Err(why),
            }
        }
    }

    fn link(&self) -> &str {
        &self.link
    }
}
