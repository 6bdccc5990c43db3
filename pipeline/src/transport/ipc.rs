//! iceoryx2 shared-memory publish-subscribe between processes.
//!
//! Each process creates one [`IpcContext`] (one iceoryx2 node, named after its stage) and
//! from it an [`IpcSender`] per output link and an [`IpcReceiver`] per input link. A link
//! `L` of pipeline `P` is the publish-subscribe service `sinscal/P/L` plus an event service
//! of the same name that wakes the receiver.
//!
//! # Lossless and ordered
//!
//! iceoryx2's defaults are lossy (safe overflow on, buffer 2). Every link service is created
//! with `enable_safe_overflow(false)` and a buffer of [`LinkQos::buffer`] messages, and every
//! publisher uses `BackpressureStrategy::RetryUntilDelivered`: a full buffer blocks the
//! sender. One publisher per link keeps the order; the receiver checks it anyway (link
//! sequence numbers) and reports a gap or reorder as an error. A send that reached fewer
//! receivers than expected (the receiver left) is an error too, not a silent drop.
//!
//! # Readiness handshake
//!
//! iceoryx2 drops, with `send()` returning `Ok`, whatever is published before a subscriber
//! exists. So a sender does not publish until the link's service lists
//! [`SenderOptions::expected_receivers`] subscribers (`dynamic_config().number_of_subscribers()`),
//! then calls `update_connections()` so the publisher is connected to them. The wait happens
//! on the first [`Sender::send`] or explicitly with [`IpcSender::wait_connected`], and fails
//! with [`TransportError::NotConnected`] after [`SenderOptions::connect_timeout`]. Receivers
//! need no action beyond being created, so the rule for stage hosts is: create all
//! receivers first, then the senders.
//!
//! # Dead and stalled peers
//!
//! - A blocked sender runs a backpressure handler between retries. Every
//!   [`SenderOptions::liveness_interval`] it looks up the node of the subscriber whose buffer
//!   is full; if that node is dead (SIGKILLed, crashed) the send fails with
//!   [`TransportError::PeerDead`] naming it, instead of blocking until someone removes the
//!   dead node. After [`SenderOptions::stall_timeout`] of no progress from a live peer it
//!   fails with [`TransportError::PeerStalled`].
//! - A waiting receiver never sleeps longer than [`ReceiverOptions::liveness_interval`] at a
//!   time; between sleeps it checks its publisher's node and fails with
//!   [`TransportError::PeerDead`] when it died, or [`TransportError::PeerGone`] when it
//!   closed the link and everything it sent has been read.
//! - With [`SignalHandling::Surface`] (the default), SIGTERM / SIGINT make any blocking
//!   call return [`TransportError::TerminationRequested`] (the WaitSet reports
//!   `TerminationRequest`; blocked senders and spinning receivers check between retries).
//!
//! # Waiting
//!
//! [`WaitMode::Event`] (default): the sender notifies the link's event after each message
//! (cheap: iceoryx2 only makes a syscall when the listener has consumed the previous
//! notification), and the receiver sleeps in a `WaitSet` on its listener. [`WaitMode::Spin`]
//! busy-polls instead.
//!
//! ```no_run
//! use std::time::Duration;
//! use sinscal_pipeline::iox::{IoxEnv, IoxOptions};
//! use sinscal_pipeline::names::PipelineName;
//! use sinscal_pipeline::stamps::{StampSlot, Stamps};
//! use sinscal_pipeline::transport::ipc::IpcContext;
//! use sinscal_pipeline::transport::{Receiver, ReceiverOptions, Sender, SenderOptions};
//! use sinscal_pipeline::wire::{ImuSample, MessageKind, RawImuMsg};
//!
//! let env = IoxEnv::new(&PipelineName::new("demo")?, &IoxOptions::new())?;
//!
//! // process "compensator": receiver first
//! let ctx = IpcContext::new(&env, "compensator")?;
//! let mut raw = ctx.receiver::<RawImuMsg>(
//!     "raw",
//!     ReceiverOptions::new().peer("imu").stamp(StampSlot::enter(1)),
//! )?;
//!
//! // process "imu": waits for the compensator, then streams
//! let ctx = IpcContext::new(&env, "imu")?;
//! let mut tx = ctx.sender::<RawImuMsg>(
//!     "raw",
//!     SenderOptions::new().peer("compensator").stamp(StampSlot::leave(0)),
//! )?;
//! tx.send(&RawImuMsg::sample(Stamps::new(0, 0), ImuSample::default()))?;
//! tx.send(&RawImuMsg::control(MessageKind::EndOfStream, Stamps::new(1, 0)))?;
//!
//! while let Some(msg) = raw.recv(Duration::from_secs(1))? {
//!     if msg.kind() == Ok(MessageKind::EndOfStream) {
//!         break;
//!     }
//! }
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```

use core::cell::Cell;
use core::fmt::Debug;
use std::sync::{Arc, Mutex, PoisonError};
use std::time::{Duration, Instant};

use iceoryx2::config::Config;
use iceoryx2::identifiers::UniqueNodeId;
use iceoryx2::node::NodeView;
use iceoryx2::port::listener::Listener;
use iceoryx2::port::notifier::Notifier;
use iceoryx2::port::publisher::Publisher;
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::port::update_connections::UpdateConnections;
use iceoryx2::port::{BackpressureAction, BackpressureInfo, SendError};
use iceoryx2::prelude::{
    ipc, BackpressureStrategy, CallbackProgression, Node, NodeBuilder, NodeName, NodeState,
    ServiceName, WaitSet, WaitSetBuilder, ZeroCopySend,
};
use iceoryx2::service::port_factory::{event, publish_subscribe, PortFactory};
use iceoryx2::waitset::WaitSetRunResult;

use super::{
    deadline_after, remaining, IncomingChecker, Message, OutgoingStamper, Receiver,
    ReceiverOptions, Sender, SenderOptions, WaitMode,
};
use crate::error::TransportError;
use crate::iox::{IoxEnv, SignalHandling};

/// Messages each receiver's buffer holds, by default: 256 ms of slack at 1 kHz, and enough
/// that a batch-mode consumer rarely has to be woken.
pub const DEFAULT_LINK_BUFFER: usize = 256;

/// Publishers a link service admits: its one publisher, plus one restarted in its place
/// before the dead predecessor was removed.
pub const MAX_PUBLISHERS_PER_LINK: usize = 2;

/// Subscribers a link service admits (one consumer, plus taps and restarts).
pub const MAX_SUBSCRIBERS_PER_LINK: usize = 4;

/// Nodes (processes) that may have a link service open at once.
pub const MAX_NODES_PER_LINK: usize = 8;

/// How often the readiness handshake looks at the subscriber count.
pub const HANDSHAKE_POLL: Duration = Duration::from_millis(1);

/// Samples a publisher may loan at once (this transport copies each message in).
const PUBLISHER_LOANS: usize = 2;

/// Samples a subscriber holds at once (each is copied out and released at once).
const SUBSCRIBER_BORROWS: usize = 2;

/// Service settings of a link. Both ends must use the same values (iceoryx2 refuses to
/// open a service with stricter settings than it was created with).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct LinkQos {
    /// Messages buffered per receiver before the sender blocks.
    pub buffer: usize,
    /// See [`MAX_PUBLISHERS_PER_LINK`].
    pub max_publishers: usize,
    /// See [`MAX_SUBSCRIBERS_PER_LINK`].
    pub max_subscribers: usize,
    /// See [`MAX_NODES_PER_LINK`].
    pub max_nodes: usize,
}

impl Default for LinkQos {
    fn default() -> Self {
        Self {
            buffer: DEFAULT_LINK_BUFFER,
            max_publishers: MAX_PUBLISHERS_PER_LINK,
            max_subscribers: MAX_SUBSCRIBERS_PER_LINK,
            max_nodes: MAX_NODES_PER_LINK,
        }
    }
}

type DataService<M> = publish_subscribe::PortFactory<ipc::Service, M, ()>;
type EventService = event::PortFactory<ipc::Service>;

/// One process's connection to a pipeline: an iceoryx2 node named after the stage.
#[derive(Debug)]
pub struct IpcContext {
    env: IoxEnv,
    node: Node<ipc::Service>,
    stage: String,
    qos: LinkQos,
}

impl IpcContext {
    /// Creates the node `stage` in `env`'s pipeline, with the default [`LinkQos`].
    pub fn new(env: &IoxEnv, stage: &str) -> Result<Self, TransportError> {
        let name = NodeName::new(stage)
            .map_err(|e| TransportError::iceoryx("name node", stage, e))?;
        let node = NodeBuilder::new()
            .name(&name)
            .config(env.config())
            .signal_handling_mode(env.signal_handling().iceoryx_mode())
            .create::<ipc::Service>()
            .map_err(|e| TransportError::iceoryx("create node", stage, e))?;
        Ok(Self {
            env: env.clone(),
            node,
            stage: stage.to_owned(),
            qos: LinkQos::default(),
        })
    }

    /// Uses `qos` for the links opened from now on.
    pub fn with_qos(mut self, qos: LinkQos) -> Self {
        self.qos = qos;
        self
    }

    /// The pipeline environment.
    pub fn env(&self) -> &IoxEnv {
        &self.env
    }

    /// The stage (node) name.
    pub fn stage(&self) -> &str {
        &self.stage
    }

    /// Opens the sending end of `link`. Does not wait for receivers yet (see the module
    /// docs on readiness).
    pub fn sender<M>(&self, link: &str, options: SenderOptions) -> Result<IpcSender<M>, TransportError>
    where
        M: Message + ZeroCopySend + Debug,
    {
        let service = self.data_service::<M>(link)?;
        let failure = Arc::new(Mutex::new(None));
        let watch = StallWatch {
            link: link.to_owned(),
            peer: options.peer.clone(),
            stall_timeout: options.stall_timeout,
            liveness_interval: options.liveness_interval,
            signal: self.env.signal_handling(),
            config: self.env.config().clone(),
            service: self.data_service::<M>(link)?,
            failure: Arc::clone(&failure),
            next_check: Cell::new(Duration::ZERO),
        };
        let publisher = service
            .publisher_builder()
            .max_loaned_samples(PUBLISHER_LOANS)
            .backpressure_strategy(BackpressureStrategy::RetryUntilDelivered)
            .set_backpressure_handler(move |info: &BackpressureInfo| watch.on_backpressure(info))
            .create()
            .map_err(|e| TransportError::iceoryx("create publisher", link, e))?;
        let notifier = self
            .event_service(link)?
            .notifier_builder()
            .create()
            .map_err(|e| TransportError::iceoryx("create notifier", link, e))?;
        Ok(IpcSender {
            link: link.to_owned(),
            out: OutgoingStamper::new(options.stamp),
            options,
            signal: self.env.signal_handling(),
            service,
            publisher,
            notifier,
            failure,
            connected: false,
        })
    }

    /// Opens the receiving end of `link`; it is visible to the sender's handshake as soon
    /// as this returns.
    pub fn receiver<M>(
        &self,
        link: &str,
        options: ReceiverOptions,
    ) -> Result<IpcReceiver<M>, TransportError>
    where
        M: Message + ZeroCopySend + Debug,
    {
        let service = self.data_service::<M>(link)?;
        // The waker exists before the subscriber, so no notification can be missed.
        let waker = match options.wait {
            WaitMode::Event => Some(Waker::new(
                self.event_service(link)?,
                self.env.signal_handling(),
                link,
            )?),
            WaitMode::Spin => None,
        };
        let subscriber = service
            .subscriber_builder()
            .buffer_size(self.qos.buffer)
            .create()
            .map_err(|e| TransportError::iceoryx("create subscriber", link, e))?;
        Ok(IpcReceiver {
            link: link.to_owned(),
            incoming: IncomingChecker::new(link, options.stamp),
            next_liveness_check: Instant::now() + options.liveness_interval,
            options,
            signal: self.env.signal_handling(),
            config: self.env.config().clone(),
            service,
            subscriber,
            waker,
            publisher_seen: false,
        })
    }

    fn service_name(&self, link: &str) -> Result<ServiceName, TransportError> {
        let name = self.env.pipeline().service_name(link)?;
        ServiceName::new(&name).map_err(|e| TransportError::iceoryx("name service", link, e))
    }

    fn data_service<M>(&self, link: &str) -> Result<DataService<M>, TransportError>
    where
        M: Message + ZeroCopySend + Debug,
    {
        self.node
            .service_builder(&self.service_name(link)?)
            .publish_subscribe::<M>()
            .enable_safe_overflow(false)
            .subscriber_max_buffer_size(self.qos.buffer)
            .subscriber_max_borrowed_samples(SUBSCRIBER_BORROWS)
            .history_size(0)
            .max_publishers(self.qos.max_publishers)
            .max_subscribers(self.qos.max_subscribers)
            .max_nodes(self.qos.max_nodes)
            .open_or_create()
            .map_err(|e| TransportError::iceoryx("open link service", link, e))
    }

    fn event_service(&self, link: &str) -> Result<EventService, TransportError> {
        self.node
            .service_builder(&self.service_name(link)?)
            .event()
            .open_or_create()
            .map_err(|e| TransportError::iceoryx("open link event", link, e))
    }
}

/// The [`TransportError::PeerDead`] for `node_id`, if that node is dead.
fn death_of(config: &Config, node_id: UniqueNodeId, link: &str, peer: &str) -> Option<TransportError> {
    match Node::<ipc::Service>::state_of(config, node_id) {
        Ok(Some(NodeState::Dead(view))) => {
            let (name, pid) = view
                .details()
                .as_ref()
                .map(|d| (d.name().as_str().to_owned(), Some(d.process_id().value())))
                .unwrap_or_else(|| (peer.to_owned(), None));
            Some(TransportError::PeerDead {
                link: link.to_owned(),
                peer: name,
                pid,
            })
        }
        _ => None,
    }
}

/// State of the backpressure handler of one publisher.
struct StallWatch<M: Message + ZeroCopySend + Debug> {
    link: String,
    peer: String,
    stall_timeout: Option<Duration>,
    liveness_interval: Duration,
    signal: SignalHandling,
    config: Config,
    /// A second handle to the link's service, to map a blocking subscriber to its node.
    service: DataService<M>,
    /// Why the handler gave up, for `send` to report.
    failure: Arc<Mutex<Option<TransportError>>>,
    /// Elapsed blocking time at which to check the peer next.
    next_check: Cell<Duration>,
}

impl<M: Message + ZeroCopySend + Debug> StallWatch<M> {
    fn on_backpressure(&self, info: &BackpressureInfo) -> BackpressureAction {
        if info.retries == 0 {
            self.next_check.set(self.liveness_interval);
        }
        if let Some(timeout) = self.stall_timeout {
            if info.elapsed_time >= timeout {
                return self.give_up(TransportError::PeerStalled {
                    link: self.link.clone(),
                    peer: self.peer.clone(),
                    waited: info.elapsed_time,
                });
            }
        }
        if info.elapsed_time < self.next_check.get() {
            return BackpressureAction::Retry;
        }
        self.next_check.set(info.elapsed_time + self.liveness_interval);
        if let Some(dead) = self.dead_receiver(info.receiver_port_id) {
            return self.give_up(dead);
        }
        if self.signal.termination_requested() {
            return self.give_up(TransportError::TerminationRequested {
                link: self.link.clone(),
            });
        }
        BackpressureAction::Retry
    }

    fn dead_receiver(&self, receiver_port_id: u128) -> Option<TransportError> {
        let mut node = None;
        self.service.dynamic_config().list_subscribers(|s| {
            if s.subscriber_id.value() == receiver_port_id {
                node = Some(s.node_id);
                CallbackProgression::Stop
            } else {
                CallbackProgression::Continue
            }
        });
        death_of(&self.config, node?, &self.link, &self.peer)
    }

    fn give_up(&self, why: TransportError) -> BackpressureAction {
        *self.failure.lock().unwrap_or_else(PoisonError::into_inner) = Some(why);
        BackpressureAction::DiscardDataAndFail
    }
}

/// Sending end of an iceoryx2 link.
pub struct IpcSender<M: Message + ZeroCopySend + Debug> {
    link: String,
    out: OutgoingStamper,
    options: SenderOptions,
    signal: SignalHandling,
    service: DataService<M>,
    publisher: Publisher<ipc::Service, M, ()>,
    notifier: Notifier<ipc::Service>,
    failure: Arc<Mutex<Option<TransportError>>>,
    connected: bool,
}

impl<M: Message + ZeroCopySend + Debug> Debug for IpcSender<M> {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.debug_struct("IpcSender")
            .field("link", &self.link)
            .field("peer", &self.options.peer)
            .field("connected", &self.connected)
            .finish_non_exhaustive()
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
                self.publisher
                    .update_connections()
                    .map_err(|e| TransportError::iceoryx("connect publisher", &self.link, e))?;
                self.connected = true;
                return Ok(());
            }
            let waited = start.elapsed();
            if waited >= self.options.connect_timeout {
                return Err(TransportError::NotConnected {
                    link: self.link.clone(),
                    peer: self.options.peer.clone(),
                    expected,
                    connected,
                    waited,
                });
            }
            if self.signal.termination_requested() {
                return Err(TransportError::TerminationRequested {
                    link: self.link.clone(),
                });
            }
            std::thread::sleep(HANDSHAKE_POLL);
        }
    }

    /// Subscribers currently registered on the link (dead ones until they are removed).
    pub fn receiver_count(&self) -> usize {
        self.service.dynamic_config().number_of_subscribers()
    }

    fn failure_or(&self, error: SendError) -> TransportError {
        self.failure
            .lock()
            .unwrap_or_else(PoisonError::into_inner)
            .take()
            .unwrap_or_else(|| TransportError::iceoryx("send", &self.link, error))
    }
}

impl<M: Message + ZeroCopySend + Debug> Sender<M> for IpcSender<M> {
    fn send(&mut self, msg: &M) -> Result<(), TransportError> {
        if !self.connected {
            self.wait_connected()?;
        }
        let delivered = self
            .publisher
            .send_copy(self.out.prepare(msg))
            .map_err(|e| self.failure_or(e))?;
        if delivered < self.options.expected_receivers {
            return Err(TransportError::PeerGone {
                link: self.link.clone(),
                peer: self.options.peer.clone(),
            });
        }
        self.out.commit();
        self.notifier
            .notify()
            .map_err(|e| TransportError::iceoryx("notify", &self.link, e))?;
        Ok(())
    }

    fn link(&self) -> &str {
        &self.link
    }
}

/// The receiver's sleeping place: a WaitSet on the link's event listener.
struct Waker {
    _event: EventService,
    listener: Listener<ipc::Service>,
    waitset: WaitSet<ipc::Service>,
}

impl Waker {
    fn new(event: EventService, signal: SignalHandling, link: &str) -> Result<Self, TransportError> {
        let listener = event
            .listener_builder()
            .create()
            .map_err(|e| TransportError::iceoryx("create listener", link, e))?;
        let waitset = WaitSetBuilder::new()
            .signal_handling_mode(signal.iceoryx_mode())
            .create::<ipc::Service>()
            .map_err(|e| TransportError::iceoryx("create waitset", link, e))?;
        Ok(Self {
            _event: event,
            listener,
            waitset,
        })
    }

    /// Sleeps until notified or `timeout`, then consumes the notifications.
    fn wait(&self, timeout: Duration, link: &str) -> Result<(), TransportError> {
        let guard = self
            .waitset
            .attach_notification(&self.listener)
            .map_err(|e| TransportError::iceoryx("attach listener", link, e))?;
        let result = self
            .waitset
            .wait_and_process_once_with_timeout(|_| CallbackProgression::Continue, timeout)
            .map_err(|e| TransportError::iceoryx("wait", link, e))?;
        drop(guard);
        self.listener
            .try_wait(|_| {})
            .map_err(|e| TransportError::iceoryx("consume notifications", link, e))?;
        match result {
            WaitSetRunResult::TerminationRequest | WaitSetRunResult::Interrupt => {
                Err(TransportError::TerminationRequested {
                    link: link.to_owned(),
                })
            }
            WaitSetRunResult::StopRequest | WaitSetRunResult::AllEventsHandled => Ok(()),
        }
    }
}

/// What the receiver learnt about its publisher.
enum PeerState {
    /// Alive, or not there yet.
    Fine,
    /// It was there and closed the link.
    Closed,
}

/// Receiving end of an iceoryx2 link.
pub struct IpcReceiver<M: Message + ZeroCopySend + Debug> {
    link: String,
    incoming: IncomingChecker,
    options: ReceiverOptions,
    signal: SignalHandling,
    config: Config,
    service: DataService<M>,
    subscriber: Subscriber<ipc::Service, M, ()>,
    waker: Option<Waker>,
    next_liveness_check: Instant,
    publisher_seen: bool,
}

impl<M: Message + ZeroCopySend + Debug> Debug for IpcReceiver<M> {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.debug_struct("IpcReceiver")
            .field("link", &self.link)
            .field("peer", &self.options.peer)
            .field("wait", &self.options.wait)
            .finish_non_exhaustive()
    }
}

impl<M: Message + ZeroCopySend + Debug> IpcReceiver<M> {
    fn take(&self) -> Result<Option<M>, TransportError> {
        match self.subscriber.receive() {
            Ok(Some(sample)) => Ok(Some(*sample.payload())),
            Ok(None) => Ok(None),
            Err(e) => Err(TransportError::iceoryx("receive", &self.link, e)),
        }
    }

    fn check_peer(&mut self) -> Result<PeerState, TransportError> {
        if self.signal.termination_requested() {
            return Err(TransportError::TerminationRequested {
                link: self.link.clone(),
            });
        }
        let mut publishers = Vec::new();
        self.service.dynamic_config().list_publishers(|p| {
            publishers.push(p.node_id);
            CallbackProgression::Continue
        });
        if publishers.is_empty() {
            return Ok(if self.publisher_seen {
                PeerState::Closed
            } else {
                PeerState::Fine
            });
        }
        self.publisher_seen = true;
        match publishers
            .into_iter()
            .find_map(|node| death_of(&self.config, node, &self.link, &self.options.peer))
        {
            Some(dead) => Err(dead),
            None => Ok(PeerState::Fine),
        }
    }
}

impl<M: Message + ZeroCopySend + Debug> Receiver<M> for IpcReceiver<M> {
    fn recv(&mut self, timeout: Duration) -> Result<Option<M>, TransportError> {
        let deadline = deadline_after(timeout);
        loop {
            if let Some(msg) = self.take()? {
                return self.incoming.accept(msg).map(Some);
            }
            let left = remaining(deadline);
            if left.is_zero() {
                return Ok(None);
            }
            let now = Instant::now();
            if now >= self.next_liveness_check {
                self.next_liveness_check = now + self.options.liveness_interval;
                if let PeerState::Closed = self.check_peer()? {
                    // Whatever it sent before leaving is still readable; only then is it gone.
                    return match self.take()? {
                        Some(msg) => self.incoming.accept(msg).map(Some),
                        None => Err(TransportError::PeerGone {
                            link: self.link.clone(),
                            peer: self.options.peer.clone(),
                        }),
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
