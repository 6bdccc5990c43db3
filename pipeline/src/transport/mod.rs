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
//! ```
//! use std::time::Duration;
//! use sinscal_pipeline::stamps::{StampSlot, Stamps};
//! use sinscal_pipeline::transport::{threads, Receiver, ReceiverOptions, Sender, SenderOptions};
//! use sinscal_pipeline::wire::{ImuSample, RawImuMsg};
//!
//! let (mut tx, mut rx) = threads::channel::<RawImuMsg>(
//!     "raw",
//!     16,
//!     SenderOptions::new().peer("compensator").stamp(StampSlot::leave(0)),
//!     ReceiverOptions::new().peer("imu").stamp(StampSlot::enter(1)),
//! );
//! tx.send(&RawImuMsg::sample(Stamps::new(0, 0), ImuSample::default()))?;
//! let got = rx.recv(Duration::from_secs(1))?.expect("a message");
//! assert_eq!(got.link_seq, 0);
//! assert!(got.stamps.elapsed_ns(StampSlot::leave(0).unwrap(), StampSlot::enter(1).unwrap()).is_some());
//! # Ok::<(), sinscal_pipeline::TransportError>(())
//! ```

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
pub trait Message: Copy + Send + 'static {
    /// The per-link sequence number the sending transport wrote.
    fn link_seq(&self) -> u64;
    /// Sets the per-link sequence number (the sending transport does this).
    fn set_link_seq(&mut self, seq: u64);
    /// The message's time stamps.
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
    fn stamps_mut(&mut self) -> &mut Stamps {
        &mut self.stamps
    }
    fn is_end_of_stream(&self) -> bool {
        self.kind() == Ok(crate::wire::MessageKind::EndOfStream)
    }
}

/// The sending end of a link.
pub trait Sender<T: Message> {
    /// Sends a copy of `msg`, numbered with the next link sequence number and stamped if
    /// configured. Blocks while the link is full (lossless), up to the stall timeout.
    fn send(&mut self, msg: &T) -> Result<(), TransportError>;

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

/// The receiving end of a link.
pub trait Receiver<T: Message> {
    /// The next message, waiting up to `timeout` for one; `Ok(None)` when none arrived in
    /// time. The message's link sequence number has been checked for continuity.
    fn recv(&mut self, timeout: Duration) -> Result<Option<T>, TransportError>;

    /// The next message if one is already there.
    fn try_recv(&mut self) -> Result<Option<T>, TransportError> {
        self.recv(Duration::ZERO)
    }

    /// The link's name.
    fn link(&self) -> &str;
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
        Self {
            peer: UNNAMED_PEER.to_owned(),
            stamp: None,
            wait: WaitMode::Event,
            liveness_interval: DEFAULT_LIVENESS_INTERVAL,
        }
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
        Self {
            link: link.to_owned(),
            next: 0,
        }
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
            core::cmp::Ordering::Greater => Err(TransportError::SequenceGap {
                link: self.link.clone(),
                expected,
                received: seq,
            }),
            core::cmp::Ordering::Less => Err(TransportError::SequenceReorder {
                link: self.link.clone(),
                expected,
                received: seq,
            }),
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

    /// A copy of `msg` with the next link sequence number and the leave stamp.
    pub(crate) fn prepare<T: Message>(&self, msg: &T) -> T {
        let mut out = *msg;
        out.set_link_seq(self.next_seq);
        if let Some(slot) = self.stamp {
            out.stamps_mut().stamp(slot);
        }
        out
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
        Self {
            sequence: SequenceChecker::new(link),
            stamp,
        }
    }

    /// Checks continuity and stamps the arrival.
    pub(crate) fn accept<T: Message>(&mut self, mut msg: T) -> Result<T, TransportError> {
        if let Some(slot) = self.stamp {
            msg.stamps_mut().stamp(slot);
        }
        self.sequence.check(msg.link_seq())?;
        Ok(msg)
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
    deadline.map_or(Duration::MAX, |d| {
        d.saturating_duration_since(Instant::now())
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn checker_reports_gap_then_resynchronises() {
        let mut c = SequenceChecker::new("l");
        c.check(0).unwrap();
        match c.check(5) {
            Err(TransportError::SequenceGap {
                expected, received, ..
            }) => assert_eq!((expected, received), (1, 5)),
            other => panic!("expected a gap, got {other:?}"),
        }
        c.check(6).unwrap();
    }

    #[test]
    fn checker_reports_reorder_and_duplicate() {
        let mut c = SequenceChecker::new("l");
        c.check(0).unwrap();
        c.check(1).unwrap();
        assert!(matches!(
            c.check(1),
            Err(TransportError::SequenceReorder {
                expected: 2,
                received: 1,
                ..
            })
        ));
    }
}
