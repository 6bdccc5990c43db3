//! Attitude algebra on nalgebra static types: skew matrices, rotation vectors,
//! the project's Euler convention.
//!
//! Convention (docs/src/conventions.md): navigation frame ENU, attitude `C_b^n` maps body
//! vectors into the navigation frame, and
//! `C_b^n = Rz(psi) Rx(theta) Ry(gamma)` with heading `psi` about Up (positive turns
//! North toward West), pitch `theta` about x, roll `gamma` about y.
//!
//! ```
//! use sinscal::maths::attitude::{c_bn_from_euler, euler_from_c_bn, Euler};
//! let euler = Euler { heading_rad: 0.3, pitch_rad: -0.1, roll_rad: 0.2 };
//! let back = euler_from_c_bn(&c_bn_from_euler(&euler));
//! assert!((back.heading_rad - 0.3).abs() < 1e-15);
//! ```

use nalgebra::{Matrix3, Quaternion, UnitQuaternion, Vector3};

/// Euler angles in the convention of docs/src/conventions.md.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Euler {
    /// Heading psi, rad, about Up; positive turns North toward West.
    pub heading_rad: f64,
    /// Pitch theta, rad, about the body x axis.
    pub pitch_rad: f64,
    /// Roll gamma, rad, about the body y axis.
    pub roll_rad: f64,
}

/// The cross-product matrix: `skew(a) b = a x b`.
pub fn skew(a: &Vector3<f64>) -> Matrix3<f64> {
    Matrix3::new(0.0, -a.z, a.y, a.z, 0.0, -a.x, -a.y, a.x, 0.0)
}

/// Rotation matrix by `angle_rad` about coordinate axis `axis` (0 = x, 1 = y, 2 = z).
pub fn axis_rotation(axis: usize, angle_rad: f64) -> Matrix3<f64> {
    axis_rotation_of(axis, angle_rad.sin_cos())
}

/// [`axis_rotation`] from the angle's `(sin, cos)`.
pub fn axis_rotation_of(axis: usize, (s, c): (f64, f64)) -> Matrix3<f64> {
    match axis {
        0 => Matrix3::new(1.0, 0.0, 0.0, 0.0, c, -s, 0.0, s, c),
        1 => Matrix3::new(c, 0.0, s, 0.0, 1.0, 0.0, -s, 0.0, c),
        _ => Matrix3::new(c, -s, 0.0, s, c, 0.0, 0.0, 0.0, 1.0),
    }
}

/// `C_b^n = Rz(psi) Rx(theta) Ry(gamma)`.
pub fn c_bn_from_euler(euler: &Euler) -> Matrix3<f64> {
    c_bn_of(&EulerTrig::of(euler))
}

/// Largest offset [`sin_cos_offset`] takes by its series, rad: the truncation of the
/// series there is below 3e-18 relative, far under an ulp.
pub const SERIES_OFFSET_MAX_RAD: f64 = 0.1;

/// `(sin(a + x), cos(a + x))` from `(sin a, cos a)` and a small offset `x`, by angle addition:
/// `sin(a + x) = sin a + (sin a (cos x - 1) + cos a sin x)`,
/// `cos(a + x) = cos a + (cos a (cos x - 1) - sin a sin x)`, with `sin x` to `x^9` and
/// `cos x - 1` to `x^10` (Taylor; the first term left out is `x^11 / 11!`, under
/// 2.5e-18 relative for `|x| <=` [`SERIES_OFFSET_MAX_RAD`]). Within an ulp or two of libm's
/// `(a + x).sin_cos()` and several times cheaper; a larger offset takes libm's.
pub fn sin_cos_offset(a_rad: f64, (sin_a, cos_a): (f64, f64), x_rad: f64) -> (f64, f64) {
    if x_rad.abs() > SERIES_OFFSET_MAX_RAD {
        return (a_rad + x_rad).sin_cos();
    }
    let x2 = x_rad * x_rad;
    let sin_x = x_rad * (1.0 + x2 * (-1.0 / 6.0 + x2 * (1.0 / 120.0 + x2 * (-1.0 / 5040.0 + x2 * (1.0 / 362_880.0)))));
    let cos_x_minus_1 = x2 * (-0.5 + x2 * (1.0 / 24.0 + x2 * (-1.0 / 720.0 + x2 * (1.0 / 40_320.0 + x2 * (-1.0 / 3_628_800.0)))));
    (sin_a + (sin_a * cos_x_minus_1 + cos_a * sin_x), cos_a + (cos_a * cos_x_minus_1 - sin_a * sin_x))
}

/// `(sin, cos)` of each Euler angle, each computed once for [`c_bn_from_euler`] and
/// [`body_rate_from_euler_rates`] together.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct EulerTrig {
    pub heading: (f64, f64),
    pub pitch: (f64, f64),
    pub roll: (f64, f64),
}

