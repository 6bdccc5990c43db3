//! iceoryx2 transport between processes, and the supervisor.
//!
//! Peer processes are this test binary re-executed (see `common`), running `peer_entry`.

mod common;

use std::time::{Duration, Instant};

use common::*;
use iceoryx2::prelude::{ipc, NodeBuilder, ServiceName};
use sinscal::stages::messages::ImuSample;
use sinscal_pipeline::error::TransportError;
use sinscal_pipeline::host::supervised::incident::Incident;
use sinscal_pipeline::host::supervised::{StopKind, Supervisor, SupervisorError};
use sinscal_pipeline::iox::IoxEnv;
use sinscal_pipeline::names::PipelineName;
use sinscal_pipeline::stamps::Stamps;
use sinscal_pipeline::topology::{Link, Stage, STAGES};
use sinscal_pipeline::transport::ipc::{IpcContext, IpcReceiver, DEFAULT_LINK_BUFFER};
use sinscal_pipeline::transport::{Receiver, ReceiverOptions, Sender, SenderOptions};
use sinscal_pipeline::wire::{MessageKind, RawImuMsg};

const ENTRY: &str = "peer_entry";
const LOSSLESS_COUNT: u64 = 200_000;
/// Slow enough that the relay test runs for a while, fast enough to fill a buffer quickly.
const RELAY_PERIOD: Duration = Duration::from_micros(500);

fn sample(seq: u64) -> RawImuMsg {
    RawImuMsg::sample(Stamps::new(seq, 0), ImuSample { seq, time_s: seq as f64 * 1e-3, ..Default::default() })
}

fn stream_to_end(env: &IoxEnv, stage: &str, link: &str, count: u64, period: Option<Duration>) -> Result<(), TransportError> {
    let ctx = IpcContext::new(env, stage)?;
    let mut tx = ctx.sender::<RawImuMsg>(link, SenderOptions::new().peer("test-receiver"))?;
    for seq in 0..count {
        tx.send(&sample(seq))?;
        if let Some(p) = period {
            std::thread::sleep(p);
        }
    }
    tx.send(&RawImuMsg::control(MessageKind::EndOfStream, Stamps::new(count, 0)))?;
    tx.finish()
}

/// Receives until the link ends, a termination request, or an error.
fn drain_until_terminated<R: Receiver<RawImuMsg>>(rx: &mut R) -> Result<(), TransportError> {
    loop {
        match rx.recv(Duration::from_secs(1)) {
            Ok(Some(msg)) if msg.kind() == Ok(MessageKind::EndOfStream) => return Ok(()),
            Ok(_) => {}
            Err(e) if e.termination().is_some() => return Ok(()),
            Err(e) => return Err(e),
        }
    }
}

/// One stage of the relay chain used by the supervisor test: receives `Link::Raw`-typed
/// messages on `input` (if any), forwards them on `output` (if any).
fn relay(env: &IoxEnv, stage: Stage) -> Result<(), TransportError> {
    let ctx = IpcContext::new(env, stage.name())?;
    let mut input = match stage {
        Stage::Imu => None,
        _ => Some(ctx.receiver::<RawImuMsg>(&format!("relay-{}", stage.index()), ReceiverOptions::new().peer(STAGES[stage.index() - 1]))?),
    };
    let mut output = match stage {
        Stage::Estimator => None,
        _ => Some(ctx.sender::<RawImuMsg>(&format!("relay-{}", stage.index() + 1), SenderOptions::new().peer(STAGES[stage.index() + 1]).connect_timeout(TEST_TIMEOUT))?),
    };
    let mut seq = 0;
    loop {
        let msg = match input {
            Some(ref mut rx) => match rx.recv(Duration::from_millis(100)) {
                Ok(Some(m)) => *m,
                Ok(None) => continue,
                Err(e) if e.termination().is_some() => return Ok(()),
                Err(e) => return Err(e),
            },
            None => {
                std::thread::sleep(RELAY_PERIOD);
                seq += 1;
                sample(seq)
            }
        };
        if let Some(ref mut tx) = output {
            match tx.send(&msg) {
                Ok(()) => {}
                Err(e) if e.termination().is_some() => return Ok(()),
                Err(e) => return Err(e),
            }
        }
    }
}

