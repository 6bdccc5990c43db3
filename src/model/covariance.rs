//! The covariance of the estimate in the result's units (the schema's `covariance`), from the
//! filter's states, and the consistency measure `e^T P^-1 e` over it.

use nalgebra::{SMatrix, SVector};
use serde::{Deserialize, Serialize};

use crate::filter::{ExtendedParameterCovariance, ParameterCovariance, ThermalCovariance, ThermalCrossCovariance};
use crate::model::layout::THERMAL_STATE_COUNT;
use crate::model::thermal::{THERMAL_STATE_NAMES, THERMAL_STATE_UNITS};

use crate::model::errors::{SensorErrors, PARAMETER_NAMES};
use crate::model::geometry::GEOMETRY_STATE_NAMES;
use crate::model::layout::ERROR_STATE_COUNT;
use crate::model::layout::EXTENDED_PARAMETER_COUNT;
use crate::model::layout::GEOMETRY_STATE_COUNT;

/// A covariance over named parameters, in the result's units: `matrix[i][j]` is the
/// covariance of `parameters[i]` and `parameters[j]`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ResultCovariance {
    pub parameters: Vec<String>,
    pub matrix: Vec<Vec<f64>>,
}

/// `e^T P^-1 e` over the entries `observable` marks, with their block of the covariance
/// `covariance(i, j)` (the marginal covariance of those), and how many they are; `None` when
/// that block is not positive definite.
pub fn nees_over(covariance: impl Fn(usize, usize) -> f64, error: &[f64], observable: &[bool]) -> Option<(f64, usize)> {
    let kept: Vec<usize> = (0..error.len()).filter(|i| observable[*i]).collect();
    let p = nalgebra::DMatrix::from_fn(kept.len(), kept.len(), |i, j| covariance(kept[i], kept[j]));
    let e = nalgebra::DVector::from_iterator(kept.len(), kept.iter().map(|i| error[*i]));
    let cholesky = p.cholesky()?;
    Some((e.dot(&cholesky.solve(&e)), kept.len()))
}

/// What each of the 27 filter states alone becomes in the 24 result parameters (one entry
/// `1 / unit` per column, none for the three pinned states).
fn result_jacobian() -> SMatrix<f64, 24, ERROR_STATE_COUNT> {
    let mut jacobian = SMatrix::<f64, 24, ERROR_STATE_COUNT>::zeros();
    for state in 0..ERROR_STATE_COUNT {
        let mut unit = [0.0; ERROR_STATE_COUNT];
        unit[state] = 1.0;
        jacobian.set_column(state, &SVector::<f64, 24>::from(SensorErrors::from_state(&unit).to_parameters().to_array()));
    }
    jacobian
}

/// [`result_jacobian`] for the extended model's 37 parameter states: the ten geometry states
/// stay in SI after the 24.
fn extended_result_jacobian() -> SMatrix<f64, { 24 + GEOMETRY_STATE_COUNT }, EXTENDED_PARAMETER_COUNT> {
    let mut jacobian = SMatrix::<f64, { 24 + GEOMETRY_STATE_COUNT }, EXTENDED_PARAMETER_COUNT>::zeros();
    jacobian.fixed_view_mut::<24, ERROR_STATE_COUNT>(0, 0).copy_from(&result_jacobian());
    for i in 0..GEOMETRY_STATE_COUNT {
        jacobian[(24 + i, ERROR_STATE_COUNT + i)] = 1.0;
    }
    jacobian
}

impl ResultCovariance {
    /// The covariance of the 27 filter states (SI) mapped to the 24 result parameters:
    /// `J P J^T`, where column `j` of `J` is what state `j` alone becomes in result units
    /// (one entry `1 / unit`, none for the three pinned states).
    pub fn from_state(covariance_state: &ParameterCovariance) -> Self {
        let jacobian = result_jacobian();
        let matrix = jacobian * covariance_state * jacobian.transpose();
        ResultCovariance {
            parameters: PARAMETER_NAMES.iter().map(|(name, _)| name.to_string()).collect(),
            matrix: matrix.row_iter().map(|row| row.iter().copied().collect()).collect(),
        }
    }

    /// The covariance of the extended model's 37 parameter states (SI): the 24 as
    /// [`Self::from_state`], then the ten geometry states in SI (m, s), named
    /// [`GEOMETRY_STATE_NAMES`] after `Da_z`.
    pub fn from_extended_state(covariance_state: &ExtendedParameterCovariance) -> Self {
        let jacobian = extended_result_jacobian();
        let matrix = jacobian * covariance_state * jacobian.transpose();
        ResultCovariance {
            parameters: PARAMETER_NAMES.iter().map(|(name, _)| name.to_string()).chain(GEOMETRY_STATE_NAMES.iter().map(|name| name.to_string())).collect(),
            matrix: matrix.row_iter().map(|row| row.iter().copied().collect()).collect(),
        }
    }

