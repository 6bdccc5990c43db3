//! Strapdown navigation: coarse and fine self-alignment, and ENU mechanization.

pub mod alignment;
pub mod mechanization;
