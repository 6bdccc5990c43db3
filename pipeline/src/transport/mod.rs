//! One interface for moving messages between stages, whatever carries them.
//!
//! A stage host holds a [`Sender`] for each output link and a [`Receiver`] for each input
//! link and does not know whether they are
//!
//! - [`ipc`]: iceoryx2 shared-memory publish-subscribe between processes,
//! - [`threads`]: crossbeam bounded channels between threads of one process, or
//! - [`local`]: a plain queue for the single-threaded in-process loop.
//!
//! All three give the same guarantees: **lossless** (a full link blocks the sender, bounded
//! by a stall timeout, instead of dropping), **ordered**, and **checked**: the sending end
//! numbers its messages per link ([`Message::link_seq`]) and the receiving end reports a gap
//! or a reorder as [`TransportError::SequenceGap`] / [`TransportError::SequenceReorder`],
//! never silently. Each end can also stamp a time stamp slot as the message leaves or
//! arrives ([`SenderOptions::stamp`], [`ReceiverOptions::stamp`]), which is how hop
//! latencies are measured.
//!
//! # Zero copy: loan, write in place, commit; read in place
//!
//! A producer [`Sender::loan`]s a message slot, writes the message into it and
//! [`Sender::commit`]s it; a consumer gets a [`Received`] guard that reads the message where
//! it lies and gives the slot back when dropped. A stage holds its input guard while it
//! computes its output straight into its own loan. What a slot is, and so what a message
//! costs in copies by design:
//!
//! | transport | slot | copies on send | copies on receive |
//! |---|---|---|---|
//! | [`ipc`] | an iceoryx2 sample in the link's shared-memory segment | 0 | 0 |
//! | [`threads`] | a pooled `Box`; the channel moves the pointer, the receiver's guard sends the box back | 0 | 0 |
//! | [`local`] | a pooled `Box`, as for threads | 0 | 0 |
//!
//! Two small exceptions, both by design: the receiving end keeps the 80-byte [`Stamps`]
//! block of each message apart to add its arrival stamp (an iceoryx2 subscriber's view of
//! shared memory is read-only), so read the stamps with [`Received::stamps`]; and an
//! iceoryx2 sender keeps a copy of each of the first messages on a link, as many as the
//! receiver's buffer holds, to offer it again if iceoryx2 reports that it reached nobody
//! (see [`ipc`], readiness). [`Sender::send`] is the one-copy convenience for a message built
//! elsewhere (tests, taps: [`CopySender`]).
//!
//! ```
//! use std::time::Duration;
//! use sinscal_pipeline::stamps::{StampSlot, Stamps};
//! use sinscal_pipeline::transport::{threads, Receiver, ReceiverOptions, Sender, SenderOptions};
//! use sinscal::stages::messages::ImuSample;
//! use sinscal_pipeline::wire::{MessageKind, RawImuMsg};
//!
//! let (mut tx, mut rx) = threads::channel::<RawImuMsg>(
//!     "raw",
//!     16,
//!     SenderOptions::new().peer("compensator").stamp(StampSlot::leave(0)),
//!     ReceiverOptions::new().peer("imu").stamp(StampSlot::enter(1)),
//! );
//! let mut loan = tx.loan()?;
//! loan.set_header(MessageKind::Sample, Stamps::new(0, 0));
//! loan.payload = ImuSample::default();
//! tx.commit(loan)?;
//! let got = rx.recv(Duration::from_secs(1))?.expect("a message");
//! assert_eq!(got.link_seq, 0);
//! assert!(got.stamps().elapsed_ns(StampSlot::leave(0).unwrap(), StampSlot::enter(1).unwrap()).is_some());
//! # Ok::<(), sinscal_pipeline::error::TransportError>(())
//! ```

use core::fmt::Debug;
use core::ops::{Deref, DerefMut};
use std::time::{Duration, Instant};

use crate::error::TransportError;
use crate::stamps::{StampSlot, Stamps};
use crate::wire::{Envelope, WirePayload};

pub mod ipc;
pub mod local;
pub mod threads;

