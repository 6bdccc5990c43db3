//! The plain, fixed-size values that pass between pipeline stages.
//!
//! Every type here is `#[repr(C)]`, `Copy` and free of pointers, so a transport can
//! place it in shared memory as is. Frames and units are in the field names.

/// One IMU sample: the increments over the interval `(time_s - dt_s, time_s]`.
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq)]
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
}

/// What the navigator knows after one sample, and what the estimator needs from it.
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq)]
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
}
