//! The velocity measurement update of [`CalibrationFilter`], with the extended model's
//! off-centre rows: Cholesky of the innovation covariance, the gain, the Joseph form.

use nalgebra::{Matrix3, SMatrix, Vector3};

use super::kernels::{joseph_in_place, mul, mul_transpose, with_avx2};
use super::{CalibrationFilter, FilterError};
use crate::model::layout::{has_geometry, CENTRE, DV, NAV_STATE_COUNT, PHI};

/// The extended model's measurement rows besides the velocity error's identity, for the
/// navigated velocity with the accumulated offset's velocity `u = C_b^n (w_nb^b x l_acc)` taken
/// out. With `C_b^n(computed) = (I - [phi x]) C_b^n(true)`, the true offset velocity is
/// `(I + [phi x]) C_b^n (w x (l_acc + dl))`, so `z = dv + C_b^n [w x] dl + phi x u` to first
/// order: the attitude error turns the offset velocity.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct OffCentreRows {
    /// `H_phi = -[u x]`, on the attitude error.
    pub attitude: Matrix3<f64>,
    /// `H_l = C_b^n [w_nb^b x]`, on the rotation-centre offset.
    pub centre: Matrix3<f64>,
}

impl<const N: usize, const P: usize> CalibrationFilter<N, P> {
    /// Measurement update with the navigator's velocity `z = v_n` (the velocity error,
    /// as the true velocity is zero): `H = [0 I 0]`, `S = H P H^T + R = L L^T` (Cholesky),
    /// `K = P H^T S^-1`, `x += K (z - H x)`, Joseph-form covariance.
    ///
    /// Returns the normalised innovation squared `NIS = nu^T S^-1 nu` (`nu = z - H x`),
    /// chi-square with 3 degrees of freedom while the filter is consistent. An `S` that is
    /// not finite or not positive definite is an error, never a skipped measurement.
    pub fn update(&mut self, z: &Vector3<f64>) -> Result<f64, FilterError> {
        self.update_off_centre(z, None)
    }

    /// [`Self::update`] with the extended model's off-centre terms (`z` already has the
    /// accumulated offset's velocity taken out): `H = [H_phi I 0 .. H_l]` with
    /// [`OffCentreRows`]. `None`: the paper's `H`.
    pub fn update_off_centre(&mut self, z: &Vector3<f64>, off_centre: Option<&OffCentreRows>) -> Result<f64, FilterError> {
        let centre = NAV_STATE_COUNT + CENTRE;
        let off_centre = off_centre.filter(|_| has_geometry(P));
        let mut h_p: SMatrix<f64, 3, N> = self.p.fixed_rows::<3>(DV).into_owned();
        let mut predicted = self.x.fixed_rows::<3>(DV).into_owned();
        if let Some(rows) = off_centre {
            h_p += rows.centre * self.p.fixed_rows::<3>(centre) + rows.attitude * self.p.fixed_rows::<3>(PHI);
            predicted += rows.centre * self.x.fixed_rows::<3>(centre) + rows.attitude * self.x.fixed_rows::<3>(PHI);
        }
        let mut s = h_p.fixed_columns::<3>(DV) + self.r;
        if let Some(rows) = off_centre {
            s += h_p.fixed_columns::<3>(centre) * rows.centre.transpose() + h_p.fixed_columns::<3>(PHI) * rows.attitude.transpose();
            s = 0.5 * (s + s.transpose());
        }
        let innovation = z - predicted;
        if !(s.iter().all(|v| v.is_finite()) && innovation.iter().all(|v| v.is_finite())) {
            return Err(FilterError::NotFinite { innovation_m_per_s: innovation.into(), variance_m2_per_s2: s.diagonal().into() });
        }
        let not_positive_definite = FilterError::NotPositiveDefinite { variance_m2_per_s2: s.diagonal().into() };
        let cholesky = s.cholesky().ok_or(not_positive_definite)?;
        let nis = innovation.dot(&cholesky.solve(&innovation));
        self.whitened_innovation = cholesky.l().solve_lower_triangular(&innovation).unwrap_or_default();
        // The gain keeps the closed-form 3x3 inverse of the (now known positive definite) S:
        // `K = (L L^T)^-1`-solved instead changes the estimates by up to 1e-8 relative
        // (rounding only), and this keeps them bit-identical with earlier results.
        let s_inv = s.try_inverse().ok_or(not_positive_definite)?;
        let k_gain: SMatrix<f64, N, 3> = h_p.transpose() * s_inv;
        self.x += k_gain * innovation;
        // (I - K H) P = P - K (H P) =: L; then times (I - K H)^T = L - (L H^T) K^T. L H^T needs
        // only L's columns under H (dv, and the attitude's and the centre offset's).
        // `P_{., first + m} - (K HP)_{., first + m}`, the sum over k in order (as `mul`).
        let l_columns = |first: usize| -> SMatrix<f64, N, 3> {
            SMatrix::from_fn(|i, m| {
                let j = first + m;
                self.p[(i, j)] - (k_gain[(i, 0)] * h_p[(0, j)] + k_gain[(i, 1)] * h_p[(1, j)] + k_gain[(i, 2)] * h_p[(2, j)])
            })
        };
        let mut l_h_t = l_columns(DV);
        if let Some(rows) = off_centre {
            l_h_t += mul_transpose(&l_columns(centre), &rows.centre) + mul_transpose(&l_columns(PHI), &rows.attitude);
        }
        let d = mul(&k_gain, &self.r) - l_h_t;
        with_avx2(|| joseph_in_place(&mut self.p, &k_gain, &h_p, &d));
        debug_assert!(self.p.diagonal().iter().all(|v| *v >= 0.0), "P lost its positive diagonal");
        Ok(nis)
    }
}
