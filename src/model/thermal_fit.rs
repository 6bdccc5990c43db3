//! A thermal model from calibrations made at several temperatures (a thermal chamber): each
//! of the 24 parameters as a polynomial of order `N` in the temperature's offset from a
//! reference, fitted by generalized least squares with each calibration's full covariance.
//!
//! Calibration `i` at temperature `T_i` gives the 24 `y_i` (result units) with covariance
//! `P_i`. With `d_i = T_i - T_ref` and `c_k` the 24 coefficients of `d^k`,
//!
//! ```text
//! y_i = A_i c + e_i,   A_i = [I, d_i I, ..., d_i^N I],   e_i ~ N(0, P_i)
//! c   = (sum A_i^T P_i^-1 A_i)^-1 sum A_i^T P_i^-1 y_i,   cov(c) = (sum A_i^T P_i^-1 A_i)^-1
//! chi^2 = sum r_i^T P_i^-1 r_i,  r_i = y_i - A_i c,  with 24 (M - N - 1) degrees of freedom
//! ```
//!
//! If the polynomial describes the parameters and the covariances are honest, `chi^2` is
//! chi-square distributed with those degrees of freedom; a larger one means the order is too
//! low or a calibration's sigma too small. The standardized residual of parameter `j` of
//! calibration `i` is `r_ij / sqrt(S_i,jj)`, `S_i = P_i - A_i cov(c) A_i^T` the covariance of
//! `r_i` (unit normal under the model): the largest names the parameter that does not fit.
//!
//! The offsets are scaled by their largest magnitude before the normal equations are formed
//! (a cubic over +-60 C spans 2e5 in `d^3`), and the coefficients scaled back.

use nalgebra::{DMatrix, DVector, SMatrix, SVector};

use crate::model::thermal::MAX_THERMAL_ORDER;

/// How many parameters are fitted: the 24 of the paper's model, in [`crate::model::errors::PARAMETER_NAMES`] order.
pub const FITTED_PARAMETERS: usize = 24;

/// Temperatures closer than this count as one when the distinct temperatures an order
/// needs are counted, deg C (a chamber holds its set point to about 0.1 C).
pub const DISTINCT_TEMPERATURE_C: f64 = 0.1;

/// The 24 parameters' covariance, result units.
pub type ParameterCovariance24 = SMatrix<f64, FITTED_PARAMETERS, FITTED_PARAMETERS>;

/// One calibration: its temperature, its 24 parameters and their covariance (result units).
#[derive(Clone, Debug, PartialEq)]
pub struct ThermalObservation {
    pub temperature_c: f64,
    pub estimate: [f64; FITTED_PARAMETERS],
    pub covariance: ParameterCovariance24,
}

/// The fitted polynomials (module doc).
#[derive(Clone, Debug, PartialEq)]
pub struct ThermalFit {
    /// `T_ref`, deg C.
    pub reference_c: f64,
    /// `N`.
    pub order: usize,
    /// `coefficients[k]`: the 24 coefficients of `(T - T_ref)^k`, result units per C^k
    /// (`coefficients[0]` the 24 at the reference).
    pub coefficients: Vec<[f64; FITTED_PARAMETERS]>,
    /// `cov(c)`, power-major: entry `24 k + j` is coefficient `k` of parameter `j`.
    pub covariance: DMatrix<f64>,
    /// `chi^2` of the fit.
    pub chi_square: f64,
    /// `24 (M - N - 1)`: zero when the polynomial interpolates (nothing to check it with).
    pub degrees_of_freedom: usize,
    /// Per calibration, the standardized residuals of the 24 (NaN when the fit interpolates).
    pub standardized_residuals: Vec<[f64; FITTED_PARAMETERS]>,
}

/// Why a fit cannot be made.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum ThermalFitError {
    #[error("order {0}: at most {MAX_THERMAL_ORDER}")]
    OrderTooHigh(usize),
    #[error("{results} calibration(s) for order {order}: a polynomial of order {order} needs at least {} (and {} to check the fit)", order + 1, order + 2)]
    TooFewResults { results: usize, order: usize },
    #[error(
        "the temperatures give {distinct} distinct value(s) (closer than {DISTINCT_TEMPERATURE_C} C count as one): order {order} needs {}",
        order + 1
    )]
    TooFewTemperatures { distinct: usize, order: usize },
    #[error("calibration {index}: temperature {value} is not a finite number")]
    NotFiniteTemperature { index: usize, value: f64 },
    #[error("calibration {index}: its covariance is not positive definite (a parameter with zero or negative variance)")]
    NotPositiveDefinite { index: usize },
    #[error("the normal equations are singular: the temperatures do not determine order {0}")]
    Singular(usize),
}

