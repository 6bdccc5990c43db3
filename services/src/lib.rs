//! The hosts of the sinscal pipeline: the stage loops (shared by every transport), the
//! threads host, the iceoryx2 service processes, and the supervisor that runs them.

pub mod montecarlo;
pub mod plan;
pub mod process;
pub mod replay;
pub mod stages;
pub mod supervise;
pub mod threads;

use std::collections::BTreeMap;

use sinscal::report::LatencySummary;
use sinscal_pipeline::latency::LatencyRecorder;

/// True when `error` is the estimator's own finding that the filter diverged (not a
/// consequence of another stage failing): the root cause to report on every transport.
pub fn is_divergence(error: &anyhow::Error) -> bool {
    error.chain().any(|cause| cause.is::<sinscal::estimator::EstimatorError>() || cause.is::<sinscal::calibration::CalibrationError>())
}

/// The recorder's series in the result schema's form.
pub fn latency_summaries(recorder: &LatencyRecorder) -> BTreeMap<String, LatencySummary> {
    recorder.report().0.into_iter().map(|(key, s)| (key, LatencySummary { count: s.count, p50: s.p50, p99: s.p99, p999: s.p999, max: s.max })).collect()
}
