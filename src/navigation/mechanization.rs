//! ENU strapdown mechanization for a base that does not travel (docs/src/design.md, "Navigation").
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
//!           + 1/24 dtheta x (dtheta x (dtheta x dvel))                  (third order)
//! v_k = v_{k-1} + (I - 1/2 [zeta x]) C_b^n(k-1) dvel_sf^b + (g^n - (2 w_ie^n + w_en^n) x v) dt
//! ```
//!
//! with `zeta = w_in^n dt` the turn of the navigation frame ([`NavigationFrame`]: fixed at the
//! site, `w_en^n = 0`, when the position is held). A constant rate gives exactly
//! `dvel_sf^b = A (I - e^-A)^-1 dvel = (I + A/2 + A^2/12 - A^4/720 ..) dvel`, `A = [dtheta x]`
//! (the Bernoulli series: no odd term past the first). There the two-sample sculling term is
//! `A (I - e^A) dvel / 12 = -(A^2/12 + A^3/24 + ..) dvel` (`dvel_{k-1} = e^A dvel_k`), so the
//! second-order term `A^2/6` completes the `A^2/12` (without it the velocity drifts by about
//! 1.6e-3 m/s over the paper scheme) and the third-order term `A^3/24` cancels the sculling
//! term's. Without the third-order term a turn leaves `|w|^2 dt^3 / 24` times the velocity a
//! time offset of the accelerometers would (`dv' = tau (w_nb^n x f^n)`): 1.2 ns at 10 deg/s
//! and 100 Hz, 1.9e-8 m/s after a quarter turn about a level axis, which the extended model's
//! accelerometer-delay state took up.
//!
//! The two-sample sculling term is exact for a rate linear over the two samples; a curved
//! rate (`w = w_0 + w_1 s + w_2 s^2 / 2` from the start of the interval, `f` the force there)
//! leaves `w_2 x f dt^4 / 24` in `dvel_sf^b`, first order in the rate. On a swing of
//! frequency `Omega` (`w_2 = -Omega^2 w`) that is the velocity a time offset of
//! `-(Omega dt)^2 dt / 24` would give (-2.6e-8 s on the paper's 8 s swing at 100 Hz, the
//! navigated velocity's component in phase with the swing angle on error-free data), which
//! the extended model's accelerometer-delay state took up, setting its floor on clean swing data.
//! The second difference of the angle increments, `d2 = dtheta_k - 2 dtheta_{k-1} + dtheta_{k-2}
//! = w_2 dt^3 + O(dt^4)`, removes it in [`Strapdown::update`]:
//!
//! ```text
//! dvel_sf^b -= 1/24 d2 x dvel                                          (rate curvature)
//! ```
//!
//! (the first update after the alignment has no `dtheta_{k-2}` and takes `d2 = 0`). Attitude,
//! with the two-sample coning correction:
//!
//! ```text
//! phi = dtheta_k + 1/12 dtheta_{k-1} x dtheta_k
//! q_b^n(k) = q(-zeta) * q_b^n(k-1) * q(phi)
//! ```

use nalgebra::{Matrix3, UnitQuaternion, Vector3};

use crate::maths::attitude::{quaternion_from_rotation_vector, skew};
use crate::maths::earth::Earth;

/// Rotation- and sculling-compensated velocity increment in the body frame at the
/// start of the interval, `dvel_sf^b` above. Shared by navigation and alignment.
pub fn body_velocity_increment(dtheta: &Vector3<f64>, dvel: &Vector3<f64>, previous_dtheta: &Vector3<f64>, previous_dvel: &Vector3<f64>) -> Vector3<f64> {
    let rotation = 0.5 * dtheta.cross(dvel);
    let sculling = (previous_dtheta.cross(dvel) + previous_dvel.cross(dtheta)) / 12.0;
    let second_order = dtheta.cross(&dtheta.cross(dvel));
    let third_order = dtheta.cross(&second_order) / 24.0;
    dvel + rotation + sculling + second_order / 6.0 + third_order
}

/// The rate-curvature correction of `dvel_sf^b` (module doc): `-1/24 d2 x dvel`,
/// `d2 = dtheta_k - 2 dtheta_{k-1} + dtheta_{k-2}` (newest first in `dthetas`).
pub fn rate_curvature_correction(dthetas: [&Vector3<f64>; 3], dvel: &Vector3<f64>) -> Vector3<f64> {
    let second_difference = dthetas[0] - 2.0 * dthetas[1] + dthetas[2];
    -second_difference.cross(dvel) / 24.0
}

/// Coning-corrected rotation vector of the body over the interval, `phi` above.
pub fn body_rotation_vector(dtheta: &Vector3<f64>, previous_dtheta: &Vector3<f64>) -> Vector3<f64> {
    dtheta + previous_dtheta.cross(dtheta) / 12.0
}

