//! The pipeline stages as plain structs with a per-sample method (compensator, navigator,
//! estimator) and the fixed-size messages they exchange.

pub mod adequacy;
pub mod compensator;
pub mod divergence;
pub mod estimator;
pub mod messages;
mod model_filter;
pub mod navigator;
pub mod rate;
