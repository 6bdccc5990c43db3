//! The hosts of the sinscal pipeline: the stage loops (shared by every transport), the
//! threads host, the iceoryx2 service processes, and the supervisor that runs them.

pub mod args;
pub mod bridge;
pub mod calibration_file;
pub mod commands;
pub mod export;
pub mod history;
pub mod live;
pub mod monitor;
pub mod montecarlo;
pub mod navigate;
pub mod online;
pub mod plots;
pub mod process;
pub mod progress;
pub mod provenance;
pub mod replay;
pub mod report;
pub mod rt;
pub mod stages;
pub mod supervise;
pub mod threads;

// `sinscal plan` moved to `commands::plan`; its old path stays valid.
pub use commands::plan;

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
    recorder.report().0
}