impl ThermalFit {
    /// The 1-sigma of each coefficient, `sigma[k][j]` as [`Self::coefficients`].
    pub fn sigma(&self) -> Vec<[f64; FITTED_PARAMETERS]> {
        (0..=self.order).map(|k| std::array::from_fn(|j| self.covariance[(FITTED_PARAMETERS * k + j, FITTED_PARAMETERS * k + j)].sqrt())).collect()
    }

    /// The covariance of the 24 at the reference (the block of `c_0`).
    pub fn covariance_at_reference(&self) -> ParameterCovariance24 {
        ParameterCovariance24::from_fn(|i, j| self.covariance[(i, j)])
    }

    /// Per parameter, the largest standardized residual in magnitude and the calibration it
    /// is in; `None` when the fit interpolates.
    pub fn worst_residuals(&self) -> Option<[(f64, usize); FITTED_PARAMETERS]> {
        (self.degrees_of_freedom > 0).then(|| {
            std::array::from_fn(|j| {
                self.standardized_residuals
                    .iter()
                    .enumerate()
                    .map(|(i, r)| (r[j], i))
                    .fold((0.0_f64, 0), |worst, (r, i)| if r.abs() > worst.0.abs() { (r, i) } else { worst })
            })
        })
    }
}

/// The distinct temperatures among `temperatures_c` ([`DISTINCT_TEMPERATURE_C`] apart).
fn distinct_temperatures(temperatures_c: &[f64]) -> usize {
    let mut sorted = temperatures_c.to_vec();
    sorted.sort_by(f64::total_cmp);
    sorted.windows(2).filter(|pair| pair[1] - pair[0] >= DISTINCT_TEMPERATURE_C).count() + usize::from(!sorted.is_empty())
}

