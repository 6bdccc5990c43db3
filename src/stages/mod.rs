//! The pipeline stages as plain structs with a per-sample method (compensator, navigator,
//! estimator) and the fixed-size messages they exchange.

pub mod adequacy;
pub mod compensator;
pub mod estimator;
pub mod messages;
pub mod navigator;
pub mod rate;
