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
//! need no action beyond being created (stage hosts: create receivers before sending).
//!
//! Two more gaps are closed (both found by the tests, iceoryx2 0.10):
//!
//! - A registered subscriber opens its end of the connection only on its first
//!   `receive()`. Until then the publisher fills its buffer, and once it is full `send`
//!   reports 0 receivers instead of blocking, and the sample is gone. [`Sender::commit`]
//!   treats "delivered to nobody while the receivers are registered" as "not connected yet"
//!   and offers the same message again in a new sample (it reached nobody, so this cannot
//!   duplicate it), within the stall timeout and the liveness checks below. To have it to
//!   offer again, the sender keeps a copy of each message while that can happen: until it
//!   has delivered more messages than the receiver's buffer holds (then the receiver has
//!   taken one, so it is connected). Past that, a message that reached nobody means the
//!   receiver is dead or gone, which the liveness checks report.
//! - Samples of a publisher that is dropped before the subscriber connected are lost. Call
//!   [`Sender::finish`] after the last message: it waits until every receiver has read the
//!   end of stream (the receiving transport acknowledges it on the link's `<link>:ack` event
//!   service, see [`Message::is_end_of_stream`]) or left the link, at most
//!   [`SenderOptions::linger`], and reports [`TransportError::NotDrained`] otherwise. It
//!   does not wait for the receiving stage to exit, so the back edge cannot deadlock it.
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
//! # Zero copy
//!
//! [`Sender::loan`] lends a sample of the publisher's shared-memory segment
//! (`Publisher::loan_uninit`); the stage writes its message into it and
//! [`Sender::commit`] numbers, stamps and sends it (`SampleMut::send`): no copy. The receiver
//! hands out the iceoryx2 `Sample` itself ([`IpcGuard`]), which reads the message in place
//! and releases it to the publisher when dropped: no copy (only the 80-byte stamps block, to
//! add the arrival stamp; the subscriber maps the segment read-only).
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
//! use sinscal::stages::messages::ImuSample;
//! use sinscal_pipeline::wire::{MessageKind, RawImuMsg};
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
//! let mut loan = tx.loan()?;
//! loan.set_header(MessageKind::Sample, Stamps::new(0, 0));
//! loan.payload = ImuSample::default();
//! tx.commit(loan)?;
//! tx.send(&RawImuMsg::control(MessageKind::EndOfStream, Stamps::new(1, 0)))?; // a copy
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
    ipc, BackpressureStrategy, CallbackProgression, Node, NodeBuilder, NodeName, NodeState, ServiceName, SignalHandlingMode, WaitSet, WaitSetBuilder, ZeroCopySend,
};
use iceoryx2::sample::Sample;
use iceoryx2::sample_mut::SampleMut;
use iceoryx2::service::port_factory::{event, publish_subscribe, PortFactory};
use iceoryx2::waitset::WaitSetRunResult;

use super::{deadline_after, instant_after, remaining, IncomingChecker, Message, OutgoingStamper, Received, Receiver, ReceiverOptions, Sender, SenderOptions, WaitMode};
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

/// How often the readiness handshake and [`Sender::finish`] look at the link.
pub const HANDSHAKE_POLL: Duration = Duration::from_millis(1);

/// Appended to a link's service name to name its end-of-stream acknowledgement event
/// service (`:` cannot occur in a link name, so this cannot collide with a link).
pub const ACK_SERVICE_SUFFIX: &str = ":ack";

/// Samples a publisher may loan at once: the stage's loan, and the new sample of a resend.
const PUBLISHER_LOANS: usize = 2;

/// Samples a subscriber holds at once: a stage holds the one it reads while it writes its
/// output; one more for a caller that looks ahead.
const SUBSCRIBER_BORROWS: usize = 2;

/// A loaned iceoryx2 sample: the message is written in shared memory.
pub type IpcLoan<M> = SampleMut<ipc::Service, M, ()>;

/// A received iceoryx2 sample: the message is read in shared memory; dropping it releases
/// the sample to the publisher.
pub type IpcGuard<M> = Sample<ipc::Service, M, ()>;

