//! The sensor error model (SPEC section 2) and the one table of the filter's state layout
//! (SPEC section 5) that the filter, the fold, the wire types and the report all read.

pub mod covariance;
pub mod errors;
pub mod geometry;
pub mod layout;
