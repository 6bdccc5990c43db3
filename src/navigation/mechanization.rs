//! ENU strapdown mechanization for a base that does not travel (SPEC section 4).
//!
//! Each update runs, in this order (KF-GINS style): velocity from the attitude at the
//! start of the interval, then position (held: the base does not travel, so latitude,
//! longitude and the surveyed height stay put and the vertical channel cannot
//! diverge), then attitude.
//!
//! Velocity, with `dtheta_k`, `dvel_k` the increments of this sample and `k-1` the last:
//!
//! ```text
//! dvel_sf^b = dvel + 1/2 dtheta x dvel                                  (rotation)
//!           + 1/12 (dtheta_{k-1} x dvel_k + dvel_{k-1} x dtheta_k)       (sculling)
//!           + 1/6 dtheta x (dtheta x dvel)                              (second order)
//! v_k = v_{k-1} + (I - 1/2 [zeta x]) C_b^n(k-1) dvel_sf^b + (g^n - (2 w_ie^n + w_en^n) x v) dt
//! ```
//!
//! with `zeta = w_in^n dt` the turn of the navigation frame. The second-order term
//! completes the series `(I + A/2 + A^2/12) dvel`, `A = [dtheta x]`, that a constant
//! rate gives exactly; leaving it out drifts the velocity by about 1.6e-3 m/s over the
//! paper scheme. Attitude, with the two-sample coning correction:
//!
//! ```text
//! phi = dtheta_k + 1/12 dtheta_{k-1} x dtheta_k
//! q_b^n(k) = q(-zeta) * q_b^n(k-1) * q(phi)
//! ```

use nalgebra::{Matrix3, UnitQuaternion, Vector3};

use crate::attitude::{quaternion_from_rotation_vector, skew};
use crate::earth::Earth;

/// Rotation- and sculling-compensated velocity increment in the body frame at the
/// start of the interval, `dvel_sf^b` above. Shared by navigation and alignment.
pub fn body_velocity_increment(dtheta: &Vector3<f64>, dvel: &Vector3<f64>, previous_dtheta: &Vector3<f64>, previous_dvel: &Vector3<f64>) -> Vector3<f64> {
    let rotation = 0.5 * dtheta.cross(dvel);
    let sculling = (previous_dtheta.cross(dvel) + previous_dvel.cross(dtheta)) / 12.0;
    let second_order = dtheta.cross(&dtheta.cross(dvel)) / 6.0;
    dvel + rotation + sculling + second_order
}

/// Coning-corrected rotation vector of the body over the interval, `phi` above.
pub fn body_rotation_vector(dtheta: &Vector3<f64>, previous_dtheta: &Vector3<f64>) -> Vector3<f64> {
    dtheta + previous_dtheta.cross(dtheta) / 12.0
}

/// The navigation state and the last increments the corrections need.
#[derive(Clone, Debug)]
pub struct Strapdown {
    earth: Earth,
    q_bn: UnitQuaternion<f64>,
    v_n: Vector3<f64>,
    previous_dtheta: Vector3<f64>,
    previous_dvel: Vector3<f64>,
}

impl Strapdown {
    /// Start navigating from attitude `q_bn` and velocity `v_n`. The first update has no
    /// previous increments and so no coning or sculling term; pass the last alignment
    /// increments with [`Self::with_previous_increments`] to keep the series continuous.
    pub fn new(earth: Earth, q_bn: UnitQuaternion<f64>, v_n: Vector3<f64>) -> Self {
        Strapdown { earth, q_bn, v_n, previous_dtheta: Vector3::zeros(), previous_dvel: Vector3::zeros() }
    }

    /// Seed the coning and sculling terms with the increments just before the start.
    pub fn with_previous_increments(mut self, dtheta: Vector3<f64>, dvel: Vector3<f64>) -> Self {
        self.previous_dtheta = dtheta;
        self.previous_dvel = dvel;
        self
    }

    /// Attitude `q_b^n`.
    pub fn q_bn(&self) -> UnitQuaternion<f64> {
        self.q_bn
    }

    /// Attitude matrix `C_b^n`.
    pub fn c_bn(&self) -> Matrix3<f64> {
        self.q_bn.to_rotation_matrix().into_inner()
    }

    /// Velocity in ENU, m/s.
    pub fn v_n(&self) -> Vector3<f64> {
        self.v_n
    }

    /// The Earth model navigation runs on.
    pub fn earth(&self) -> &Earth {
        &self.earth
    }

    /// Move the navigation to another Earth model (a free-inertial navigator whose position
    /// drifts: the Earth rate, gravity and radii of the point it thinks it is at).
    pub fn set_earth(&mut self, earth: Earth) {
        self.earth = earth;
    }

    /// Remove estimated navigation errors (closed-loop feedback): with the filter's
    /// convention `C_b^n(computed) = (I - [phi x]) C_b^n(true)` and `dv = v(computed) - v(true)`,
    /// `q_b^n <- q(phi) q_b^n` and `v^n <- v^n - dv`.
    pub fn correct(&mut self, phi: &Vector3<f64>, dv: &Vector3<f64>) {
        self.q_bn = UnitQuaternion::new_normalize((quaternion_from_rotation_vector(phi) * self.q_bn).into_inner());
        self.v_n -= dv;
    }