    /// The same covariance with the twelve thermal states appended, named
    /// [`THERMAL_STATE_NAMES`] in the result's units per C: `thermal` their covariance (SI per
    /// C^2), `cross` that of the parameter states with them (the 27, then the geometry's ten
    /// when this covariance has them), mapped as [`Self::from_state`] maps the 27.
    pub fn with_thermal(self, cross: &ThermalCrossCovariance, thermal: &ThermalCovariance) -> Self {
        let per_unit = |i: usize| 1.0 / THERMAL_STATE_UNITS[i / 3].1;
        let cross_result = extended_result_jacobian() * cross;
        let n = self.parameters.len();
        let mut matrix = self.matrix;
        for (i, row) in matrix.iter_mut().enumerate() {
            row.extend((0..THERMAL_STATE_COUNT).map(|j| cross_result[(i, j)] * per_unit(j)));
        }
        for i in 0..THERMAL_STATE_COUNT {
            let row = (0..n).map(|j| cross_result[(j, i)] * per_unit(i)).chain((0..THERMAL_STATE_COUNT).map(|j| thermal[(i, j)] * per_unit(i) * per_unit(j)));
            matrix.push(row.collect());
        }
        let parameters = self.parameters.into_iter().chain(THERMAL_STATE_NAMES.iter().map(|name| name.to_string())).collect();
        ResultCovariance { parameters, matrix }
    }

    /// `e^T P^-1 e` over the first 24 (the paper's parameters), `None` when that block is
    /// not positive definite; with the extended model's geometry error `geometry` (SI, state
    /// order), over all 34.
    pub fn nees_with_geometry(&self, error: &[f64; 24], geometry: &[f64; GEOMETRY_STATE_COUNT]) -> Option<f64> {
        const N: usize = 24 + GEOMETRY_STATE_COUNT;
        // The leading block: the thermal states, when present, follow the geometry.
        if self.parameters.get(24).map(String::as_str) != Some(GEOMETRY_STATE_NAMES[0]) || self.matrix.len() < N || self.matrix.iter().any(|row| row.len() < N) {
            return None;
        }
        let p = SMatrix::<f64, N, N>::from_fn(|i, j| self.matrix[i][j]);
        let e = SVector::<f64, N>::from_fn(|i, _| if i < 24 { error[i] } else { geometry[i - 24] });
        let cholesky = p.cholesky()?;
        Some(e.dot(&cholesky.solve(&e)))
    }

    /// `e^T P^-1 e` for the error `e` (result units, [`PARAMETER_NAMES`] order), by Cholesky;
    /// `None` when the covariance is not positive definite or not 24 x 24.
    pub fn nees(&self, error: &[f64; 24]) -> Option<f64> {
        if self.matrix.len() < 24 || self.matrix.iter().any(|row| row.len() < 24) {
            return None;
        }
        // The paper's 24 block (the marginal covariance of the 24 in an extended result).
        let p = SMatrix::<f64, 24, 24>::from_fn(|i, j| self.matrix[i][j]);
        let cholesky = p.cholesky()?;
        let e = SVector::<f64, 24>::from(*error);
        Some(e.dot(&cholesky.solve(&e)))
    }

    /// `e^T P^-1 e` over the parameters `observable` marks, with the marginal covariance of
    /// those (their block of `P`), and its degrees of freedom (how many). An honest filter
    /// makes it chi-square with that many degrees of freedom. The parameters a scheme leaves
    /// unobservable are left out: their posterior is their prior, so their error measures how
    /// far the IMU's true error is from the prior's mean, not whether the filter is honest
    /// (and a nearly singular direction of `P` would weigh that error without bound).
    /// `None` when that block is not positive definite.
    pub fn nees_observable(&self, error: &[f64; 24], observable: &[bool; 24]) -> Option<(f64, usize)> {
        if self.matrix.len() < 24 || self.matrix.iter().any(|row| row.len() < 24) {
            return None;
        }
        nees_over(|i, j| self.matrix[i][j], error, observable)
    }

    /// The correlation of parameters `i` and `j`.
    pub fn correlation(&self, i: usize, j: usize) -> f64 {
        self.matrix[i][j] / (self.matrix[i][i] * self.matrix[j][j]).sqrt()
    }
}
