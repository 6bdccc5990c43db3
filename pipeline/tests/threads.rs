//! The same stage code over crossbeam (threads) and the local queue (in-process loop).

use std::time::{Duration, Instant};

use sinscal::stages::messages::ImuSample;
use sinscal_pipeline::error::TransportError;
use sinscal_pipeline::stamps::{StampSlot, Stamps};
use sinscal_pipeline::topology::{Link, Stage};
use sinscal_pipeline::transport::{local, threads, Receiver, Sender, WaitMode};
use sinscal_pipeline::wire::{MessageKind, RawImuMsg};

const COUNT: u64 = 200_000;
const CAPACITY: usize = 256;
const TIMEOUT: Duration = Duration::from_secs(20);

/// Source stage code: `count` samples, then end of stream.
fn produce<S: Sender<RawImuMsg>>(tx: &mut S, count: u64) -> Result<(), TransportError> {
    for seq in 0..count {
        let sample = ImuSample { seq, ..Default::default() };
        tx.send(&RawImuMsg::sample(Stamps::new(seq, 0), sample))?;
    }
    tx.send(&RawImuMsg::control(MessageKind::EndOfStream, Stamps::new(count, 0)))?;
    tx.finish()
}

/// Sink stage code: checks every sample arrives once, in order, stamped; returns the count.
fn consume<R: Receiver<RawImuMsg>>(rx: &mut R) -> Result<u64, TransportError> {
    let (leave, enter) = (Stage::Imu.leave_slot(), Stage::Compensator.enter_slot());
    let (leave, enter): (StampSlot, StampSlot) = (leave.unwrap(), enter.unwrap());
    let mut n = 0;
    while let Some(msg) = rx.recv(TIMEOUT)? {
        assert_eq!(msg.link_seq, n);
        if msg.kind() == Ok(MessageKind::EndOfStream) {
            return Ok(n);
        }
        assert_eq!(msg.payload.seq, n);
        assert!(msg.stamps().elapsed_ns(leave, enter).is_some(), "hop stamped");
        n += 1;
    }
    panic!("stream ended without end of stream after {n}");
}

fn crossbeam_run(wait: WaitMode) {
    let (mut tx, mut rx) = threads::channel::<RawImuMsg>(Link::Raw.name(), CAPACITY, Link::Raw.sender_options(), Link::Raw.receiver_options().wait(wait));
    let start = Instant::now();
    let producer = std::thread::spawn(move || produce(&mut tx, COUNT));
    assert_eq!(consume(&mut rx).unwrap(), COUNT);
    producer.join().unwrap().unwrap();
    eprintln!("crossbeam {wait:?}: {COUNT} in {:?}", start.elapsed());
}

#[test]
fn crossbeam_is_lossless_and_ordered() {
    crossbeam_run(WaitMode::Event);
}

#[test]
fn crossbeam_spin_mode_is_lossless_and_ordered() {
    crossbeam_run(WaitMode::Spin);
}

#[test]
fn local_queue_runs_the_same_stage_code() {
    let (mut tx, mut rx) = local::queue::<RawImuMsg>(Link::Raw.name(), Link::Raw.sender_options(), Link::Raw.receiver_options());
    produce(&mut tx, 1_000).unwrap();
    assert_eq!(rx.len(), 1_001);
    assert_eq!(consume(&mut rx).unwrap(), 1_000);
    assert!(rx.is_empty());
}