    /// Hold the vertical channel: zero the Up velocity (the height is fixed at the surveyed
    /// value, as a still test or a baro-held vertical channel does; undamped, it diverges).
    pub fn hold_vertical_channel(&mut self) {
        self.v_n.z = 0.0;
    }

    /// Advance by one sample of increments `dtheta` (rad), `dvel` (m/s) over `dt` (s).
    pub fn update(&mut self, dtheta: &Vector3<f64>, dvel: &Vector3<f64>, dt: f64) {
        let w_ie_n = self.earth.w_ie_n;
        let w_en_n = self.earth.w_en_n(&self.v_n);
        let zeta = self.earth.nav_frame_turn(&self.v_n, dt);

        // 1. Velocity, from the attitude at the start of the interval.
        let dvel_sf_b = body_velocity_increment(dtheta, dvel, &self.previous_dtheta, &self.previous_dvel);
        let dvel_sf_n = (Matrix3::identity() - 0.5 * skew(&zeta)) * (self.q_bn * dvel_sf_b);
        let coriolis_and_gravity = self.earth.g_n() - (2.0 * w_ie_n + w_en_n).cross(&self.v_n);
        self.v_n += dvel_sf_n + coriolis_and_gravity * dt;

        // 2. Position: held at the surveyed point.

        // 3. Attitude.
        let phi = body_rotation_vector(dtheta, &self.previous_dtheta);
        let q_nn = quaternion_from_rotation_vector(&(-zeta));
        self.q_bn = UnitQuaternion::new_normalize((q_nn * self.q_bn * quaternion_from_rotation_vector(&phi)).into_inner());

        self.previous_dtheta = *dtheta;
        self.previous_dvel = *dvel;
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::attitude::axis_rotation;

    const DT_S: f64 = 0.01;

    /// Feed a still IMU at attitude `c_bn` (reading Earth rate and `-g^n`, plus a body
    /// specific-force error `df_b`) for `seconds`; the strapdown at the end.
    fn still(c_bn: Matrix3<f64>, df_b: Vector3<f64>, seconds: f64) -> Strapdown {
        let earth = Earth::at(34f64.to_radians(), 400.0);
        let q_bn = UnitQuaternion::from_matrix(&c_bn);
        let (w_b, f_b) = (c_bn.transpose() * earth.w_ie_n, c_bn.transpose() * -earth.g_n() + df_b);
        let mut strapdown = Strapdown::new(earth, q_bn, Vector3::zeros()).with_previous_increments(w_b * DT_S, f_b * DT_S);
        for _ in 0..(seconds / DT_S).round() as usize {
            strapdown.update(&(w_b * DT_S), &(f_b * DT_S), DT_S);
        }
        strapdown
    }

    /// A still IMU, level or tilted, navigates at zero velocity and keeps its attitude for
    /// an hour: measured 5e-8 m/s and 2.7e-11 rad tilted, the rounding of 360,000 updates (a
    /// 1e-9 rad tilt error would give 3.5e-5 m/s).
    #[test]
    fn a_still_imu_stays_at_rest() {
        for c_bn in [Matrix3::identity(), axis_rotation(2, 0.7) * axis_rotation(0, 0.2) * axis_rotation(1, -0.4)] {
            let strapdown = still(c_bn, Vector3::zeros(), 3600.0);
            assert!(strapdown.v_n().amax() < 1e-7, "v = {:?} m/s", strapdown.v_n());
            assert!((strapdown.c_bn() - c_bn).amax() < 1e-10, "attitude moved by {:e}", (strapdown.c_bn() - c_bn).amax());
        }
    }

    /// A constant East specific-force error `b` on a level IMU, over a time far shorter
    /// than the Schuler period: `v_E = b t`, and the Coriolis term `-2 w_ie x v` turns it
    /// into `v_N = -W sin L b t^2`, `v_U = W cos L b t^2` (higher orders are `W t` and
    /// `t^2 g / R` smaller).
    #[test]
    fn a_constant_specific_force_error_integrates_in_closed_form() {
        let (b, t) = (1e-3, 10.0);
        let strapdown = still(Matrix3::identity(), Vector3::new(b, 0.0, 0.0), t);
        let (v, w_ie) = (strapdown.v_n(), strapdown.earth().w_ie_n);
        let expected = Vector3::new(b * t, -w_ie.z * b * t * t, w_ie.y * b * t * t);
        // Measured: v_E 2.6e-5 low (the Schuler term g b t^3 / 6R), v_N and v_U 1e-3 (W t).
        for (axis, tolerance) in [(0, 1e-4), (1, 1e-2), (2, 1e-2)] {
            assert!((v[axis] - expected[axis]).abs() < tolerance * expected[axis].abs(), "v = {v:?}, expected {expected:?}");
        }
    }
}
