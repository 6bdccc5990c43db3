//! Units at the public edges and the physical constants they rest on.
//!
//! Everything inside the library is SI (rad, s, m). These constants convert the
//! units the navigation community quotes parameters in (docs/src/conventions.md).
//!
//! ```
//! use sinscal::maths::units::{DEG_PER_H, PPM};
//! let bias_rad_per_s = 0.03 * DEG_PER_H;
//! assert!((bias_rad_per_s - 1.454441e-7).abs() < 1e-12);
//! assert_eq!(150.0 * PPM, 1.5e-4);
//! ```

use std::f64::consts::PI;

/// One degree in radians.
pub const DEG: f64 = PI / 180.0;
/// One arcsecond in radians.
pub const ARCSEC: f64 = DEG / 3600.0;
/// One hour in seconds.
pub const HOUR_S: f64 = 3600.0;
/// One degree per hour in rad/s.
pub const DEG_PER_H: f64 = DEG / HOUR_S;
/// One degree per square-root hour (angle random walk) in rad/sqrt(s).
pub const DEG_PER_SQRT_H: f64 = DEG / 60.0;
/// One part per million.
pub const PPM: f64 = 1e-6;
/// Standard gravity, which defines the g and ug units (not the local gravity).
pub const STANDARD_GRAVITY_M_PER_S2: f64 = 9.80665;
/// One micro-g in m/s^2.
pub const MICRO_G: f64 = 1e-6 * STANDARD_GRAVITY_M_PER_S2;
/// One ug/sqrt(Hz) (velocity random walk) in m/s/sqrt(s).
pub const MICRO_G_PER_SQRT_HZ: f64 = MICRO_G;
/// The accelerometer quadratic unit of docs/src/conventions.md, 1e-6 s^2/m, in s^2/m.
pub const MICRO_S2_PER_M: f64 = 1e-6;
