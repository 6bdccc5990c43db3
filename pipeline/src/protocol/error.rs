//! Why a stage of the protocol stopped.

use std::path::PathBuf;
use std::time::Duration;

use sinscal::calibration::passes::Passes;
use sinscal::calibration::CalibrationError;
use sinscal::navigation::alignment::AlignmentError;
use sinscal::stages::estimator::EstimatorError;

use crate::error::TransportError;
use crate::latency::LatencyError;
use crate::wire::UnknownKind;

/// An error of a sample source or an observer (a history writer, a progress file): whatever
/// the host's code failed with, its cause chain kept.
pub type BoxError = Box<dyn std::error::Error + Send + Sync + 'static>;

/// A stage of the protocol failed, or a host could not run it.
///
/// Every variant about a message names its link. The engine's and the transport's own
/// errors are kept whole ([`ProtocolError::transport`], [`ProtocolError::is_divergence`]
/// find them through a host's wrapping).
#[derive(Debug, thiserror::Error)]
pub enum ProtocolError {
    /// The transport failed (a peer died, stalled or left; a sequence gap).
    #[error(transparent)]
    Transport(#[from] TransportError),

    /// No message arrived within the idle timeout.
    #[error("no message on link {link:?} for {waited:?}: the upstream stage is hung")]
    Hung {
        /// The link waited on.
        link: String,
        /// How long.
        waited: Duration,
    },

    /// An envelope's kind is not one of the protocol's.
    #[error("on link {link:?}: {kind}")]
    UnknownKind {
        /// The link.
        link: String,
        /// The value found.
        kind: UnknownKind,
    },

    /// The upstream stage sent an error message: it failed.
    #[error("upstream of link {link:?} failed (error code {code})")]
    UpstreamFailed {
        /// The link.
        link: String,
        /// The envelope's error code.
        code: u32,
    },

    /// A sample arrived out of its pass's sequence.
    #[error("link {link:?}, pass {pass}: sample {received} arrived where {expected} was due")]
    OutOfOrder {
        /// The link.
        link: String,
        /// The pass, from 0.
        pass: u32,
        /// The sample number due.
        expected: u64,
        /// The one that came.
        received: u64,
    },

    /// A message of a kind that has no place where it came (a sample outside a pass).
    #[error("link {link:?}: {what}")]
    Unexpected {
        /// The link.
        link: String,
        /// What came, and where.
        what: String,
    },

    /// The compensator got a parameter update for another pass than the one starting.
    #[error("waiting for the parameter update on link {link:?}: parameter update for pass {update} arrived at the start of pass {pass}")]
    WrongUpdate {
        /// The parameter link.
        link: String,
        /// The pass the update is for.
        update: u32,
        /// The pass starting.
        pass: u32,
    },

    /// The source got a verdict for another pass than the next.
    #[error("waiting for the estimator's verdict on link {link:?}: the estimator asked for pass {asked} after pass {pass}")]
    WrongVerdict {
        /// The verdict link.
        link: String,
        /// The pass asked for.
        asked: u32,
        /// The pass just published.
        pass: u32,
    },

    /// Navigation failed on a sample (alignment could not produce an attitude).
    #[error("pass {pass}, sample {seq}: {error}")]
    Navigation {
        /// The pass, from 0.
        pass: u32,
        /// The sample number.
        seq: u64,
        /// Why.
        error: AlignmentError,
    },

    /// The filter diverged.
    #[error(transparent)]
    Diverged(#[from] EstimatorError),

    /// Folding a pass failed (a non-finite estimate).
    #[error(transparent)]
    Calibration(#[from] CalibrationError),

    /// The stream ended before the calibration had run its passes.
    #[error("the stream ended after {done} passes, before the calibration was done ({passes} passes)")]
    EndedEarly {
        /// Passes finished.
        done: usize,
        /// Passes configured.
        passes: Passes,
    },

    /// The estimator's result was asked for before any pass ran.
    #[error("no pass ran")]
    NoPass,

    /// The sample source failed (a recording that cannot be read, a buffer that cannot be
    /// written).
    #[error("reading the samples")]
    Source(#[source] BoxError),

    /// An observer of the estimator failed (a history that cannot be written): the run
    /// ends rather than silently lose a row.
    #[error("the estimator's observer")]
    Observer(#[source] BoxError),

    /// The latency recorder could not be made or written.
    #[error(transparent)]
    Latency(#[from] LatencyError),

    /// A file of the run could not be written.
    #[error("cannot write {path}")]
    Write {
        /// The file.
        path: PathBuf,
        /// Why.
        #[source]
        source: std::io::Error,
    },

    /// A host could not start a stage's thread.
    #[error("cannot start the thread of stage {stage}")]
    Spawn {
        /// The stage.
        stage: &'static str,
        /// Why.
        #[source]
        source: std::io::Error,
    },

    /// A stage's thread panicked.
    #[error("stage {stage} panicked")]
    Panicked {
        /// The stage.
        stage: &'static str,
    },

    /// The in-process host found no stage able to go on before the end of the stream.
    #[error("in-process: no stage can go on ({waiting})")]
    Stuck {
        /// Which stage waits on which link.
        waiting: String,
    },

    /// A stage failed: `source` says why (a host reports the stage that failed first).
    #[error("stage {stage} failed")]
    Stage {
        /// The stage.
        stage: &'static str,
        /// Why.
        #[source]
        source: Box<ProtocolError>,
    },
}

impl ProtocolError {
    /// `self` as the failure of stage `stage`.
    pub fn in_stage(self, stage: &'static str) -> Self {
        ProtocolError::Stage { stage, source: Box::new(self) }
    }

    /// The error inside a host's [`ProtocolError::Stage`] wrapping.
    pub fn root(&self) -> &ProtocolError {
        match self {
            ProtocolError::Stage { source, .. } => source.root(),
            other => other,
        }
    }

    /// The transport error at the root, if any.
    pub fn transport(&self) -> Option<&TransportError> {
        match self.root() {
            ProtocolError::Transport(error) => Some(error),
            _ => None,
        }
    }

    /// True when the root is the estimator's own finding that the filter diverged (not a
    /// consequence of another stage failing).
    pub fn is_divergence(&self) -> bool {
        matches!(self.root(), ProtocolError::Diverged(_) | ProtocolError::Calibration(_))
    }
}