/// The navigation frame the strapdown integrates in, and so how it turns.
///
/// A navigator whose position is held (the calibration: the base does not travel) navigates
/// in the local-level frame fixed at the surveyed site: `w_in^n = w_ie^n`. Its reference point
/// may still move, a few cm about the rotation centre when it is off it, and the transport
/// rate of that motion, `w_en^n = (-v_N / R_M, v_E / R_N, v_E tan L / R_N)`, would turn the
/// frame as if the site had moved while gravity stays the site's: a tilt of `|dr| / R` (9e-9
/// rad for 5.5 cm, 8e-8 m/s^2 of specific force) after every rotation, which the filter took
/// for accelerometer bias and quadratic errors (4.5e-3 % on the paper's static scheme with
/// the point 5.5 cm off the centre; 6.6e-5 % without the transport rate).
/// A navigator whose position is integrated (`validation`) navigates in the local-level frame
/// of its position: `w_in^n = w_ie^n + w_en^n`.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum NavigationFrame {
    /// Fixed at the surveyed site: no transport rate.
    SiteFixed,
    /// Local level at the navigated position: the transport rate of the velocity.
    LocalLevel,
}

/// The frame of the calibration's navigator and of the filter's model of it.
pub const CALIBRATION_FRAME: NavigationFrame = NavigationFrame::SiteFixed;

impl NavigationFrame {
    /// The frame's transport rate `w_en^n` at ground velocity `v_n`, rad/s.
    pub fn w_en_n(self, earth: &Earth, v_n: &Vector3<f64>) -> Vector3<f64> {
        match self {
            NavigationFrame::SiteFixed => Vector3::zeros(),
            NavigationFrame::LocalLevel => earth.w_en_n(v_n),
        }
    }

    /// The turn of the frame over `dt` at ground velocity `v_n`: `zeta = (w_ie^n + w_en^n) dt`,
    /// rad. Mechanization and the filter's midpoint attitude both take it from here, so they
    /// turn the frame by the same bits.
    pub fn turn(self, earth: &Earth, v_n: &Vector3<f64>, dt: f64) -> Vector3<f64> {
        (earth.w_ie_n + self.w_en_n(earth, v_n)) * dt
    }
}

/// The navigation state and the last increments the corrections need.
#[derive(Clone, Debug)]
pub struct Strapdown {
    earth: Earth,
    frame: NavigationFrame,
    q_bn: UnitQuaternion<f64>,
    v_n: Vector3<f64>,
    previous_dtheta: Vector3<f64>,
    previous_dvel: Vector3<f64>,
    /// `previous_dtheta` is a real sample's (not the zero a bare start has).
    has_previous: bool,
    /// `dtheta_{k-2}` for the rate-curvature correction; `None` until there is one.
    before_previous_dtheta: Option<Vector3<f64>>,
}

impl Strapdown {
    /// Start navigating from attitude `q_bn` and velocity `v_n`. The first update has no
    /// previous increments and so no coning or sculling term; pass the last alignment
    /// increments with [`Self::with_previous_increments`] to keep the series continuous.
    pub fn new(earth: Earth, frame: NavigationFrame, q_bn: UnitQuaternion<f64>, v_n: Vector3<f64>) -> Self {
        Strapdown { earth, frame, q_bn, v_n, previous_dtheta: Vector3::zeros(), previous_dvel: Vector3::zeros(), has_previous: false, before_previous_dtheta: None }
    }

