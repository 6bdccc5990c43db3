//! The binaries' side of the sinscal pipeline: the command line, the service processes'
//! options and outputs, the supervisor's progress bars; the protocol and its hosts are in
//! `sinscal_pipeline::protocol` and `sinscal_pipeline::host`.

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
        cause.is::<sinscal::estimator::EstimatorError>()
            || cause.is::<sinscal::calibration::CalibrationError>()
            || cause.downcast_ref::<sinscal_pipeline::protocol::ProtocolError>().is_some_and(sinscal_pipeline::protocol::ProtocolError::is_divergence)
    })
}

/// The recorder's series in the result schema's form.
pub fn latency_summaries(recorder: &LatencyRecorder) -> BTreeMap<String, LatencySummary> {
    recorder.report().0
}