fn run_role(role: &str, pipeline: &PipelineName, arg: &str) -> Result<(), String> {
    let env = peer_env(pipeline);
    let result = match role {
        "stream" => {
            let count = arg.parse().map_err(|e| format!("count {arg:?}: {e}"))?;
            stream_to_end(&env, "peer-sender", "raw", count, None)
        }
        "slow-stream" => stream_to_end(&env, "peer-sender", "raw", u64::MAX, Some(Duration::from_millis(1))),
        "idle-receiver" => IpcContext::new(&env, "peer-receiver").and_then(|ctx| {
            let _rx = ctx.receiver::<RawImuMsg>("raw", ReceiverOptions::new())?;
            std::thread::sleep(TEST_TIMEOUT);
            Ok(())
        }),
        "drain" => IpcContext::new(&env, "peer-receiver").and_then(|ctx| drain_until_terminated(&mut ctx.receiver::<RawImuMsg>("raw", ReceiverOptions::new())?)),
        "relay" => {
            let stage = Stage::ALL.into_iter().find(|s| s.name() == arg).ok_or_else(|| format!("no stage {arg}"))?;
            relay(&env, stage)
        }
        other => return Err(format!("unknown role {other}")),
    };
    result.map_err(|e| e.to_string())
}

/// The parent's side of a process test: a pipeline of its own (cleaned up when dropped)
/// and a receiver on its "raw" link.
struct Receiving {
    pipeline: PipelineName,
    env: IoxEnv,
    _cleanup: CleanupGuard,
    ctx: IpcContext,
    rx: IpcReceiver<RawImuMsg>,
}

fn receiving(name: &str, options: ReceiverOptions) -> Receiving {
    let pipeline = test_pipeline(name);
    let env = parent_env(&pipeline);
    let _cleanup = CleanupGuard(env.clone());
    let ctx = IpcContext::new(&env, "test-receiver").unwrap();
    let rx = ctx.receiver::<RawImuMsg>("raw", options).unwrap();
    Receiving { pipeline, env, _cleanup, ctx, rx }
}

/// Entry point of the peer processes; does nothing in a normal test run.
#[test]
fn peer_entry() {
    if let Some((role, pipeline, arg)) = peer_role() {
        exit_with(run_role(&role, &pipeline, &arg));
    }
}

#[test]
fn lossless_ordered_transfer_between_processes() {
    let Receiving { pipeline, env, _cleanup, ctx, mut rx } = receiving("lossless", ReceiverOptions::new().peer("peer-sender"));
    let mut child = spawn_peer(ENTRY, "stream", &pipeline, &LOSSLESS_COUNT.to_string());

    let start = Instant::now();
    let mut received = 0u64;
    loop {
        let msg = rx.recv(TEST_TIMEOUT).expect("no transport error").expect("a message before the timeout");
        assert_eq!(msg.link_seq, received, "link sequence");
        if msg.kind() == Ok(MessageKind::EndOfStream) {
            break;
        }
        assert_eq!((msg.stamps.seq, msg.payload.seq), (received, received));
        received += 1;
    }
    let elapsed = start.elapsed();
    assert_eq!(received, LOSSLESS_COUNT);
    // rx is still alive: the sender's finish() returned on our end-of-stream acknowledgement.
    assert!(child.wait().unwrap().success());
    eprintln!("{LOSSLESS_COUNT} messages in {elapsed:?} ({:.0} msg/s)", LOSSLESS_COUNT as f64 / elapsed.as_secs_f64());
    drop((rx, ctx));
    assert!(env.remove_all().unwrap().dead_nodes.is_empty());
}

/// A stream of `count` samples, sent before the receiver first looks, arrives whole.
fn stream_survives_a_late_reader(name: &str, count: u64) {
    let Receiving { pipeline, env: _env, _cleanup, ctx: _ctx, mut rx } = receiving(name, ReceiverOptions::new());
    let mut child = spawn_peer(ENTRY, "stream", &pipeline, &count.to_string());
    std::thread::sleep(Duration::from_millis(300));
    for seq in 0..=count {
        let msg = rx.recv(TEST_TIMEOUT).unwrap().expect("message");
        assert_eq!(msg.link_seq, seq);
    }
    let start = Instant::now();
    assert!(child.wait().unwrap().success());
    assert!(start.elapsed() < Duration::from_secs(2), "finish() returned on the acknowledgement");
}

#[test]
fn short_stream_survives_a_late_reader() {
    // Everything is sent before we first look; the sender's finish() keeps it readable.
    stream_survives_a_late_reader("late", 10);
}

#[test]
fn long_stream_survives_a_late_reader() {
    // More than the receiver's buffer: iceoryx2 reports the first message past it as
    // delivered to nobody until we first look, and the sender offers it again from its copy.
    stream_survives_a_late_reader("latelong", 3 * DEFAULT_LINK_BUFFER as u64);
}

