//! Crossbeam bounded channels: stages as threads of one process.
//!
//! A full channel blocks the sender (lossless) until there is room, the stall timeout
//! passes ([`TransportError::PeerStalled`]) or the receiver is dropped
//! ([`TransportError::PeerGone`]). A receiver whose sender was dropped drains what is left
//! and then reports [`TransportError::PeerGone`].
//!
//! Zero copy: a message is a pooled `Box`. The sender lends one from its pool (allocating
//! only while the pool is empty, i.e. until the link has warmed up), the channel moves the
//! pointer, and the receiver's guard ([`ChannelGuard`]) sends the box back to the pool when
//! dropped, through a second, unbounded channel. The pool never holds more boxes than were
//! in flight at once (the link's capacity plus the loans and guards held).
//!
//! ```
//! use std::time::Duration;
//! use sinscal_pipeline::stamps::Stamps;
//! use sinscal_pipeline::transport::{threads, Receiver, ReceiverOptions, Sender, SenderOptions};
//! use sinscal_pipeline::wire::{MessageKind, NavBatchMsg};
//!
//! let (mut tx, mut rx) =
//!     threads::channel::<NavBatchMsg>("nav", 4, SenderOptions::new(), ReceiverOptions::new());
//! let producer = std::thread::spawn(move || -> Result<(), sinscal_pipeline::error::TransportError> {
//!     for seq in 0..10 {
//!         let mut loan = tx.loan()?;
//!         loan.set_header(MessageKind::StartOfPass, Stamps::new(seq, 0));
//!         tx.commit(loan)?;
//!     }
//!     Ok(())
//! });
//! for seq in 0..10 {
//!     assert_eq!(rx.recv(Duration::from_secs(1))?.map(|m| m.stamps().seq), Some(seq));
//! }
//! producer.join().expect("producer thread")?;
//! # Ok::<(), sinscal_pipeline::error::TransportError>(())
//! ```

use std::time::Duration;

use crossbeam_channel as cb;

use super::{
    deadline_after, remaining, IncomingChecker, Message, OutgoingStamper, Pooled, Received, Receiver, ReceiverOptions, Sender, SenderOptions, SlotPool, WaitMode,
};
use crate::error::TransportError;

/// A bounded channel of `capacity` messages (at least 1) carrying link `link`.
pub fn channel<T: Message>(link: &str, capacity: usize, sender: SenderOptions, receiver: ReceiverOptions) -> (ChannelSender<T>, ChannelReceiver<T>) {
    let (tx, rx) = cb::bounded(capacity.max(1));
    let (home, pool) = cb::unbounded();
    (
        ChannelSender { tx, pool, link: link.to_owned(), out: OutgoingStamper::new(sender.stamp), options: sender },
        ChannelReceiver { rx, home, link: link.to_owned(), incoming: IncomingChecker::new(link, receiver.stamp), options: receiver },
    )
}

/// Sending end of a crossbeam link.
#[derive(Debug)]
pub struct ChannelSender<T> {
    tx: cb::Sender<Box<T>>,
    /// Boxes the receiver is done with.
    pool: cb::Receiver<Box<T>>,
    link: String,
    out: OutgoingStamper,
    options: SenderOptions,
}

impl<T: Message> Sender<T> for ChannelSender<T> {
    type Loan = Box<T>;

    fn loan(&mut self) -> Result<Box<T>, TransportError> {
        Ok(self.pool.try_recv().unwrap_or_default())
    }

    fn commit(&mut self, mut out: Box<T>) -> Result<(), TransportError> {
        self.out.prepare(&mut *out);
        let result = match self.options.stall_timeout {
            Some(timeout) => self.tx.send_timeout(out, timeout).map_err(|e| match e {
                cb::SendTimeoutError::Timeout(_) => TransportError::PeerStalled { link: self.link.clone(), peer: self.options.peer.clone(), waited: timeout },
                cb::SendTimeoutError::Disconnected(_) => self.gone(),
            }),
            None => self.tx.send(out).map_err(|_| self.gone()),
        };
        result?;
        self.out.commit();
        Ok(())
    }

    fn link(&self) -> &str {
        &self.link
    }
}

impl<T> ChannelSender<T> {
    fn gone(&self) -> TransportError {
        TransportError::PeerGone { link: self.link.clone(), peer: self.options.peer.clone() }
    }
}

/// Receiving end of a crossbeam link.
#[derive(Debug)]
pub struct ChannelReceiver<T> {
    rx: cb::Receiver<Box<T>>,
    /// Where the guards send the boxes back.
    home: cb::Sender<Box<T>>,
    link: String,
    incoming: IncomingChecker,
    options: ReceiverOptions,
}

