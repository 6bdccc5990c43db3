//! The maths every other module stands on: SI units and conversions, the Earth model
//! (gravity, rotation, radii), attitude (rotation matrices, quaternions, Euler angles).

pub mod attitude;
pub mod chi_square;
pub mod earth;
pub mod units;