/// How long a sender waits for room on a full link, by default, before it reports the
/// consumer as stalled.
pub const DEFAULT_STALL_TIMEOUT: Duration = Duration::from_secs(30);

/// How long a sender waits for its receivers to connect, by default.
pub const DEFAULT_CONNECT_TIMEOUT: Duration = Duration::from_secs(10);

/// How often a blocked end checks whether its peer is still alive, by default.
pub const DEFAULT_LIVENESS_INTERVAL: Duration = Duration::from_millis(50);

/// How long [`Sender::finish`] waits for the receivers, by default.
pub const DEFAULT_LINGER: Duration = Duration::from_secs(10);

/// Peer name used in errors when none was configured.
pub const UNNAMED_PEER: &str = "<unnamed peer>";

/// What the transport needs from a message: a per-link sequence number and time stamps.
/// `Default` is the value of a slot a pooled transport allocates before it has one to reuse.
pub trait Message: Copy + Default + Send + 'static {
    /// The per-link sequence number the sending transport wrote.
    fn link_seq(&self) -> u64;
    /// Sets the per-link sequence number (the sending transport does this).
    fn set_link_seq(&mut self, seq: u64);
    /// The message's time stamps.
    fn stamps(&self) -> &Stamps;
    /// The message's time stamps, to write.
    fn stamps_mut(&mut self) -> &mut Stamps;
    /// True for the last message of a stream; a receiver acknowledges it so that the
    /// sender's [`Sender::finish`] can return (iceoryx2). Default: never.
    fn is_end_of_stream(&self) -> bool {
        false
    }
}

impl<T: WirePayload> Message for Envelope<T> {
    fn link_seq(&self) -> u64 {
        self.link_seq
    }
    fn set_link_seq(&mut self, seq: u64) {
        self.link_seq = seq;
    }
    fn stamps(&self) -> &Stamps {
        &self.stamps
    }
    fn stamps_mut(&mut self) -> &mut Stamps {
        &mut self.stamps
    }
    fn is_end_of_stream(&self) -> bool {
        self.kind() == Ok(crate::wire::MessageKind::EndOfStream)
    }
}

/// The sending end of a link.
pub trait Sender<T: Message> {
    /// A message slot owned by the link, written in place through `DerefMut`.
    type Loan: DerefMut<Target = T>;

    /// Lends the next message slot. Its content is unspecified (an earlier message of the
    /// link, or zeros): write every field the receiver reads; the transport writes the link
    /// sequence number and the leave stamp on [`Sender::commit`]. Dropping a loan without
    /// committing it gives the slot back unsent.
    fn loan(&mut self) -> Result<Self::Loan, TransportError>;

    /// Publishes `loan`, numbered with the next link sequence number and stamped if
    /// configured. Blocks while the link is full (lossless), up to the stall timeout.
    fn commit(&mut self, loan: Self::Loan) -> Result<(), TransportError>;

    /// Sends a copy of `msg` (one copy, into a loan): for a message not built in place.
    fn send(&mut self, msg: &T) -> Result<(), TransportError> {
        let mut loan = self.loan()?;
        *loan = *msg;
        self.commit(loan)
    }

    /// Call after the last message of a stream (before dropping the sender): returns once
    /// no receiver can lose what was sent. A no-op where dropping the sender loses nothing
    /// (crossbeam, local); for iceoryx2 it waits until each receiver has read the end of
    /// stream ([`Message::is_end_of_stream`]) or left the link.
    fn finish(&mut self) -> Result<(), TransportError> {
        Ok(())
    }

    /// The link's name.
    fn link(&self) -> &str;
}

/// A sender as a trait object, sending copies: for the source's taps (baseline hop,
/// recorder), which each get a copy of the message the source writes into its own loan.
pub trait CopySender<T> {
    /// [`Sender::send`].
    fn send_copy(&mut self, msg: &T) -> Result<(), TransportError>;
    /// [`Sender::finish`].
    fn finish(&mut self) -> Result<(), TransportError>;
}