/// The sender's pool, seen from a guard.
#[derive(Debug)]
pub struct PoolHome<T>(cb::Sender<Box<T>>);

impl<T> SlotPool<T> for PoolHome<T> {
    fn give_back(&self, slot: Box<T>) {
        // A sender that is gone needs no box back.
        let _ = self.0.send(slot);
    }
}

/// A received crossbeam message, read in place; the box returns to the sender's pool on drop.
pub type ChannelGuard<T> = Pooled<T, PoolHome<T>>;

impl<T: Message> Receiver<T> for ChannelReceiver<T> {
    type Guard = ChannelGuard<T>;

    fn recv(&mut self, timeout: Duration) -> Result<Option<Received<ChannelGuard<T>>>, TransportError> {
        let received = match self.options.wait {
            WaitMode::Event => match self.rx.recv_timeout(timeout) {
                Ok(msg) => Some(msg),
                Err(cb::RecvTimeoutError::Timeout) => None,
                Err(cb::RecvTimeoutError::Disconnected) => return Err(self.gone()),
            },
            WaitMode::Spin => self.spin(timeout)?,
        };
        received.map(|msg| self.incoming.accept(Pooled::new(msg, PoolHome(self.home.clone())))).transpose()
    }

    fn link(&self) -> &str {
        &self.link
    }
}

impl<T> ChannelReceiver<T> {
    fn spin(&self, timeout: Duration) -> Result<Option<Box<T>>, TransportError> {
        let deadline = deadline_after(timeout);
        loop {
            match self.rx.try_recv() {
                Ok(msg) => return Ok(Some(msg)),
                Err(cb::TryRecvError::Disconnected) => return Err(self.gone()),
                Err(cb::TryRecvError::Empty) if remaining(deadline).is_zero() => return Ok(None),
                Err(cb::TryRecvError::Empty) => core::hint::spin_loop(),
            }
        }
    }

    fn gone(&self) -> TransportError {
        TransportError::PeerGone { link: self.link.clone(), peer: self.options.peer.clone() }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::stamps::Stamps;
    use crate::wire::{MessageKind, RawImuMsg};

    fn msg(seq: u64) -> RawImuMsg {
        RawImuMsg::control(MessageKind::Sample, Stamps::new(seq, 0))
    }

    #[test]
    fn full_channel_stalls_with_the_peer_named() {
        let (mut tx, _rx) =
            channel::<RawImuMsg>("raw", 1, SenderOptions::new().peer("compensator").stall_timeout(Some(Duration::from_millis(10))), ReceiverOptions::new());
        tx.send(&msg(0)).unwrap();
        let err = tx.send(&msg(1)).unwrap_err();
        assert!(matches!(&err, TransportError::PeerStalled { peer, .. } if peer == "compensator"), "{err}");
    }

    #[test]
    fn dropped_sender_is_reported_after_draining() {
        let (mut tx, mut rx) = channel::<RawImuMsg>("raw", 4, SenderOptions::new(), ReceiverOptions::new());
        tx.send(&msg(0)).unwrap();
        drop(tx);
        assert!(rx.recv(Duration::from_millis(10)).unwrap().is_some());
        assert!(matches!(rx.recv(Duration::from_millis(10)), Err(TransportError::PeerGone { .. })));
    }

    #[test]
    fn a_read_message_is_lent_again_in_place() {
        let (mut tx, mut rx) = channel::<RawImuMsg>("raw", 4, SenderOptions::new(), ReceiverOptions::new());
        let mut loan = tx.loan().unwrap();
        loan.set_header(MessageKind::Sample, Stamps::new(5, 0));
        let slot: *const RawImuMsg = &*loan;
        tx.commit(loan).unwrap();
        let got = rx.recv(Duration::from_millis(10)).unwrap().expect("a message");
        assert!(core::ptr::eq(&*got, slot), "read where it was written");
        assert_eq!((got.stamps().seq, got.link_seq), (5, 0));
        let other = tx.loan().unwrap();
        assert!(!core::ptr::eq(&*other, slot), "a slot being read is not lent");
        drop(got);
        let again = tx.loan().unwrap();
        assert!(core::ptr::eq(&*again, slot), "the slot came back to the pool");
    }

    #[test]
    fn spin_mode_times_out_empty() {
        let (_tx, mut rx) = channel::<RawImuMsg>("raw", 4, SenderOptions::new(), ReceiverOptions::new().wait(WaitMode::Spin));
        assert!(rx.recv(Duration::from_millis(2)).unwrap().is_none());
    }
}