/// Service settings of a link (its publish-subscribe service, and its event service with as
/// many notifiers as publishers and listeners as subscribers). Both ends must use the same
/// values: iceoryx2 refuses to open a service asking for more than it was created with.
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
        Self { buffer: DEFAULT_LINK_BUFFER, max_publishers: MAX_PUBLISHERS_PER_LINK, max_subscribers: MAX_SUBSCRIBERS_PER_LINK, max_nodes: MAX_NODES_PER_LINK }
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
        let name = NodeName::new(stage).map_err(|e| TransportError::iceoryx("name node", stage, e))?;
        let node = NodeBuilder::new()
            .name(&name)
            .config(env.config())
            .signal_handling_mode(env.signal_handling().iceoryx_mode())
            .create::<ipc::Service>()
            .map_err(|e| env.explain(TransportError::iceoryx("create node", stage, e)))?;
        crate::iox::files::restrict_node_counter(env)?;
        Ok(Self { env: env.clone(), node, stage: stage.to_owned(), qos: LinkQos::default() })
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

    /// The iceoryx2 node, for services beside the links ([`crate::live`]).
    pub fn node(&self) -> &Node<ipc::Service> {
        &self.node
    }

    /// Opens the sending end of `link`. Does not wait for receivers yet (see the module
    /// docs on readiness).
    pub fn sender<M: Message + ZeroCopySend + Debug>(&self, link: &str, options: SenderOptions) -> Result<IpcSender<M>, TransportError> {
        self.open_sender(link, options).map_err(|e| self.env.explain(e))
    }

    fn open_sender<M>(&self, link: &str, options: SenderOptions) -> Result<IpcSender<M>, TransportError>
    where
        M: Message + ZeroCopySend + Debug,
    {
        let service = self.data_service::<M>(link)?;
        let resend_window = service.static_config().subscriber_max_buffer_size() as u64;
        let failure = Arc::new(Mutex::new(None));
        let handler_watch = self.stall_watch::<M>(link, &options)?;
        let handler_failure = Arc::clone(&failure);
        let publisher = service
            .publisher_builder()
            .max_loaned_samples(PUBLISHER_LOANS)
            .backpressure_strategy(BackpressureStrategy::RetryUntilDelivered)
            .set_backpressure_handler(move |info: &BackpressureInfo| {
                if info.retries == 0 {
                    handler_watch.restart();
                }
                match handler_watch.check(info.elapsed_time, Some(info.receiver_port_id)) {
                    None => BackpressureAction::Retry,
                    Some(why) => {
                        *handler_failure.lock().unwrap_or_else(PoisonError::into_inner) = Some(why);
                        BackpressureAction::DiscardDataAndFail
                    }
                }
            })
            .create()
            .map_err(|e| TransportError::iceoryx("create publisher", link, e))?;
        let notifier = self.event_service(link)?.notifier_builder().create().map_err(|e| TransportError::iceoryx("create notifier", link, e))?;
        let acks = self.ack_service(link)?.listener_builder().create().map_err(|e| TransportError::iceoryx("create ack listener", link, e))?;
        Ok(IpcSender {
            acks,
            link: link.to_owned(),
            out: OutgoingStamper::new(options.stamp),
            watch: self.stall_watch::<M>(link, &options)?,
            options,
            signal: self.env.signal_handling(),
            service,
            publisher,
            notifier,
            failure,
            connected: false,
            resend_window,
        })
    }

    fn stall_watch<M>(&self, link: &str, options: &SenderOptions) -> Result<StallWatch<M>, TransportError>
    where
        M: Message + ZeroCopySend + Debug,
    {
        Ok(StallWatch {
            link: link.to_owned(),
            peer: options.peer.clone(),
            stall_timeout: options.stall_timeout,
            liveness_interval: options.liveness_interval,
            signal: self.env.signal_handling(),
            config: self.env.config().clone(),
            service: self.data_service::<M>(link)?,
            next_check: Cell::new(options.liveness_interval),
        })
    }

    /// Opens the receiving end of `link`; it is visible to the sender's handshake as soon
    /// as this returns.
    pub fn receiver<M: Message + ZeroCopySend + Debug>(&self, link: &str, options: ReceiverOptions) -> Result<IpcReceiver<M>, TransportError> {
        self.open_receiver(link, options).map_err(|e| self.env.explain(e))
    }

    fn open_receiver<M>(&self, link: &str, options: ReceiverOptions) -> Result<IpcReceiver<M>, TransportError>
    where
        M: Message + ZeroCopySend + Debug,
    {
        let service = self.data_service::<M>(link)?;
        // The waker exists before the subscriber, so no notification can be missed.
        let waker = match options.wait {
            WaitMode::Event => Some(Waker::new(self.event_service(link)?, self.env.signal_handling(), link)?),
            WaitMode::Spin => None,
        };
        let ack = self.ack_service(link)?.notifier_builder().create().map_err(|e| TransportError::iceoryx("create ack notifier", link, e))?;
        let subscriber = service.subscriber_builder().buffer_size(self.qos.buffer).create().map_err(|e| TransportError::iceoryx("create subscriber", link, e))?;
        Ok(IpcReceiver {
            ack,
            link: link.to_owned(),
            incoming: IncomingChecker::new(link, options.stamp),
            next_liveness_check: instant_after(Instant::now(), options.liveness_interval),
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
        self.named_service(link, "")
    }

    fn named_service(&self, link: &str, suffix: &str) -> Result<ServiceName, TransportError> {
        let name = self.env.pipeline().service_name(link)? + suffix;
        ServiceName::new(&name).map_err(|e| TransportError::iceoryx("name service", link, e))
    }

    /// The event service on which receivers acknowledge the end of stream (they notify,
    /// the sender listens: the roles of the data event, reversed).
    fn ack_service(&self, link: &str) -> Result<EventService, TransportError> {
        self.node
            .service_builder(&self.named_service(link, ACK_SERVICE_SUFFIX)?)
            .event()
            .max_notifiers(self.qos.max_subscribers)
            .max_listeners(self.qos.max_publishers)
            .max_nodes(self.qos.max_nodes)
            .open_or_create()
            .map_err(|e| TransportError::iceoryx("open link ack event", link, e))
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
            .max_notifiers(self.qos.max_publishers)
            .max_listeners(self.qos.max_subscribers)
            .max_nodes(self.qos.max_nodes)
            .open_or_create()
            .map_err(|e| TransportError::iceoryx("open link event", link, e))
    }
}

/// The [`TransportError::PeerDead`] for `node_id`, if that node is dead.
fn death_of(config: &Config, node_id: UniqueNodeId, link: &str, peer: &str) -> Option<TransportError> {
    match Node::<ipc::Service>::state_of(config, node_id) {
        Ok(Some(NodeState::Dead(view))) => {
            let (name, pid) = view.details().as_ref().map(|d| (d.name().as_str().to_owned(), Some(d.process_id().value()))).unwrap_or_else(|| (peer.to_owned(), None));
            Some(TransportError::PeerDead { link: link.to_owned(), peer: name, pid })
        }
        _ => None,
    }
}

mod receiver;
mod sender;

pub use receiver::IpcReceiver;
use receiver::Waker;
pub use sender::IpcSender;
use sender::StallWatch;