impl<T: Message, S: Sender<T>> CopySender<T> for S {
    fn send_copy(&mut self, msg: &T) -> Result<(), TransportError> {
        self.send(msg)
    }
    fn finish(&mut self) -> Result<(), TransportError> {
        Sender::finish(self)
    }
}

/// The receiving end of a link.
pub trait Receiver<T: Message> {
    /// Holds a received message where the transport put it; dropping it frees the slot.
    type Guard: Deref<Target = T>;

    /// The next message, waiting up to `timeout` for one; `Ok(None)` when none arrived in
    /// time. The message's link sequence number has been checked for continuity.
    fn recv(&mut self, timeout: Duration) -> Result<Option<Received<Self::Guard>>, TransportError>;

    /// The next message if one is already there.
    fn try_recv(&mut self) -> Result<Option<Received<Self::Guard>>, TransportError> {
        self.recv(Duration::ZERO)
    }

    /// The link's name.
    fn link(&self) -> &str;
}

/// A received message, read in place (`Deref`), with its time stamps beside it: the
/// message's own plus the receiving end's arrival stamp. Read the stamps with
/// [`Received::stamps`], not through the message, which lacks the arrival stamp.
pub struct Received<G> {
    guard: G,
    stamps: Stamps,
}

impl<T: Message, G: Deref<Target = T>> Received<G> {
    /// The message's stamps with the arrival stamp.
    pub fn stamps(&self) -> &Stamps {
        &self.stamps
    }
}

impl<T: Message, G: Deref<Target = T>> Deref for Received<G> {
    type Target = T;
    fn deref(&self) -> &T {
        &self.guard
    }
}

impl<T: Message + Debug, G: Deref<Target = T>> Debug for Received<G> {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.debug_struct("Received").field("message", &*self.guard).field("stamps", &self.stamps).finish()
    }
}

/// Where a pooled slot goes back to when its guard is dropped.
pub trait SlotPool<T> {
    /// Takes `slot` back for the sender to lend again.
    fn give_back(&self, slot: Box<T>);
}

/// The receive guard of the pooled transports ([`threads`], [`local`]): the boxed message,
/// returned to its sender's pool on drop, so a warmed-up link allocates nothing.
pub struct Pooled<T, P: SlotPool<T>> {
    slot: Option<Box<T>>,
    pool: P,
}

impl<T, P: SlotPool<T>> Pooled<T, P> {
    pub(crate) fn new(slot: Box<T>, pool: P) -> Self {
        Self { slot: Some(slot), pool }
    }
}

impl<T, P: SlotPool<T>> Deref for Pooled<T, P> {
    type Target = T;
    fn deref(&self) -> &T {
        // The slot is only taken in drop.
        self.slot.as_deref().unwrap_or_else(|| unreachable!("slot taken before drop"))
    }
}

impl<T, P: SlotPool<T>> Drop for Pooled<T, P> {
    fn drop(&mut self) {
        if let Some(slot) = self.slot.take() {
            self.pool.give_back(slot);
        }
    }
}

/// How a receiver waits for the next message.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum WaitMode {
    /// Sleep until the sender signals (iceoryx2 event + WaitSet; a condition variable for
    /// crossbeam). The default: it leaves the cores to the stages that have work.
    #[default]
    Event,
    /// Busy-poll. Lowest latency on an idle machine, worst when stages share cores.
    Spin,
}

/// Options of a sending end. Build with [`SenderOptions::new`] and the setters.
#[derive(Clone, Debug)]
pub struct SenderOptions {
    pub(crate) peer: String,
    pub(crate) stamp: Option<StampSlot>,
    pub(crate) stall_timeout: Option<Duration>,
    pub(crate) connect_timeout: Duration,
    pub(crate) expected_receivers: usize,
    pub(crate) liveness_interval: Duration,
    pub(crate) linger: Duration,
}

impl Default for SenderOptions {
    fn default() -> Self {
        Self {
            peer: UNNAMED_PEER.to_owned(),
            stamp: None,
            stall_timeout: Some(DEFAULT_STALL_TIMEOUT),
            connect_timeout: DEFAULT_CONNECT_TIMEOUT,
            expected_receivers: 1,
            liveness_interval: DEFAULT_LIVENESS_INTERVAL,
            linger: DEFAULT_LINGER,
        }
    }
}

