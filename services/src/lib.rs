//! The binaries' side of the sinscal pipeline, by role:
//!
//! - [`cli`]: the `sinscal` command tree (clap), each subcommand's options beside it in
//!   [`commands`];
//! - [`commands`]: one module per subcommand;
//! - [`options`]: the options several commands and services share (config overrides, how a
//!   recording is read, transports, site, verbosity);
//! - [`service`]: the service runtime (one stage per process, the supervisor starting them,
//!   real-time scheduling, live views, history, online buffer, replay, the Zenoh bridge);
//! - [`outputs`]: what the commands write (tables, HTML report, plots, provenance, the result
//!   file read back, progress bars).
//!
//! The protocol and its hosts are in `sinscal_pipeline::protocol` and `sinscal_pipeline::host`.

pub mod cli;
pub mod commands;
pub mod options;
pub mod outputs;
pub mod service;

use std::collections::BTreeMap;

use sinscal::report::LatencySummary;
use sinscal_pipeline::latency::LatencyRecorder;

/// True when `error` is the estimator's own finding that the filter diverged (not a
/// consequence of another stage failing): the root cause to report on every transport.
pub fn is_divergence(error: &anyhow::Error) -> bool {
    error.chain().any(|cause| {
        cause.is::<sinscal::stages::estimator::EstimatorError>()
            || cause.is::<sinscal::calibration::CalibrationError>()
            || cause.downcast_ref::<sinscal_pipeline::protocol::ProtocolError>().is_some_and(sinscal_pipeline::protocol::ProtocolError::is_divergence)
    })
}

/// The recorder's series in the result schema's form.
pub fn latency_summaries(recorder: &LatencyRecorder) -> BTreeMap<String, LatencySummary> {
    recorder.report().0
}
