//! Quantiles of the chi-square distribution, for the consistency tests (the NEES of a Monte
//! Carlo, the adequacy checks of every run), from `statrs`.

use statrs::distribution::{ChiSquared, Continuous, ContinuousCDF};

/// Probability of the one-sided 99.9 % bounds of the adequacy checks.
pub const P_999: f64 = 0.999;
/// Probabilities of a two-sided 95 % band's ends.
pub const BAND_95: [f64; 2] = [0.025, 0.975];

/// The `p` quantile of chi-square with `k` degrees of freedom (`0 < p < 1`); NaN for `k`
/// not positive.
///
/// ```
/// use sinscal::maths::chi_square::{chi_square_quantile, P_999};
/// assert!((chi_square_quantile(24.0, P_999) - 51.179).abs() < 1e-3); // tables: 51.179
/// ```
pub fn chi_square_quantile(k: f64, p: f64) -> f64 {
    ChiSquared::new(k).map(|chi_square| chi_square.inverse_cdf(p)).unwrap_or(f64::NAN)
}

/// The density of chi-square with `k` degrees of freedom at `x`; NaN for `k` not positive.
pub fn chi_square_density(k: f64, x: f64) -> f64 {
    ChiSquared::new(k).map(|chi_square| chi_square.pdf(x)).unwrap_or(f64::NAN)
}
