//! Self-alignment from the IMU's own data over a still (or gently swinging) window
//! (docs/src/design.md, "Navigation"). No truth attitude enters here.
//!
//! * Analytic coarse alignment (static base): the mean specific force and mean rate
//!   over the window are the body-frame images of `-g^n` and `w_ie^n`; TRIAD with
//!   gravity as the primary vector gives `C_b^n`.
//! * Inertial-frame coarse alignment (swing base, works on a static one too): the
//!   swing rates dwarf the Earth rate, so instead integrate the specific force in the
//!   inertially frozen body frame b0, `V^{b0}(t) = int C_b^{b0} f^b dt`, and compare it
//!   with its analytic image in the frozen navigation frame n0,
//!   `V^{n0}(t) = int C_n^{n0}(tau) (0, 0, g) dtau`, at the middle and end of the window:
//!   TRIAD gives `C_{b0}^{n0}`, and `C_b^n(T) = C_{n0}^n(T) C_{b0}^{n0} C_b^{b0}(T)`.

use nalgebra::{Matrix3, Rotation3, UnitQuaternion, Vector3};

use crate::maths::attitude::quaternion_from_rotation_vector;
use crate::maths::earth::Earth;
use crate::navigation::mechanization::{body_rotation_vector, body_velocity_increment};

/// Which coarse alignment to run.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Deserialize, serde::Serialize)]
#[serde(rename_all = "lowercase")]
pub enum AlignmentMethod {
    /// Analytic (double-vector) alignment: static base only.
    Analytic,
    /// Inertial-frame alignment: static or swing base.
    Inertial,
}

/// Why an alignment could not produce an attitude.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum AlignmentError {
    #[error("alignment window is empty")]
    Empty,
    #[error("alignment vectors are parallel or zero ({0}): the window is too short or the data do not see the Earth rate")]
    Degenerate(&'static str),
}

/// The orthonormal triad `[r1, r2, r3]` of a primary and a secondary vector.
fn triad(primary: &Vector3<f64>, secondary: &Vector3<f64>, what: &'static str) -> Result<Matrix3<f64>, AlignmentError> {
    let r1 = primary.try_normalize(f64::MIN_POSITIVE).ok_or(AlignmentError::Degenerate(what))?;
    let r2 = primary.cross(secondary).try_normalize(f64::MIN_POSITIVE).ok_or(AlignmentError::Degenerate(what))?;
    let r3 = r1.cross(&r2);
    Ok(Matrix3::from_columns(&[r1, r2, r3]))
}

/// The rotation matrix taking frame-a vectors to frame-b vectors for two vector pairs.
fn triad_rotation(primary_a: &Vector3<f64>, secondary_a: &Vector3<f64>, primary_b: &Vector3<f64>, secondary_b: &Vector3<f64>) -> Result<Matrix3<f64>, AlignmentError> {
    Ok(triad(primary_b, secondary_b, "reference")? * triad(primary_a, secondary_a, "measured")?.transpose())
}

/// `int_0^t exp(tau [w x]) u dtau` for constant `w`: the integral of a vector fixed in a
/// frame turning at `w`, seen from where that frame stood at 0.
fn integral_of_rotating_vector(w: &Vector3<f64>, u: &Vector3<f64>, t: f64) -> Vector3<f64> {
    let rate = w.norm();
    let axis = w / rate;
    let parallel = axis * axis.dot(u);
    let perpendicular = u - parallel;
    let angle = rate * t;
    parallel * t + perpendicular * (angle.sin() / rate) + axis.cross(u) * ((1.0 - angle.cos()) / rate)
}