/// Fit `observations` with polynomials of order `order` about `reference_c` (module doc).
pub fn fit(observations: &[ThermalObservation], order: usize, reference_c: f64) -> Result<ThermalFit, ThermalFitError> {
    const P: usize = FITTED_PARAMETERS;
    if order > MAX_THERMAL_ORDER {
        return Err(ThermalFitError::OrderTooHigh(order));
    }
    if observations.len() < order + 1 {
        return Err(ThermalFitError::TooFewResults { results: observations.len(), order });
    }
    if let Some((index, o)) = observations.iter().enumerate().find(|(_, o)| !o.temperature_c.is_finite()) {
        return Err(ThermalFitError::NotFiniteTemperature { index, value: o.temperature_c });
    }
    let temperatures: Vec<f64> = observations.iter().map(|o| o.temperature_c).collect();
    let distinct = distinct_temperatures(&temperatures);
    if distinct < order + 1 {
        return Err(ThermalFitError::TooFewTemperatures { distinct, order });
    }
    let scale = temperatures.iter().map(|t| (t - reference_c).abs()).fold(0.0, f64::max).max(1.0);
    let powers = |t: f64| -> Vec<f64> { (0..=order).scan(1.0, |p, _| Some(std::mem::replace(p, *p * (t - reference_c) / scale))).collect() };
    let n = P * (order + 1);
    let weights: Vec<ParameterCovariance24> = observations
        .iter()
        .enumerate()
        .map(|(index, o)| o.covariance.cholesky().map(|c| c.inverse()).ok_or(ThermalFitError::NotPositiveDefinite { index }))
        .collect::<Result<_, _>>()?;
    let mut normal = DMatrix::<f64>::zeros(n, n);
    let mut rhs = DVector::<f64>::zeros(n);
    for (o, w) in observations.iter().zip(&weights) {
        let u = powers(o.temperature_c);
        let wy = w * SVector::<f64, P>::from(o.estimate);
        for k in 0..=order {
            rhs.rows_mut(P * k, P).axpy(u[k], &wy, 1.0);
            for l in 0..=order {
                let mut block = normal.view_mut((P * k, P * l), (P, P));
                block += w * (u[k] * u[l]);
            }
        }
    }
    let cholesky = normal.cholesky().ok_or(ThermalFitError::Singular(order))?;
    let scaled = cholesky.solve(&rhs);
    let scaled_covariance = cholesky.inverse();
    let mut chi_square = 0.0;
    let mut standardized_residuals = Vec::with_capacity(observations.len());
    let interpolates = observations.len() == order + 1;
    for (o, w) in observations.iter().zip(&weights) {
        let u = powers(o.temperature_c);
        let mut predicted = SVector::<f64, P>::zeros();
        let mut predicted_covariance = ParameterCovariance24::zeros();
        for k in 0..=order {
            predicted.axpy(u[k], &scaled.rows(P * k, P), 1.0);
            for l in 0..=order {
                predicted_covariance += scaled_covariance.view((P * k, P * l), (P, P)) * (u[k] * u[l]);
            }
        }
        let residual = SVector::<f64, P>::from(o.estimate) - predicted;
        chi_square += residual.dot(&(w * residual));
        let residual_covariance = o.covariance - predicted_covariance;
        standardized_residuals.push(std::array::from_fn(|j| if interpolates { f64::NAN } else { residual[j] / residual_covariance[(j, j)].max(0.0).sqrt() }));
    }
    let unscale = |k: usize| scale.powi(-(k as i32));
    let coefficients = (0..=order).map(|k| std::array::from_fn(|j| scaled[P * k + j] * unscale(k))).collect();
    let covariance = DMatrix::from_fn(n, n, |a, b| scaled_covariance[(a, b)] * unscale(a / P) * unscale(b / P));
    Ok(ThermalFit {
        reference_c,
        order,
        coefficients,
        covariance,
        chi_square: if interpolates { 0.0 } else { chi_square },
        degrees_of_freedom: P * (observations.len() - order - 1),
        standardized_residuals,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn diagonal(sigma: f64) -> ParameterCovariance24 {
        ParameterCovariance24::identity() * (sigma * sigma)
    }

    /// Noise-free points of a cubic are fitted exactly by order 3 (chi-square ~ 0), the
    /// coefficients' sigma is the one of the closed form for two points (order 1), and too
    /// few results, temperatures or an order 4 are refused.
    #[test]
    fn exact_data_are_recovered_and_bad_inputs_refused() {
        let truth = |t: f64, j: usize| 1.0 + j as f64 + 0.3 * (t - 25.0) - 0.02 * (t - 25.0).powi(2) + 1e-4 * (t - 25.0).powi(3);
        let at = |t: f64| ThermalObservation { temperature_c: t, estimate: std::array::from_fn(|j| truth(t, j)), covariance: diagonal(0.1) };
        let observations: Vec<_> = [-20.0, 0.0, 25.0, 45.0, 70.0].into_iter().map(at).collect();
        let fitted = fit(&observations, 3, 25.0).unwrap();
        assert_eq!(fitted.degrees_of_freedom, 24);
        assert!(fitted.chi_square < 1e-12, "{}", fitted.chi_square);
        for j in 0..24 {
            assert!((fitted.coefficients[0][j] - (1.0 + j as f64)).abs() < 1e-9);
            assert!(
                (fitted.coefficients[1][j] - 0.3).abs() < 1e-9 && (fitted.coefficients[2][j] + 0.02).abs() < 1e-11 && (fitted.coefficients[3][j] - 1e-4).abs() < 1e-12
            );
        }
        // Two points at 25 +- 10 C, sigma 0.1: the slope's sigma is sqrt(2) 0.1 / 20.
        let line = fit(&[at(15.0), at(35.0)], 1, 25.0).unwrap();
        assert_eq!(line.degrees_of_freedom, 0);
        assert!((line.sigma()[1][0] - 2f64.sqrt() * 0.1 / 20.0).abs() < 1e-15);
        assert!(line.worst_residuals().is_none());
        assert_eq!(fit(&observations, 4, 25.0), Err(ThermalFitError::OrderTooHigh(4)));
        assert_eq!(fit(&observations[..2], 2, 25.0), Err(ThermalFitError::TooFewResults { results: 2, order: 2 }));
        assert_eq!(fit(&[at(20.0), at(20.05), at(30.0)], 2, 25.0), Err(ThermalFitError::TooFewTemperatures { distinct: 2, order: 2 }));
        let mut singular = at(30.0);
        singular.covariance[(3, 3)] = 0.0;
        assert_eq!(fit(&[at(20.0), singular], 1, 25.0), Err(ThermalFitError::NotPositiveDefinite { index: 1 }));
    }

    /// A linear fit of quadratic data with small sigma: a chi-square far beyond its degrees
    /// of freedom and the bent parameter named as the worst.
    #[test]
    fn a_polynomial_of_too_low_an_order_shows_in_chi_square() {
        let observations: Vec<_> = [0.0, 20.0, 40.0, 60.0]
            .into_iter()
            .map(|t| ThermalObservation {
                temperature_c: t,
                estimate: std::array::from_fn(|j| if j == 7 { 0.01 * (t - 30.0).powi(2) } else { 0.0 }),
                covariance: diagonal(0.1),
            })
            .collect();
        let fitted = fit(&observations, 1, 25.0).unwrap();
        assert!(fitted.chi_square > 1e3, "{}", fitted.chi_square);
        let worst = fitted.worst_residuals().unwrap();
        let (j, _) = worst.iter().enumerate().max_by(|a, b| a.1 .0.abs().total_cmp(&b.1 .0.abs())).unwrap();
        assert_eq!(j, 7);
        assert!(fit(&observations, 2, 25.0).unwrap().chi_square < 1e-12);
    }
}
