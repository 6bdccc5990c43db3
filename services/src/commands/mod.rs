//! One module per `sinscal` subcommand; `bin/sinscal.rs` only parses and dispatches.

pub mod calibrate;
pub mod compensate;
pub mod config;
pub mod convert;
pub mod export;
pub mod latency;
pub mod monitor;
pub mod montecarlo;
pub mod navigate;
pub mod noise;
pub mod plan;
pub mod simulate;
pub mod thermal;
pub mod zenoh_key;
