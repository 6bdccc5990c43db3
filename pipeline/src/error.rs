//! The errors of the transport layer.

use std::time::Duration;

use crate::names::NameError;

/// A transport operation failed.
///
/// Every variant that concerns a link names it (`link`), and every variant caused by the
/// other end names that peer (`peer`: the stage name given in the sender's or receiver's
/// options, or the iceoryx2 node name when it is known).
#[derive(Debug, thiserror::Error)]
pub enum TransportError {
    /// A name was invalid.
    #[error(transparent)]
    Name(#[from] NameError),

    /// iceoryx2 reported a failure.
    #[error("iceoryx2 {operation} failed on {link:?}: {detail}{}", context.as_deref().map(|c| format!(" ({c})")).unwrap_or_default())]
    Iceoryx {
        /// What was being done ("open service", "create publisher", ...).
        operation: &'static str,
        /// The link (or node) concerned.
        link: String,
        /// iceoryx2's error, as text.
        detail: String,
        /// The pipeline, where its files are and the likely cause, where known
        /// (`IoxEnv::explain`): iceoryx2's own errors name neither.
        context: Option<String>,
    },

    /// A file of the pipeline cannot be used safely.
    #[error("iceoryx2 file {}: {reason}", path.display())]
    File {
        /// The file.
        path: std::path::PathBuf,
        /// What is wrong with it.
        reason: String,
    },

    /// Loading or adapting the iceoryx2 configuration failed.
    #[error("iceoryx2 configuration: {0}")]
    Config(String),

    /// A message arrived with a higher link sequence number than expected: messages were lost.
    #[error("sequence gap on {link:?}: expected {expected}, received {received} ({} lost)", received - expected)]
    SequenceGap {
        /// The link.
        link: String,
        /// The expected link sequence number.
        expected: u64,
        /// The received one.
        received: u64,
    },

    /// A message arrived with a lower link sequence number than expected: reordered or
    /// duplicated.
    #[error("sequence reorder on {link:?}: expected {expected}, received {received}")]
    SequenceReorder {
        /// The link.
        link: String,
        /// The expected link sequence number.
        expected: u64,
        /// The received one.
        received: u64,
    },

    /// The peer process died (its iceoryx2 node is dead).
    #[error("peer {peer:?} of {link:?} died{}", pid.map(|p| format!(" (pid {p})")).unwrap_or_default())]
    PeerDead {
        /// The link.
        link: String,
        /// The dead peer.
        peer: String,
        /// Its process id, when known.
        pid: Option<i32>,
    },

    /// The peer closed the link (its port is gone, or the channel was dropped) while this
    /// end still expected messages or room.
    #[error("peer {peer:?} of {link:?} disconnected")]
    PeerGone {
        /// The link.
        link: String,
        /// The peer.
        peer: String,
    },

    /// The peer is alive but took no message for longer than the stall timeout.
    #[error("peer {peer:?} of {link:?} stalled: no room for {waited:?}")]
    PeerStalled {
        /// The link.
        link: String,
        /// The peer.
        peer: String,
        /// How long the sender waited.
        waited: Duration,
    },

    /// The expected receivers did not connect in time (readiness handshake).
    #[error("{connected} of {expected} receiver(s) ({peer:?}) connected to {link:?} within {waited:?}")]
    NotConnected {
        /// The link.
        link: String,
        /// The peer that was expected.
        peer: String,
        /// How many receivers were expected.
        expected: usize,
        /// How many were connected at the deadline.
        connected: usize,
        /// How long the sender waited.
        waited: Duration,
    },

    /// [`crate::transport::Sender::finish`] gave up: a receiver was still on the link after
    /// the linger time, and may not have read everything.
    #[error("receiver {peer:?} of {link:?} still there after {waited:?}: may not have read everything")]
    NotDrained {
        /// The link.
        link: String,
        /// The receiver.
        peer: String,
        /// How long the sender waited.
        waited: Duration,
    },

    /// SIGTERM or SIGINT arrived while waiting (only with
    /// `SignalHandling::Surface`): shut down cleanly.
    #[error("{signal} arrived while waiting on {link:?}")]
    TerminationRequested {
        /// The link being waited on.
        link: String,
        /// Which signal.
        signal: crate::termination::TerminationSignal,
    },
}

impl TransportError {
    /// Wraps an iceoryx2 error.
    pub(crate) fn iceoryx(operation: &'static str, link: &str, detail: impl core::fmt::Debug) -> Self {
        Self::Iceoryx { operation, link: link.to_owned(), detail: format!("{detail:?}"), context: None }
    }

    /// The signal, when the error means "stop now, cleanly" rather than a failure.
    pub fn termination(&self) -> Option<crate::termination::TerminationSignal> {
        match self {
            Self::TerminationRequested { signal, .. } => Some(*signal),
            _ => None,
        }
    }
}
