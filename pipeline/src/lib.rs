//! The sinscal pipeline: the transport, the calibration protocol, and its hosts.
//!
//! The calibration pipeline runs as four stages, imu source -> compensator -> navigator ->
//! estimator, with a parameter-update back edge estimator -> compensator used at pass
//! boundaries (the closed loop of the systematic calibration). This crate carries messages between them:
//!
//! - [`stamps`]: per-message sequence number, pass and `CLOCK_MONOTONIC` time stamps;
//! - [`wire`]: the fixed-size `#[repr(C)]` message types ([`wire::Envelope`] and its
//!   payloads) and their iceoryx2 zero-copy marker;
//! - [`names`]: pipeline names and the service names / file prefixes scoped by them;
//! - [`transport`]: one [`transport::Sender`] / [`transport::Receiver`] interface over
//!   iceoryx2 ([`transport::ipc`]), crossbeam ([`transport::threads`]) and a plain
//!   in-process queue ([`transport::local`]);
//! - [`iox`]: the pipeline's iceoryx2 configuration, nodes and resource clean-up;
//! - [`termination`]: the signals that stop a stage cleanly;
//! - [`latency`]: hop / stage / end-to-end histograms from the stamps, the result's
//!   latency report and HdrHistogram interval logs;
//! - [`live`]: the running estimate and the pipeline's health for viewers (lossy services);
//! - [`topology`]: the four stages and their links by name;
//! - [`protocol`]: the stage loops as state machines, the envelope rules, typed errors;
//! - [`host`]: where the stages run, one file each (in-process, threads, processes, supervised).

#![warn(missing_docs)]

pub mod error;
pub mod host;
pub mod iox;
pub mod latency;
pub mod live;
pub mod names;
pub mod protocol;
pub mod run_state;
pub mod stamps;
pub mod termination;
pub mod topology;
pub mod transport;
pub mod wire;
