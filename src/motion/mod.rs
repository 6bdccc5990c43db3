//! The true motion: excitation schemes (the turntable positions and swings), the trajectory
//! they describe, and the IMU simulator that turns it into raw increments.

pub mod scheme;
pub mod simulator;
pub mod temperature;
pub mod trajectory;
pub mod transient;