impl EulerTrig {
    /// The sines and cosines of `euler`'s angles.
    pub fn of(euler: &Euler) -> Self {
        EulerTrig { heading: euler.heading_rad.sin_cos(), pitch: euler.pitch_rad.sin_cos(), roll: euler.roll_rad.sin_cos() }
    }

    /// The sines and cosines of `base + offset`, `self` being `base`'s, by [`sin_cos_offset`].
    pub fn offset(&self, base: &Euler, offset: &Euler) -> Self {
        EulerTrig {
            heading: sin_cos_offset(base.heading_rad, self.heading, offset.heading_rad),
            pitch: sin_cos_offset(base.pitch_rad, self.pitch, offset.pitch_rad),
            roll: sin_cos_offset(base.roll_rad, self.roll, offset.roll_rad),
        }
    }

    /// `C_b^n` of these angles ([`c_bn_from_euler`]).
    pub fn c_bn(&self) -> Matrix3<f64> {
        c_bn_of(self)
    }

    /// `C_n^b v = Ry(gamma)^T Rx(theta)^T Rz(psi)^T v`, one plane rotation at a time, without
    /// forming `C_b^n`.
    pub fn c_nb_mul(&self, v: &Vector3<f64>) -> Vector3<f64> {
        let v = axis_rotation_transpose_mul(2, self.heading, v);
        let v = axis_rotation_transpose_mul(0, self.pitch, &v);
        axis_rotation_transpose_mul(1, self.roll, &v)
    }

    /// `w_nb^b` of these angles changing at `rates` ([`body_rate_from_euler_rates`]).
    pub fn body_rate(&self, rates: &Euler) -> Vector3<f64> {
        body_rate_of(self, rates)
    }
}

/// `R_axis(angle)^T v` from the angle's `(sin, cos)`: [`axis_rotation`] transposed, applied
/// as one plane rotation.
pub fn axis_rotation_transpose_mul(axis: usize, (s, c): (f64, f64), v: &Vector3<f64>) -> Vector3<f64> {
    match axis {
        0 => Vector3::new(v.x, c * v.y + s * v.z, c * v.z - s * v.y),
        1 => Vector3::new(c * v.x - s * v.z, v.y, c * v.z + s * v.x),
        _ => Vector3::new(c * v.x + s * v.y, c * v.y - s * v.x, v.z),
    }
}

fn c_bn_of(trig: &EulerTrig) -> Matrix3<f64> {
    axis_rotation_of(2, trig.heading) * axis_rotation_of(0, trig.pitch) * axis_rotation_of(1, trig.roll)
}

/// Inverse of [`c_bn_from_euler`] for pitch inside (-90, 90) deg.
pub fn euler_from_c_bn(c_bn: &Matrix3<f64>) -> Euler {
    // With C = Rz Rx Ry: C[2][1] = sin(theta), C[2][0] = -cos(theta) sin(gamma),
    // C[2][2] = cos(theta) cos(gamma), C[0][1] = -sin(psi) cos(theta), C[1][1] = cos(psi) cos(theta).
    Euler { heading_rad: (-c_bn[(0, 1)]).atan2(c_bn[(1, 1)]), pitch_rad: c_bn[(2, 1)].clamp(-1.0, 1.0).asin(), roll_rad: (-c_bn[(2, 0)]).atan2(c_bn[(2, 2)]) }
}

/// Body angular rate `w_nb^b` of an attitude `Rz(psi) Rx(theta) Ry(gamma)` whose
/// Euler angles change at the given rates:
/// `w_nb^b = Ry^T Rx^T (0, 0, psi') + Ry^T (theta', 0, 0) + (0, gamma', 0)`.
pub fn body_rate_from_euler_rates(euler: &Euler, rates: &Euler) -> Vector3<f64> {
    body_rate_of(&EulerTrig::of(euler), rates)
}

fn body_rate_of(trig: &EulerTrig, rates: &Euler) -> Vector3<f64> {
    let (sin_theta, cos_theta) = trig.pitch;
    let (sin_gamma, cos_gamma) = trig.roll;
    Vector3::new(
        -cos_theta * sin_gamma * rates.heading_rad + cos_gamma * rates.pitch_rad,
        sin_theta * rates.heading_rad + rates.roll_rad,
        cos_theta * cos_gamma * rates.heading_rad + sin_gamma * rates.pitch_rad,
    )
}

/// The quaternion of a rotation vector, `q = (cos(|phi|/2), sin(|phi|/2) phi / |phi|)`.
pub fn quaternion_from_rotation_vector(phi: &Vector3<f64>) -> UnitQuaternion<f64> {
    let angle = phi.norm();
    let half = 0.5 * angle;
    // sin(x)/x to full precision near zero; the series is exact in f64 below 1e-4.
    let sin_half_over_angle = if angle < 1e-4 { 0.5 * (1.0 - half * half / 6.0) } else { half.sin() / angle };
    UnitQuaternion::new_unchecked(Quaternion::new(half.cos(), sin_half_over_angle * phi.x, sin_half_over_angle * phi.y, sin_half_over_angle * phi.z))
}