#[test]
fn gap_on_the_wire_is_an_error() {
    let Receiving { pipeline, env, _cleanup, ctx: _ctx, mut rx } = receiving("gap", ReceiverOptions::new());

    // A foreign publisher on the same service, writing link sequence numbers 0, 1, 3.
    let node = NodeBuilder::new().config(env.config()).create::<ipc::Service>().unwrap();
    let name = pipeline.service_name("raw").unwrap();
    let service = node.service_builder(&ServiceName::new(&name).unwrap()).publish_subscribe::<RawImuMsg>().open().unwrap();
    let publisher = service.publisher_builder().create().unwrap();
    for link_seq in [0, 1, 3] {
        let mut msg = sample(link_seq);
        msg.link_seq = link_seq;
        assert_eq!(publisher.send_copy(msg).unwrap(), 1);
    }
    assert_eq!(rx.recv(TEST_TIMEOUT).unwrap().map(|m| m.link_seq), Some(0));
    assert_eq!(rx.recv(TEST_TIMEOUT).unwrap().map(|m| m.link_seq), Some(1));
    match rx.recv(TEST_TIMEOUT) {
        Err(TransportError::SequenceGap { expected: 2, received: 3, link }) => assert_eq!(link, "raw"),
        other => panic!("expected a gap, got {other:?}"),
    }
}

#[test]
fn two_pipelines_do_not_cross_talk() {
    const COUNT: u64 = 20_000;
    let names = [test_pipeline("iso-a"), test_pipeline("iso-b")];
    let handles: Vec<_> = names
        .iter()
        .enumerate()
        .map(|(id, pipeline)| {
            let pipeline = pipeline.clone();
            std::thread::spawn(move || {
                let env = parent_env(&pipeline);
                let _cleanup = CleanupGuard(env.clone());
                let _cleanup = CleanupGuard(env.clone());
                let ctx = IpcContext::new(&env, "receiver").unwrap();
                let mut rx = ctx.receiver::<RawImuMsg>("raw", ReceiverOptions::new()).unwrap();
                let sender_env = env.clone();
                let sender = std::thread::spawn(move || {
                    let ctx = IpcContext::new(&sender_env, "sender").unwrap();
                    let mut tx = ctx.sender::<RawImuMsg>("raw", SenderOptions::new()).unwrap();
                    for seq in 0..=COUNT {
                        let mut msg = sample(seq);
                        msg.payload.time_s = id as f64; // which pipeline sent it
                        tx.send(&msg).unwrap();
                    }
                    tx.finish().unwrap();
                });
                for seq in 0..=COUNT {
                    let msg = rx.recv(TEST_TIMEOUT).unwrap().expect("message");
                    assert_eq!((msg.link_seq, msg.payload.time_s), (seq, id as f64));
                }
                assert!(rx.try_recv().unwrap().is_none(), "nothing extra");
                drop(rx);
                sender.join().unwrap();
            })
        })
        .collect();
    for h in handles {
        h.join().expect("pipeline thread");
    }
}

#[test]
fn blocked_sender_names_its_dead_receiver() {
    let pipeline = test_pipeline("deadrx");
    let env = parent_env(&pipeline);
    let _cleanup = CleanupGuard(env.clone());
    let ctx = IpcContext::new(&env, "test-sender").unwrap();
    let mut tx = ctx.sender::<RawImuMsg>("raw", SenderOptions::new().peer("peer-receiver").connect_timeout(TEST_TIMEOUT)).unwrap();
    let mut child = spawn_peer(ENTRY, "idle-receiver", &pipeline, "");
    tx.wait_connected().unwrap();
    // Fill the receiver's buffer, then kill it while the sender is blocked.
    let killer = {
        let pid = child.id();
        std::thread::spawn(move || {
            std::thread::sleep(Duration::from_millis(300));
            send_signal(pid, libc::SIGKILL);
        })
    };
    let start = Instant::now();
    let err = (0..).map(|seq| tx.send(&sample(seq))).find_map(Result::err).unwrap();
    killer.join().unwrap();
    child.wait().unwrap();
    match &err {
        TransportError::PeerDead { peer, pid, .. } => {
            assert_eq!(peer, "peer-receiver");
            assert_eq!(*pid, Some(child.id() as i32));
        }
        other => panic!("expected PeerDead, got {other}"),
    }
    assert!(start.elapsed() < Duration::from_secs(3), "{:?}", start.elapsed());
    drop((tx, ctx));
    env.remove_all().unwrap();
    assert!(files_mentioning(&pipeline).is_empty());
}