impl SenderOptions {
    /// Defaults: unnamed peer, no stamping, stall timeout [`DEFAULT_STALL_TIMEOUT`], one
    /// expected receiver within [`DEFAULT_CONNECT_TIMEOUT`].
    pub fn new() -> Self {
        Self::default()
    }
    /// Name of the consuming stage, used in errors.
    pub fn peer(mut self, name: &str) -> Self {
        name.clone_into(&mut self.peer);
        self
    }
    /// Slot to stamp just before each message is published (`None`: no stamping).
    pub fn stamp(mut self, slot: Option<StampSlot>) -> Self {
        self.stamp = slot;
        self
    }
    /// How long to wait for room on a full link before failing with
    /// [`TransportError::PeerStalled`]; `None` waits as long as the peer is alive.
    pub fn stall_timeout(mut self, timeout: Option<Duration>) -> Self {
        self.stall_timeout = timeout;
        self
    }
    /// How long the readiness handshake waits for the receivers (iceoryx2 only).
    pub fn connect_timeout(mut self, timeout: Duration) -> Self {
        self.connect_timeout = timeout;
        self
    }
    /// How many receivers must be connected before the first message goes out (iceoryx2
    /// only).
    pub fn expected_receivers(mut self, count: usize) -> Self {
        self.expected_receivers = count;
        self
    }
    /// How often a blocked sender checks that its receivers are alive (iceoryx2 only).
    pub fn liveness_interval(mut self, interval: Duration) -> Self {
        self.liveness_interval = interval;
        self
    }
    /// How long [`Sender::finish`] waits for the receivers (iceoryx2 only).
    pub fn linger(mut self, linger: Duration) -> Self {
        self.linger = linger;
        self
    }
}

/// Options of a receiving end. Build with [`ReceiverOptions::new`] and the setters.
#[derive(Clone, Debug)]
pub struct ReceiverOptions {
    pub(crate) peer: String,
    pub(crate) stamp: Option<StampSlot>,
    pub(crate) wait: WaitMode,
    pub(crate) liveness_interval: Duration,
}

impl Default for ReceiverOptions {
    fn default() -> Self {
        Self { peer: UNNAMED_PEER.to_owned(), stamp: None, wait: WaitMode::Event, liveness_interval: DEFAULT_LIVENESS_INTERVAL }
    }
}

impl ReceiverOptions {
    /// Defaults: unnamed peer, no stamping, [`WaitMode::Event`].
    pub fn new() -> Self {
        Self::default()
    }
    /// Name of the producing stage, used in errors.
    pub fn peer(mut self, name: &str) -> Self {
        name.clone_into(&mut self.peer);
        self
    }
    /// Slot to stamp as each message is taken off the link (`None`: no stamping).
    pub fn stamp(mut self, slot: Option<StampSlot>) -> Self {
        self.stamp = slot;
        self
    }
    /// How to wait for messages.
    pub fn wait(mut self, mode: WaitMode) -> Self {
        self.wait = mode;
        self
    }
    /// How often a waiting receiver checks that its sender is alive (iceoryx2 only).
    pub fn liveness_interval(mut self, interval: Duration) -> Self {
        self.liveness_interval = interval;
        self
    }
}

/// Checks that link sequence numbers arrive as 0, 1, 2, ...
///
/// ```
/// use sinscal_pipeline::transport::SequenceChecker;
///
/// let mut check = SequenceChecker::new("raw");
/// assert!(check.check(0).is_ok());
/// assert!(check.check(1).is_ok());
/// assert!(check.check(3).is_err()); // 2 is missing
/// ```
#[derive(Clone, Debug)]
pub struct SequenceChecker {
    link: String,
    next: u64,
}

impl SequenceChecker {
    /// A checker expecting 0 first.
    pub fn new(link: &str) -> Self {
        Self { link: link.to_owned(), next: 0 }
    }

    /// The sequence number expected next.
    pub fn expected(&self) -> u64 {
        self.next
    }

