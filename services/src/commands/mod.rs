//! One module per `sinscal` subcommand; `bin/sinscal.rs` only parses and dispatches.

pub mod calibrate;
pub mod compensate;
pub mod config;
pub mod convert;
pub mod latency;
pub mod multipose;
pub mod noise;
pub mod output;
pub mod plan;
pub mod simulate;