    /// Seed the coning and sculling terms with the increments just before the start.
    pub fn with_previous_increments(mut self, dtheta: Vector3<f64>, dvel: Vector3<f64>) -> Self {
        self.previous_dtheta = dtheta;
        self.previous_dvel = dvel;
        self.has_previous = true;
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
        let w_en_n = self.frame.w_en_n(&self.earth, &self.v_n);
        let zeta = self.frame.turn(&self.earth, &self.v_n, dt);

        // 1. Velocity, from the attitude at the start of the interval.
        let mut dvel_sf_b = body_velocity_increment(dtheta, dvel, &self.previous_dtheta, &self.previous_dvel);
        if let Some(before_previous) = &self.before_previous_dtheta {
            dvel_sf_b += rate_curvature_correction([dtheta, &self.previous_dtheta, before_previous], dvel);
        }
        let dvel_sf_n = (Matrix3::identity() - 0.5 * skew(&zeta)) * (self.q_bn * dvel_sf_b);
        let coriolis_and_gravity = self.earth.g_n() - (2.0 * w_ie_n + w_en_n).cross(&self.v_n);
        self.v_n += dvel_sf_n + coriolis_and_gravity * dt;

        // 2. Position: held at the surveyed point.

        // 3. Attitude.
        let phi = body_rotation_vector(dtheta, &self.previous_dtheta);
        let q_nn = quaternion_from_rotation_vector(&(-zeta));
        self.q_bn = UnitQuaternion::new_normalize((q_nn * self.q_bn * quaternion_from_rotation_vector(&phi)).into_inner());

        self.before_previous_dtheta = self.has_previous.then_some(self.previous_dtheta);
        self.has_previous = true;
        self.previous_dtheta = *dtheta;
        self.previous_dvel = *dvel;
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::maths::attitude::axis_rotation;

    const DT_S: f64 = 0.01;

    /// Feed a still IMU at attitude `c_bn` (reading Earth rate and `-g^n`, plus a body
    /// specific-force error `df_b`) for `seconds`; the strapdown at the end.
    fn still(c_bn: Matrix3<f64>, df_b: Vector3<f64>, seconds: f64) -> Strapdown {
        let earth = Earth::at(34f64.to_radians(), 400.0);
        let q_bn = UnitQuaternion::from_matrix(&c_bn);
        let (w_b, f_b) = (c_bn.transpose() * earth.w_ie_n, c_bn.transpose() * -earth.g_n() + df_b);
        let mut strapdown = Strapdown::new(earth, NavigationFrame::SiteFixed, q_bn, Vector3::zeros()).with_previous_increments(w_b * DT_S, f_b * DT_S);
        for _ in 0..(seconds / DT_S).round() as usize {
            strapdown.update(&(w_b * DT_S), &(f_b * DT_S), DT_S);
        }
        strapdown
    }

    /// A still IMU, level or tilted, navigates at zero velocity and keeps its attitude for
    /// an hour: measured 5.6e-7 m/s and 2.7e-11 rad tilted, the rounding of 360,000 updates.
    /// In the frame fixed at the site no Schuler loop bounds the velocity a rounding tilt
    /// gives (`g eps t`, not `g eps sin(w_s t) / w_s`: 4.6x more after an hour; it was
    /// 5e-8 m/s with the transport rate). A 1e-9 rad tilt error would give 3.5e-5 m/s.
    #[test]
    fn a_still_imu_stays_at_rest() {
        for c_bn in [Matrix3::identity(), axis_rotation(2, 0.7) * axis_rotation(0, 0.2) * axis_rotation(1, -0.4)] {
            let strapdown = still(c_bn, Vector3::zeros(), 3600.0);
            assert!(strapdown.v_n().amax() < 1e-6, "v = {:?} m/s", strapdown.v_n());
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

    /// On a swing about a level axis (`theta = A sin(Omega t)`, the paper's 2 deg and 8 s;
    /// exact increments) the two-sample sculling term leaves `w_2 x f dt^4 / 24` a sample,
    /// a velocity in phase with the swing angle (8.8e-9 m/s); the rate-curvature correction
    /// removes it to the next order (8.8e-11 m/s).
    #[test]
    fn the_rate_curvature_correction_removes_the_sculling_error_on_a_swing() {
        let (amplitude, omega, g) = (2f64.to_radians(), std::f64::consts::TAU / 8.0, 9.8);
        let angle = |t: f64| amplitude * (omega * t).sin();
        let force = |t: f64| Vector3::new(-g * angle(t).sin(), 0.0, g * angle(t).cos());
        let simpson = |i: usize, n: usize| {
            if i == 0 || i == n {
                1.0
            } else if i % 2 == 1 {
                4.0
            } else {
                2.0
            }
        };
        let dvel = |k: i64| (0..=64).map(|i| force((k as f64 + i as f64 / 64.0) * DT_S) * simpson(i, 64) * DT_S / 192.0).sum::<Vector3<f64>>();
        let dtheta = |k: i64| Vector3::new(0.0, angle((k + 1) as f64 * DT_S) - angle(k as f64 * DT_S), 0.0);
        let (mut without, mut with) = ((Vector3::zeros(), 0.0f64), (Vector3::zeros(), 0.0f64));
        for k in 2..1602i64 {
            // The exact increment in the body frame at the start of the interval, and that frame.
            let (exact, c_bn) = (force(k as f64 * DT_S) * DT_S, axis_rotation(1, angle(k as f64 * DT_S)));
            let two_sample = body_velocity_increment(&dtheta(k), &dvel(k), &dtheta(k - 1), &dvel(k - 1));
            let corrected = two_sample + rate_curvature_correction([&dtheta(k), &dtheta(k - 1), &dtheta(k - 2)], &dvel(k));
            for ((velocity, worst), increment) in [(&mut without, two_sample), (&mut with, corrected)] {
                *velocity += c_bn * (increment - exact);
                *worst = worst.max(velocity.amax());
            }
        }
        assert!(without.1 > 5e-9 && with.1 < without.1 / 20.0, "without {:e} m/s, with {:e} m/s", without.1, with.1);
    }
}