    /// Accepts `seq` if it is the expected one; otherwise reports the gap or reorder and
    /// resynchronises on `seq + 1`.
    pub fn check(&mut self, seq: u64) -> Result<(), TransportError> {
        let expected = self.next;
        self.next = seq.saturating_add(1);
        match seq.cmp(&expected) {
            core::cmp::Ordering::Equal => Ok(()),
            core::cmp::Ordering::Greater => Err(TransportError::SequenceGap { link: self.link.clone(), expected, received: seq }),
            core::cmp::Ordering::Less => Err(TransportError::SequenceReorder { link: self.link.clone(), expected, received: seq }),
        }
    }
}

/// The sending side's bookkeeping shared by all transports: numbering and stamping.
#[derive(Clone, Debug, Default)]
pub(crate) struct OutgoingStamper {
    next_seq: u64,
    stamp: Option<StampSlot>,
}

impl OutgoingStamper {
    pub(crate) fn new(stamp: Option<StampSlot>) -> Self {
        Self { next_seq: 0, stamp }
    }

    /// Writes the next link sequence number and the leave stamp into `msg`, in place.
    pub(crate) fn prepare<T: Message>(&self, msg: &mut T) {
        msg.set_link_seq(self.next_seq);
        if let Some(slot) = self.stamp {
            msg.stamps_mut().stamp(slot);
        }
    }

    /// Messages committed so far.
    pub(crate) fn committed(&self) -> u64 {
        self.next_seq
    }

    /// Call once the prepared message was handed to the link.
    pub(crate) fn commit(&mut self) {
        self.next_seq += 1;
    }
}

/// The receiving side's bookkeeping shared by all transports: continuity and stamping.
#[derive(Clone, Debug)]
pub(crate) struct IncomingChecker {
    sequence: SequenceChecker,
    stamp: Option<StampSlot>,
}

impl IncomingChecker {
    pub(crate) fn new(link: &str, stamp: Option<StampSlot>) -> Self {
        Self { sequence: SequenceChecker::new(link), stamp }
    }

    /// Checks continuity and stamps the arrival (beside the message, which stays in place).
    pub(crate) fn accept<T: Message, G: Deref<Target = T>>(&mut self, guard: G) -> Result<Received<G>, TransportError> {
        let mut stamps = *guard.stamps();
        if let Some(slot) = self.stamp {
            stamps.stamp(slot);
        }
        self.sequence.check(guard.link_seq())?;
        Ok(Received { guard, stamps })
    }
}

/// `now + timeout`, saturating (a huge timeout means "forever").
pub(crate) fn deadline_after(timeout: Duration) -> Option<Instant> {
    Instant::now().checked_add(timeout)
}

/// Stand-in for "never" where an `Instant` is needed: a year.
const FAR_FUTURE: Duration = Duration::from_secs(365 * 24 * 3600);

/// `from + d`, saturating at a year from `from` (an absurd duration cannot panic).
pub(crate) fn instant_after(from: Instant, d: Duration) -> Instant {
    from.checked_add(d.min(FAR_FUTURE)).unwrap_or(from)
}

/// Time left until `deadline` (`Duration::MAX` for no deadline).
pub(crate) fn remaining(deadline: Option<Instant>) -> Duration {
    deadline.map_or(Duration::MAX, |d| d.saturating_duration_since(Instant::now()))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn checker_reports_gap_then_resynchronises() {
        let mut c = SequenceChecker::new("l");
        c.check(0).unwrap();
        match c.check(5) {
            Err(TransportError::SequenceGap { expected, received, .. }) => assert_eq!((expected, received), (1, 5)),
            other => panic!("expected a gap, got {other:?}"),
        }
        c.check(6).unwrap();
    }

    #[test]
    fn checker_reports_reorder_and_duplicate() {
        let mut c = SequenceChecker::new("l");
        c.check(0).unwrap();
        c.check(1).unwrap();
        assert!(matches!(c.check(1), Err(TransportError::SequenceReorder { expected: 2, received: 1, .. })));
    }
}
