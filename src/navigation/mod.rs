//! Strapdown navigation: coarse and fine self-alignment, ENU mechanization, and the free-inertial
//! navigation check of a calibration (`sinscal navigate`).

pub mod alignment;
pub mod mechanization;
pub mod validation;
