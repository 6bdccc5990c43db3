//! The units the noise terms are reported in, per sensor kind: `sinscal noise`'s table and
//! JSON, and the scale of its Allan deviation plots.

use sinscal::maths::units::{ARCSEC, DEG_PER_H, DEG_PER_SQRT_H, MICRO_G, MICRO_G_PER_SQRT_HZ};

/// A sensor kind's report units: the scale from SI and the unit's name.
pub struct Units {
    /// Allan deviation and bias terms (rad/s or m/s^2 -> deg/h or ug).
    pub rate: (f64, &'static str, &'static str),
    /// White noise density: config-key unit, name, JSON key.
    pub white: (f64, &'static str, &'static str),
    /// Rate random walk (per sqrt(h)).
    pub walk: (f64, &'static str, &'static str),
    /// Quantization.
    pub quantum: (f64, &'static str, &'static str),
}

/// sqrt(3600 s per h): converts a term per sqrt(s) to the same per sqrt(h).
pub const SQRT_HOUR: f64 = 60.0;

/// Gyros: deg/h, deg/sqrt(h) (ARW), deg/h/sqrt(h), arcsec.
pub const GYRO_UNITS: Units = Units {
    rate: (1.0 / DEG_PER_H, "deg/h", "deg_per_h"),
    white: (1.0 / DEG_PER_SQRT_H, "deg/sqrt(h)", "arw_deg_per_sqrt_h"),
    walk: (SQRT_HOUR / DEG_PER_H, "deg/h/sqrt(h)", "rate_random_walk_deg_per_h_per_sqrt_h"),
    quantum: (1.0 / ARCSEC, "arcsec", "quantization_arcsec"),
};
/// Accelerometers: ug, ug/sqrt(Hz) (VRW: the config's unit; x 9.80665e-6 x 60 for m/s/sqrt(h)), ug/sqrt(h), m/s.
pub const ACCEL_UNITS: Units = Units {
    rate: (1.0 / MICRO_G, "ug", "ug"),
    white: (1.0 / MICRO_G_PER_SQRT_HZ, "ug/sqrt(Hz)", "vrw_ug_per_sqrt_hz"),
    walk: (SQRT_HOUR / MICRO_G, "ug/sqrt(h)", "rate_random_walk_ug_per_sqrt_h"),
    quantum: (1.0, "m/s", "quantization_m_per_s"),
};

/// The report units of `sensor`.
pub fn units(sensor: &str) -> &'static Units {
    if sensor.starts_with("gyro") {
        &GYRO_UNITS
    } else {
        &ACCEL_UNITS
    }
}
