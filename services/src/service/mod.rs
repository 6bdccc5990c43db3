//! The service runtime: one stage per process ([`entry`], what the `sinscal-<service>`
//! binaries run), the supervisor that starts a pipeline of them ([`pipeline_run`]), real-time
//! scheduling, the estimator's live views and history, online calibration's buffer, the
//! replayed recording, the Zenoh bridge and the diagnostics' logging.

pub mod args;
pub mod bridge;
pub mod entry;
pub mod history_writer;
pub mod live_publisher;
pub mod logging;
pub mod online_buffer;
pub mod pipeline_run;
pub mod realtime;
pub mod replay;
pub mod roles;
