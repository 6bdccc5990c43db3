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
//! | source | [`motion::simulator::ImuSimulator`] | `next_sample() -> ImuSample` |
//! | compensator | [`stages::compensator::Compensator`] | `process(&ImuSample) -> ImuSample` |
//! | navigator | [`stages::navigator::Navigator`] | `process(&ImuSample) -> NavSample` |
//! | estimator | [`stages::estimator::Estimator`] | `process(&NavSample)`, `finish() -> PassEstimate` |
//!
//! [`calibration::Calibration`] ties them into passes.

pub mod calibration;
pub mod config;
pub mod filter;
pub mod maths;
pub mod model;
pub mod motion;
pub mod navigation;
pub mod output_file;
pub mod recording;
pub mod report;
pub mod stages;