#[test]
fn waiting_receiver_names_its_dead_sender() {
    let Receiving { pipeline, env, _cleanup, ctx, mut rx } = receiving("deadtx", ReceiverOptions::new().peer("peer-sender"));
    let mut child = spawn_peer(ENTRY, "slow-stream", &pipeline, "");
    assert!(rx.recv(TEST_TIMEOUT).unwrap().is_some());
    send_signal(child.id(), libc::SIGKILL);
    child.wait().unwrap();
    let start = Instant::now();
    let err = loop {
        match rx.recv(TEST_TIMEOUT) {
            Ok(Some(_)) => continue, // what it sent before dying
            Ok(None) => panic!("timed out instead of noticing the death"),
            Err(e) => break e,
        }
    };
    assert!(matches!(&err, TransportError::PeerDead { peer, .. } if peer == "peer-sender"), "{err}");
    assert!(start.elapsed() < Duration::from_secs(2), "{:?}", start.elapsed());
    drop((rx, ctx));
    env.remove_all().unwrap();
}

#[test]
fn supervisor_names_killed_child_stops_the_rest_and_cleans_up() {
    let pipeline = test_pipeline("sup");
    let env = parent_env(&pipeline);
    let _cleanup = CleanupGuard(env.clone());
    let mut sup = Supervisor::new().grace(Duration::from_secs(3));
    // Receivers first is not required: senders wait for their receivers.
    for stage in Stage::ALL {
        sup.spawn(stage.name(), &mut peer_command(ENTRY, "relay", &pipeline, stage.name())).unwrap();
    }
    let victim = Link::Nav.to(); // the estimator
    let victim_pid = sup.pid(victim.name()).unwrap();
    let start = Instant::now();
    let mut killed = false;
    let err = sup
        .wait(Some(TEST_TIMEOUT), |_| {
            let all_up = env.nodes().map(|n| n.len() == STAGES.len()).unwrap_or(false);
            if !killed && all_up && start.elapsed() > Duration::from_millis(300) {
                send_signal(victim_pid, libc::SIGKILL);
                killed = true;
            }
        })
        .unwrap_err();
    match &err {
        SupervisorError::Failed(Incident::Died { name, signal, .. }) => {
            assert_eq!(name, victim.name());
            assert_eq!(*signal, Some(libc::SIGKILL));
        }
        other => panic!("expected the estimator's death, got {other}"),
    }
    assert!(err.to_string().contains("estimator"), "{err}");
    assert!(sup.running().is_empty(), "no child left running");
    // The survivors exited by themselves (SIGTERM -> TerminationRequested, or the error of
    // a dead neighbour), none needed SIGKILL.
    for (name, status) in sup.exit_statuses() {
        if name != victim.name() {
            assert!(status.code().is_some(), "{name}: {status:?}");
        }
    }
    let (stopped, removed) = sup.stop_and_clean(&env).unwrap();
    assert!(stopped.iter().all(|s| s.kind == StopKind::AlreadyEnded));
    // The dead node is removed either here or already by a survivor's node on its way out
    // (iceoryx2 cleans up dead nodes when a node is dropped); either way none is left.
    assert!(removed.dead_nodes.iter().all(|n| n.name == victim.name()), "{removed:?}");
    assert!(env.nodes().unwrap().is_empty());
    assert!(env.leftover_files().is_empty());
    assert!(files_mentioning(&pipeline).is_empty(), "{:?}", files_mentioning(&pipeline));
}

#[test]
fn sigterm_stops_a_waiting_receiver_cleanly() {
    let pipeline = test_pipeline("term");
    let env = parent_env(&pipeline);
    let _cleanup = CleanupGuard(env.clone());
    let mut sup = Supervisor::new();
    sup.spawn("drain", &mut peer_command(ENTRY, "drain", &pipeline, "")).unwrap();
    let start = Instant::now();
    while env.nodes().unwrap().is_empty() && start.elapsed() < TEST_TIMEOUT {
        std::thread::sleep(Duration::from_millis(10));
    }
    let stopped = sup.stop_all();
    assert_eq!(stopped[0].kind, StopKind::Terminated);
    assert!(sup.exit_statuses()[0].1.success());
    // A clean exit leaves no node; the pipeline's global management segment stays until
    // remove_all().
    assert!(env.nodes().unwrap().is_empty());
    let removed = env.remove_all().unwrap();
    assert!(removed.dead_nodes.is_empty());
    assert!(files_mentioning(&pipeline).is_empty(), "{:?}", files_mentioning(&pipeline));
}
