//! # sinscal — systematic calibration of an RLG strapdown INS
//!
//! The core engine: units and the Earth model, the 24-parameter sensor error model,
//! excitation schemes and the true motion, the IMU simulator, self-alignment, ENU
//! strapdown mechanization, the 33-state Kalman filter and the multi-pass calibration
//! loop. Pure and deterministic: no IPC, no threads, no printing. Each pipeline stage
//! is a plain struct with a per-sample method:
//!
//! | stage | type | per sample |
//! |---|---|---|
//! | source | [`simulator::ImuSimulator`] | `next_sample() -> ImuSample` |
//! | compensator | [`compensator::Compensator`] | `process(&ImuSample) -> ImuSample` |
//! | navigator | [`navigator::Navigator`] | `process(&ImuSample) -> NavSample` |
//! | estimator | [`estimator::Estimator`] | `process(&NavSample)`, `finish() -> PassEstimate` |
//!
//! [`calibration::Calibration`] ties them into passes.

pub mod alignment;
pub mod attitude;
pub mod calibration;
pub mod compensator;
pub mod config;
pub mod earth;
pub mod errors;
pub mod estimator;
pub mod filter;
pub mod mechanization;
pub mod messages;
pub mod navigator;
pub mod plan;
pub mod recording;
pub mod report;
pub mod scheme;
pub mod simulator;
pub mod trajectory;
pub mod units;
pub mod validation;