/// The rotation vector of a quaternion (inverse of [`quaternion_from_rotation_vector`]).
pub fn rotation_vector_from_quaternion(q: &UnitQuaternion<f64>) -> Vector3<f64> {
    q.scaled_axis()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn level_attitude_is_identity_and_heading_turns_north_to_west() {
        assert_eq!(c_bn_from_euler(&Euler::default()), Matrix3::identity());
        let c_bn = c_bn_from_euler(&Euler { heading_rad: 90f64.to_radians(), ..Euler::default() });
        // Body y (forward) points North at zero heading and West after +90 deg.
        let forward_n = c_bn * Vector3::y();
        assert!((forward_n - Vector3::new(-1.0, 0.0, 0.0)).norm() < 1e-15);
    }

    #[test]
    fn body_rate_matches_finite_difference() {
        let euler_at = |t: f64| Euler { heading_rad: 0.3 + 0.1 * t, pitch_rad: 0.2 - 0.05 * t, roll_rad: -0.4 + 0.07 * t };
        let rates = Euler { heading_rad: 0.1, pitch_rad: -0.05, roll_rad: 0.07 };
        let h = 1e-6;
        let c0 = c_bn_from_euler(&euler_at(-h));
        let c1 = c_bn_from_euler(&euler_at(h));
        let c = c_bn_from_euler(&euler_at(0.0));
        // C' = C [w x]  =>  [w x] = C^T C'.
        let w_skew = c.transpose() * (c1 - c0) / (2.0 * h);
        let w_fd = Vector3::new(w_skew[(2, 1)], w_skew[(0, 2)], w_skew[(1, 0)]);
        let w = body_rate_from_euler_rates(&euler_at(0.0), &rates);
        assert!((w - w_fd).norm() < 1e-9, "{w} vs {w_fd}");
    }

    #[test]
    fn rotation_vector_round_trip_small_and_large() {
        for phi in [Vector3::new(1e-9, -2e-9, 3e-9), Vector3::new(1e-3, 2e-3, -5e-4), Vector3::new(0.5, -1.0, 2.0)] {
            let q = quaternion_from_rotation_vector(&phi);
            assert!((q.quaternion().norm() - 1.0).abs() < 1e-15);
            assert!((rotation_vector_from_quaternion(&q) - phi).norm() < 1e-15 * (1.0 + phi.norm()));
            let expected = nalgebra::Rotation3::from_scaled_axis(phi);
            assert!((q.to_rotation_matrix().matrix() - expected.matrix()).norm() < 1e-15);
        }
    }

    /// The series angle addition stays within 2 ulp-scale units (2.3e-16 absolute, sines and
    /// cosines are at most 1) of libm across the series range, and takes libm's beyond it.
    #[test]
    fn sin_cos_offset_matches_libm() {
        let mut worst: f64 = 0.0;
        for a in [0.0, 1e-9, 0.3, -1.2, 2.5, 3.0, 123.4, -27_000.7] {
            for k in -200..=200 {
                let x = SERIES_OFFSET_MAX_RAD * f64::from(k) / 200.0;
                let (s, c) = sin_cos_offset(a, f64::sin_cos(a), x);
                let (s_ref, c_ref) = (a + x).sin_cos();
                // `a + x` itself rounds by half an ulp of |a + x|: the reference carries that much.
                let slack = 0.5 * f64::EPSILON * (a + x).abs();
                worst = worst.max(((s - s_ref).abs() - slack).max((c - c_ref).abs() - slack));
            }
        }
        assert!(worst < 2.3e-16, "worst {worst:e}");
        assert_eq!(sin_cos_offset(0.5, f64::sin_cos(0.5), 0.2), f64::sin_cos(0.7));
    }

    /// The plane rotations give the matrices' products.
    #[test]
    fn trig_products_match_the_matrices() {
        let euler = Euler { heading_rad: 0.3, pitch_rad: -0.1, roll_rad: 0.2 };
        let v = Vector3::new(0.4, -9.8, 2.0);
        let trig = EulerTrig::of(&euler);
        assert!((trig.c_nb_mul(&v) - c_bn_from_euler(&euler).transpose() * v).norm() < 1e-14);
        assert_eq!(trig.c_bn(), c_bn_from_euler(&euler));
        for axis in 0..3 {
            assert!((axis_rotation_transpose_mul(axis, 0.7f64.sin_cos(), &v) - axis_rotation(axis, 0.7).transpose() * v).norm() < 1e-14);
        }
    }

    #[test]
    fn skew_is_cross_product() {
        let a = Vector3::new(1.0, -2.0, 3.0);
        let b = Vector3::new(0.5, 4.0, -1.0);
        assert_eq!(skew(&a) * b, a.cross(&b));
    }
}