/// Accumulates an alignment window sample by sample.
///
/// ```
/// use sinscal::navigation::alignment::{AlignmentMethod, CoarseAlignment};
/// use sinscal::maths::earth::Earth;
/// let earth = Earth::at(0.6, 0.0);
/// let mut alignment = CoarseAlignment::new(AlignmentMethod::Analytic, earth, 10.0);
/// let dt = 0.01;
/// let f_b = [0.0, 0.0, earth.gravity_m_per_s2];
/// let w_b = [earth.w_ie_n.x, earth.w_ie_n.y, earth.w_ie_n.z];
/// while !alignment.is_complete() {
///     alignment.add(&w_b.map(|w| w * dt).into(), &f_b.map(|f| f * dt).into(), dt);
/// }
/// let q_bn = alignment.attitude().unwrap();
/// assert!(q_bn.angle() < 1e-9);
/// ```
#[derive(Clone, Debug)]
pub struct CoarseAlignment {
    method: AlignmentMethod,
    earth: Earth,
    window_s: f64,
    elapsed_s: f64,
    sum_dtheta: Vector3<f64>,
    sum_dvel: Vector3<f64>,
    q_b_b0: UnitQuaternion<f64>,
    v_b0: Vector3<f64>,
    midpoint: Option<(f64, Vector3<f64>)>,
    previous_dtheta: Vector3<f64>,
    previous_dvel: Vector3<f64>,
}

impl CoarseAlignment {
    /// An alignment over the first `window_s` seconds of data.
    pub fn new(method: AlignmentMethod, earth: Earth, window_s: f64) -> Self {
        CoarseAlignment {
            method,
            earth,
            window_s,
            elapsed_s: 0.0,
            sum_dtheta: Vector3::zeros(),
            sum_dvel: Vector3::zeros(),
            q_b_b0: UnitQuaternion::identity(),
            v_b0: Vector3::zeros(),
            midpoint: None,
            previous_dtheta: Vector3::zeros(),
            previous_dvel: Vector3::zeros(),
        }
    }

    /// True once the window is full (to within half a sample).
    pub fn is_complete(&self) -> bool {
        self.elapsed_s >= self.window_s - 1e-9
    }

    /// The last increments added, to seed the navigator's coning and sculling terms.
    pub fn last_increments(&self) -> (Vector3<f64>, Vector3<f64>) {
        (self.previous_dtheta, self.previous_dvel)
    }

    /// Add one sample of increments.
    pub fn add(&mut self, dtheta: &Vector3<f64>, dvel: &Vector3<f64>, dt: f64) {
        self.sum_dtheta += dtheta;
        self.sum_dvel += dvel;
        let dvel_sf = body_velocity_increment(dtheta, dvel, &self.previous_dtheta, &self.previous_dvel);
        self.v_b0 += self.q_b_b0 * dvel_sf;
        let phi = body_rotation_vector(dtheta, &self.previous_dtheta);
        self.q_b_b0 = UnitQuaternion::new_normalize((self.q_b_b0 * quaternion_from_rotation_vector(&phi)).into_inner());
        self.elapsed_s += dt;
        if self.midpoint.is_none() && self.elapsed_s >= 0.5 * self.window_s {
            self.midpoint = Some((self.elapsed_s, self.v_b0));
        }
        self.previous_dtheta = *dtheta;
        self.previous_dvel = *dvel;
    }

    /// The attitude `q_b^n` at the end of the data added so far.
    pub fn attitude(&self) -> Result<UnitQuaternion<f64>, AlignmentError> {
        if self.elapsed_s <= 0.0 {
            return Err(AlignmentError::Empty);
        }
        let up_force_n = Vector3::new(0.0, 0.0, self.earth.gravity_m_per_s2);
        let c_bn = match self.method {
            AlignmentMethod::Analytic => triad_rotation(&self.sum_dvel, &self.sum_dtheta, &up_force_n, &self.earth.w_ie_n)?,
            AlignmentMethod::Inertial => {
                let (t_mid, v_b0_mid) = self.midpoint.ok_or(AlignmentError::Degenerate("no midpoint"))?;
                let w_ie = &self.earth.w_ie_n;
                let v_n0_mid = integral_of_rotating_vector(w_ie, &up_force_n, t_mid);
                let v_n0_end = integral_of_rotating_vector(w_ie, &up_force_n, self.elapsed_s);
                let c_b0_n0 = triad_rotation(&self.v_b0, &v_b0_mid, &v_n0_end, &v_n0_mid)?;
                let c_n0_n = Rotation3::from_scaled_axis(-w_ie * self.elapsed_s).into_inner();
                c_n0_n * c_b0_n0 * self.q_b_b0.to_rotation_matrix().into_inner()
            }
        };
        // Both triads are orthonormal, so their product is a rotation to rounding.
        Ok(UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(c_bn)))
    }
}
