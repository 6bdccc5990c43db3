//! A plain queue for the single-threaded in-process loop.
//!
//! The in-process loop calls the stages one after another on one thread, so a link is just
//! a FIFO shared by both ends: `send` appends, `recv` pops and never waits (nothing could
//! fill the queue while this thread waits). It exists so the same stage code, written
//! against [`Sender`] and [`Receiver`], also runs in-process, with the same numbering,
//! stamping and continuity checks as the other transports.
//!
//! Zero copy, as for [`super::threads`]: a message is a pooled `Box`, the queue moves the
//! pointer, and the receiver's guard puts the box back into the sender's pool on drop.
//!
//! ```
//! use std::time::Duration;
//! use sinscal_pipeline::stamps::Stamps;
//! use sinscal_pipeline::transport::{local, Receiver, ReceiverOptions, Sender, SenderOptions};
//! use sinscal_pipeline::wire::{MessageKind, RawImuMsg};
//!
//! let (mut tx, mut rx) = local::queue::<RawImuMsg>("raw", SenderOptions::new(), ReceiverOptions::new());
//! let mut loan = tx.loan()?;
//! loan.set_header(MessageKind::EndOfStream, Stamps::new(0, 0));
//! tx.commit(loan)?;
//! assert_eq!(rx.recv(Duration::ZERO)?.map(|m| m.link_seq), Some(0));
//! assert!(rx.recv(Duration::from_secs(1))?.is_none()); // returns at once
//! # Ok::<(), sinscal_pipeline::error::TransportError>(())
//! ```

use std::cell::RefCell;
use std::collections::VecDeque;
use std::rc::Rc;
use std::time::Duration;

use super::{IncomingChecker, Message, OutgoingStamper, Pooled, Received, Receiver, ReceiverOptions, Sender, SenderOptions, SlotPool};
use crate::error::TransportError;

type Queue<T> = Rc<RefCell<VecDeque<Box<T>>>>;

/// Boxes the receiver is done with, for the sender to lend again.
#[derive(Debug)]
pub struct LocalPool<T>(Rc<RefCell<Vec<Box<T>>>>);

impl<T> SlotPool<T> for LocalPool<T> {
    fn give_back(&self, slot: Box<T>) {
        self.0.borrow_mut().push(slot);
    }
}

/// A received in-process message, read in place; the box returns to the pool on drop.
pub type LocalGuard<T> = Pooled<T, LocalPool<T>>;

/// An unbounded single-threaded link.
pub fn queue<T: Message>(link: &str, sender: SenderOptions, receiver: ReceiverOptions) -> (LocalSender<T>, LocalReceiver<T>) {
    let queue: Queue<T> = Rc::default();
    let pool = Rc::default();
    (
        LocalSender { queue: Rc::clone(&queue), pool: Rc::clone(&pool), link: link.to_owned(), out: OutgoingStamper::new(sender.stamp) },
        LocalReceiver { queue, pool, link: link.to_owned(), incoming: IncomingChecker::new(link, receiver.stamp) },
    )
}

/// Sending end of an in-process link.
#[derive(Debug)]
pub struct LocalSender<T> {
    queue: Queue<T>,
    pool: Rc<RefCell<Vec<Box<T>>>>,
    link: String,
    out: OutgoingStamper,
}

impl<T: Message> Sender<T> for LocalSender<T> {
    type Loan = Box<T>;

    fn loan(&mut self) -> Result<Box<T>, TransportError> {
        Ok(self.pool.borrow_mut().pop().unwrap_or_default())
    }

    fn commit(&mut self, mut msg: Box<T>) -> Result<(), TransportError> {
        self.out.prepare(&mut *msg);
        self.queue.borrow_mut().push_back(msg);
        self.out.commit();
        Ok(())
    }

    fn link(&self) -> &str {
        &self.link
    }
}

/// Receiving end of an in-process link.
#[derive(Debug)]
pub struct LocalReceiver<T> {
    queue: Queue<T>,
    pool: Rc<RefCell<Vec<Box<T>>>>,
    link: String,
    incoming: IncomingChecker,
}

impl<T: Message> LocalReceiver<T> {
    /// Number of messages waiting.
    pub fn len(&self) -> usize {
        self.queue.borrow().len()
    }

    /// True when no message is waiting.
    pub fn is_empty(&self) -> bool {
        self.queue.borrow().is_empty()
    }
}

impl<T: Message> Receiver<T> for LocalReceiver<T> {
    type Guard = LocalGuard<T>;

    /// Pops the next message; never waits, whatever `timeout` says.
    fn recv(&mut self, _timeout: Duration) -> Result<Option<Received<LocalGuard<T>>>, TransportError> {
        let next = self.queue.borrow_mut().pop_front();
        next.map(|msg| self.incoming.accept(Pooled::new(msg, LocalPool(Rc::clone(&self.pool))))).transpose()
    }

    fn link(&self) -> &str {
        &self.link
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::stamps::Stamps;
    use crate::wire::{MessageKind, RawImuMsg};

    #[test]
    fn a_read_message_is_lent_again_in_place() {
        let (mut tx, mut rx) = queue::<RawImuMsg>("raw", SenderOptions::new(), ReceiverOptions::new());
        let mut loan = tx.loan().unwrap();
        loan.set_header(MessageKind::Sample, Stamps::new(3, 0));
        let slot: *const RawImuMsg = &*loan;
        tx.commit(loan).unwrap();
        let got = rx.recv(Duration::ZERO).unwrap().expect("a message");
        assert!(core::ptr::eq(&*got, slot), "read where it was written");
        assert_eq!(got.stamps().seq, 3);
        drop(got);
        let again = tx.loan().unwrap();
        assert!(core::ptr::eq(&*again, slot), "the slot came back to the pool");
    }
}
