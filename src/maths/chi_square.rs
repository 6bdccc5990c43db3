//! Quantiles of the chi-square distribution, for the consistency tests (the NEES of a Monte
//! Carlo, the adequacy checks of every run).

/// Standard normal quantile of 0.975 (two-sided 95 %).
pub const Z_975: f64 = 1.959_963_984_540_054;
/// Standard normal quantile of 0.999 (one-sided 99.9 %).
pub const Z_999: f64 = 3.090_232_306_167_813;

/// The `p` quantile of chi-square with `k` degrees of freedom, given the standard normal
/// quantile `z` of `p` (Wilson-Hilferty, `k (1 - 2/(9k) + z sqrt(2/(9k)))^3`: within 0.1 %
/// for `k >= 24`, within 1 % for `k >= 3` at the 99.9 % point).
///
/// ```
/// use sinscal::maths::chi_square::{chi_square_quantile, Z_999};
/// assert!((chi_square_quantile(24.0, Z_999) - 51.18).abs() < 0.2); // tables: 51.179
/// ```
pub fn chi_square_quantile(k: f64, z: f64) -> f64 {
    let c = 2.0 / (9.0 * k);
    k * (1.0 - c + z * c.sqrt()).powi(3)
}

/// The standard normal quantile `z` with upper tail probability `tail` (`P(Z > z) = tail`),
/// `0 < tail <= 0.5`, by the rational approximation of Abramowitz and Stegun 26.2.23
/// (absolute error below 4.5e-4): for a bound at a Bonferroni-corrected level.
///
/// ```
/// use sinscal::maths::chi_square::{normal_upper_quantile, Z_999};
/// assert!((normal_upper_quantile(0.001) - Z_999).abs() < 5e-4);
/// ```
pub fn normal_upper_quantile(tail: f64) -> f64 {
    let t = (-2.0 * tail.clamp(f64::MIN_POSITIVE, 0.5).ln()).sqrt();
    t - (2.515_517 + 0.802_853 * t + 0.010_328 * t * t) / (1.0 + 1.432_788 * t + 0.189_269 * t * t + 0.001_308 * t * t * t)
}
