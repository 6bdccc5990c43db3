//! A plain queue for the single-threaded in-process loop.
//!
//! The in-process loop calls the stages one after another on one thread, so a link is just
//! a FIFO shared by both ends: `send` appends, `recv` pops and never waits (nothing could
//! fill the queue while this thread waits). It exists so the same stage code, written
//! against [`Sender`] and [`Receiver`], also runs in-process, with the same numbering,
//! stamping and continuity checks as the other transports.
//!
//! ```
//! use std::time::Duration;
//! use sinscal_pipeline::stamps::Stamps;
//! use sinscal_pipeline::transport::{local, Receiver, ReceiverOptions, Sender, SenderOptions};
//! use sinscal_pipeline::wire::{MessageKind, RawImuMsg};
//!
//! let (mut tx, mut rx) = local::queue::<RawImuMsg>("raw", SenderOptions::new(), ReceiverOptions::new());
//! tx.send(&RawImuMsg::control(MessageKind::EndOfStream, Stamps::new(0, 0)))?;
//! assert_eq!(rx.recv(Duration::ZERO)?.map(|m| m.link_seq), Some(0));
//! assert!(rx.recv(Duration::from_secs(1))?.is_none()); // returns at once
//! # Ok::<(), sinscal_pipeline::TransportError>(())
//! ```

use std::cell::RefCell;
use std::collections::VecDeque;
use std::rc::Rc;
use std::time::Duration;

use super::{
    IncomingChecker, Message, OutgoingStamper, Receiver, ReceiverOptions, Sender, SenderOptions,
};
use crate::error::TransportError;

type Queue<T> = Rc<RefCell<VecDeque<T>>>;

/// An unbounded single-threaded link.
pub fn queue<T: Message>(
    link: &str,
    sender: SenderOptions,
    receiver: ReceiverOptions,
) -> (LocalSender<T>, LocalReceiver<T>) {
    let queue: Queue<T> = Rc::default();
    (
        LocalSender {
            queue: Rc::clone(&queue),
            link: link.to_owned(),
            out: OutgoingStamper::new(sender.stamp),
        },
        LocalReceiver {
            queue,
            link: link.to_owned(),
            incoming: IncomingChecker::new(link, receiver.stamp),
        },
    )
}

/// Sending end of an in-process link.
#[derive(Debug)]
pub struct LocalSender<T> {
    queue: Queue<T>,
    link: String,
    out: OutgoingStamper,
}

impl<T: Message> Sender<T> for LocalSender<T> {
    fn send(&mut self, msg: &T) -> Result<(), TransportError> {
        self.queue.borrow_mut().push_back(self.out.prepare(msg));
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
    /// Pops the next message; never waits, whatever `timeout` says.
    fn recv(&mut self, _timeout: Duration) -> Result<Option<T>, TransportError> {
        let next = self.queue.borrow_mut().pop_front();
        next.map(|msg| self.incoming.accept(msg)).transpose()
    }

    fn link(&self) -> &str {
        &self.link
    }
}
