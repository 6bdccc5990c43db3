//! The sensor error model (docs/src/design.md, "The sensor error model") and the one table of the filter's state layout
//! (docs/src/design.md, "The Kalman filter") that the filter, the fold, the wire types and the report all read.

pub mod covariance;
pub mod errors;
pub mod geometry;
pub mod layout;
pub mod thermal;
pub mod thermal_fit;
