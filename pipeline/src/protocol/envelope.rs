//! The envelope rules every stage follows: what a received message is (its kind, or the
//! upstream's failure), that samples come in sequence, and control and sample messages
//! built in a loan.

use crate::protocol::ProtocolError;
use crate::stamps::Stamps;
use crate::transport::{CopySender, Sender};
use crate::wire::{Batch, Envelope, MessageKind, RawBatchMsg, WirePayload};

/// The kind of a received envelope, or the error it stands for, naming the link.
pub fn kind_of<T: WirePayload>(message: &Envelope<T>, link: &str) -> Result<MessageKind, ProtocolError> {
    let kind = message.kind().map_err(|kind| ProtocolError::UnknownKind { link: link.to_owned(), kind })?;
    if kind == MessageKind::Error {
        return Err(ProtocolError::UpstreamFailed { link: link.to_owned(), code: message.error_code });
    }
    Ok(kind)
}

/// Checks that sample `received` is the one due (`expected`) in `pass`.
pub fn check_sample_order(link: &str, expected: u64, received: u64, pass: u32) -> Result<(), ProtocolError> {
    if expected != received {
        return Err(ProtocolError::OutOfOrder { link: link.to_owned(), pass, expected, received });
    }
    Ok(())
}

/// Checks that a batch continues the sample sequence at `expected`; returns the next.
pub fn check_batch_order<T: Copy + Default>(link: &str, expected: u64, batch: &Batch<T>, seq_of: impl Fn(&T) -> u64, pass: u32) -> Result<u64, ProtocolError> {
    let mut next = expected;
    for item in batch.as_slice() {
        check_sample_order(link, next, seq_of(item), pass)?;
        next += 1;
    }
    Ok(next)
}

/// Sends a control message of `kind` (no payload) with `stamps`, built in a loan.
pub fn send_control<T: WirePayload, S: Sender<Envelope<T>> + ?Sized>(tx: &mut S, kind: MessageKind, stamps: Stamps) -> Result<(), ProtocolError> {
    let mut out = tx.loan()?;
    out.set_header(kind, stamps);
    tx.commit(out)?;
    Ok(())
}

/// Sends a sample message with `stamps`, its payload written in place by `write`.
pub fn send_sample<T: WirePayload, S: Sender<Envelope<T>> + ?Sized>(
    tx: &mut S,
    stamps: Stamps,
    write: impl FnOnce(&mut T) -> Result<(), ProtocolError>,
) -> Result<(), ProtocolError> {
    send_payload(tx, MessageKind::Sample, stamps, write)
}

/// Sends a message of `kind` with a payload (a sample, a correction), written in place by `write`.
pub fn send_payload<T: WirePayload, S: Sender<Envelope<T>> + ?Sized>(
    tx: &mut S,
    kind: MessageKind,
    stamps: Stamps,
    write: impl FnOnce(&mut T) -> Result<(), ProtocolError>,
) -> Result<(), ProtocolError> {
    let mut out = tx.loan()?;
    out.set_header(kind, stamps);
    write(&mut out.payload)?;
    tx.commit(out)?;
    Ok(())
}

/// Publishes a control message (no samples) of the raw link, and a copy to each tap.
pub fn publish_control<S: Sender<RawBatchMsg> + ?Sized>(
    tx: &mut S,
    taps: &mut [&mut dyn CopySender<RawBatchMsg>],
    kind: MessageKind,
    stamps: Stamps,
) -> Result<(), ProtocolError> {
    let mut out = tx.loan()?;
    out.payload.clear();
    publish(tx, taps, out, kind, stamps)
}

/// Stamps the loaned `out` as `kind`, hands each tap a copy of it and publishes it.
pub fn publish<S: Sender<RawBatchMsg> + ?Sized>(
    tx: &mut S,
    taps: &mut [&mut dyn CopySender<RawBatchMsg>],
    mut out: S::Loan,
    kind: MessageKind,
    stamps: Stamps,
) -> Result<(), ProtocolError> {
    out.set_header(kind, stamps);
    for tap in taps.iter_mut() {
        tap.send_copy(&out)?;
    }
    tx.commit(out)?;
    Ok(())
}
