//! The plain, fixed-size values that pass between pipeline stages.
//!
//! Every type here is `#[repr(C)]`, `Copy` and free of pointers, so a transport can
//! place it in shared memory as is. Frames and units are in the field names.

/// The temperature of a sample whose recording has none: NaN, which no thermometer reads.
pub const NO_TEMPERATURE_C: f64 = f64::NAN;

/// One IMU sample: the increments over the interval `(time_s - dt_s, time_s]`.
///
/// Two samples are equal when every field is, two unmeasured temperatures
/// ([`NO_TEMPERATURE_C`]) included; the default sample has none.
#[repr(C)]
#[derive(Clone, Copy, Debug)]
pub struct ImuSample {
    /// Sequence number within a pass, from 0.
    pub seq: u64,
    /// End of the sample interval, s.
    pub time_s: f64,
    /// Length of the sample interval, s.
    pub dt_s: f64,
    /// Angle increment `dtheta = integral of w_ib^b dt`, rad.
    pub dtheta_rad: [f64; 3],
    /// Velocity increment `dvel = integral of f^b dt`, m/s.
    pub dvel_m_per_s: [f64; 3],
    /// The IMU's temperature over the interval (a thermometer's reading, taken constant
    /// over one sample), deg C; [`NO_TEMPERATURE_C`] when the recording has none.
    pub temperature_c: f64,
}

impl Default for ImuSample {
    fn default() -> Self {
        ImuSample { seq: 0, time_s: 0.0, dt_s: 0.0, dtheta_rad: [0.0; 3], dvel_m_per_s: [0.0; 3], temperature_c: NO_TEMPERATURE_C }
    }
}

/// Equal temperatures: the same reading, or both unmeasured.
fn same_temperature(a: f64, b: f64) -> bool {
    a == b || (a.is_nan() && b.is_nan())
}

impl PartialEq for ImuSample {
    fn eq(&self, other: &Self) -> bool {
        (self.seq, self.time_s, self.dt_s, self.dtheta_rad, self.dvel_m_per_s) == (other.seq, other.time_s, other.dt_s, other.dtheta_rad, other.dvel_m_per_s)
            && same_temperature(self.temperature_c, other.temperature_c)
    }
}

/// What the navigator knows after one sample, and what the estimator needs from it.
#[repr(C)]
#[derive(Clone, Copy, Debug)]
pub struct NavSample {
    /// Sequence number of the IMU sample this follows.
    pub seq: u64,
    /// End of the sample interval, s.
    pub time_s: f64,
    /// Length of the sample interval, s.
    pub dt_s: f64,
    /// 1 once aligned and navigating; 0 while the alignment window is still filling.
    pub navigating: u32,
    /// Explicit padding so the layout has no hidden bytes.
    pub reserved: u32,
    /// Attitude quaternion `q_b^n` (w, x, y, z) at `time_s`.
    pub q_bn: [f64; 4],
    /// Velocity in ENU at `time_s`, m/s (the velocity error, as the true velocity is zero).
    pub v_n_m_per_s: [f64; 3],
    /// Compensated angle increment of this sample, rad.
    pub dtheta_rad: [f64; 3],
    /// Compensated velocity increment of this sample, m/s.
    pub dvel_m_per_s: [f64; 3],
    /// The IMU sample's temperature, deg C ([`NO_TEMPERATURE_C`] when not measured).
    pub temperature_c: f64,
}

impl Default for NavSample {
    fn default() -> Self {
        NavSample {
            seq: 0,
            time_s: 0.0,
            dt_s: 0.0,
            navigating: 0,
            reserved: 0,
            q_bn: [0.0; 4],
            v_n_m_per_s: [0.0; 3],
            dtheta_rad: [0.0; 3],
            dvel_m_per_s: [0.0; 3],
            temperature_c: NO_TEMPERATURE_C,
        }
    }
}

impl PartialEq for NavSample {
    fn eq(&self, other: &Self) -> bool {
        (self.seq, self.time_s, self.dt_s, self.navigating, self.reserved, self.q_bn, self.v_n_m_per_s, self.dtheta_rad, self.dvel_m_per_s)
            == (other.seq, other.time_s, other.dt_s, other.navigating, other.reserved, other.q_bn, other.v_n_m_per_s, other.dtheta_rad, other.dvel_m_per_s)
            && same_temperature(self.temperature_c, other.temperature_c)
    }
}
