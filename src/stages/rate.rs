//! The body rate at a sample boundary from the gyro increments around it, for the extended
//! model's regressors: `dw/dt` in the size effect and `w_nb^b` in the off-centre
//! velocity `C_b^n (w_nb^b x l)`.
//!
//! The rate at boundary `t_k` is the derivative there of the least-squares cubic through
//! the angle integral `Theta` at the `2h + 1` boundaries `t_{k-h} .. t_{k+h}` (a centred
//! Savitzky-Golay derivative): with `j` in samples,
//!
//! ```text
//! w(t_k) = sum_{j=1..h} a_j (Theta_{k+j} - Theta_{k-j}) / dt,
//! a_j = (S6 j - S4 j^3) / (S2 S6 - S4^2),   S_p = sum_{j=-h..h} j^p
//! ```
//!
//! exact for a cubic rate. At `h = 2` it is the five-point stencil
//! `(8 (Theta_{k+1} - Theta_{k-1}) - (Theta_{k+2} - Theta_{k-2})) / (12 dt)`, whose error at
//! the raised-cosine ramps of the paper's scheme is far below the causal extrapolation's.
//!
//! Gyro pulse quantization (a quantum `q`, the sub-pulse remainder carried) leaves `Theta`
//! at each boundary off by a bounded error, uniform in `+-q/2` (variance `q^2 / 12`), so
//! the rate's error is
//!
//! ```text
//! sigma_w = q / (sqrt(12) dt) sqrt(2 sum_j a_j^2)
//! ```
//!
//! Per-sample differencing has `sigma_w = q sqrt(2 / 12) / dt` (9e-5 rad/s for 0.466 arcsec
//! at 100 Hz; its difference, `dw/dt`, 0.016 rad/s^2): times centimetre lever arms that is
//! the size of the 1e-5 m/s velocity noise the filter assumes, and, the pulses' pattern being
//! set by the motion, the same in every noise seed: a bias. [`half_window_for_quantum`] takes
//! the shortest window whose `sigma_w` times [`REFERENCE_LEVER_M`] stays below a tenth of the
//! measurement sigma.

use nalgebra::Vector3;

/// The shortest half window, samples: the five-point stencil.
pub const MIN_HALF_WINDOW: usize = 2;
/// The longest half window searched, samples (0.5 s at 100 Hz).
pub const MAX_HALF_WINDOW: usize = 50;
/// The lever arm the rate error is judged against, m: the inner lever arms plus the
/// rotation-centre offset of a turntable IMU are of this order (the shipped configs: 3-5 cm).
pub const REFERENCE_LEVER_M: f64 = 0.1;
/// The share of the measurement sigma the quantized rate's velocity error may take.
pub const QUANTIZATION_SHARE_OF_MEASUREMENT_SIGMA: f64 = 0.1;

/// The weights `a_j`, `j = 1..h`, of the module doc's formula.
fn derivative_weights(half: usize) -> Vec<f64> {
    let power_sum = |p: i32| 2.0 * (1..=half).map(|j| (j as f64).powi(p)).sum::<f64>();
    let (s2, s4, s6) = (power_sum(2), power_sum(4), power_sum(6));
    let det = s2 * s6 - s4 * s4;
    (1..=half).map(|j| (s6 * j as f64 - s4 * (j as f64).powi(3)) / det).collect()
}

/// `sigma_w` of the module doc for half window `half`, quantum `quantum_rad` and sample
/// interval `dt_s`, rad/s.
pub fn quantized_rate_sigma(half: usize, quantum_rad: f64, dt_s: f64) -> f64 {
    let sum_sq: f64 = derivative_weights(half).iter().map(|a| a * a).sum();
    quantum_rad / (12f64.sqrt() * dt_s) * (2.0 * sum_sq).sqrt()
}

/// The shortest half window (at least [`MIN_HALF_WINDOW`], at most [`MAX_HALF_WINDOW`])
/// with `sigma_w * REFERENCE_LEVER_M <= QUANTIZATION_SHARE_OF_MEASUREMENT_SIGMA * sigma_v`.
/// No quantum: [`MIN_HALF_WINDOW`].
pub fn half_window_for_quantum(quantum_rad: f64, dt_s: f64, measurement_sigma_m_per_s: f64) -> usize {
    let limit = QUANTIZATION_SHARE_OF_MEASUREMENT_SIGMA * measurement_sigma_m_per_s / REFERENCE_LEVER_M;
    (MIN_HALF_WINDOW..=MAX_HALF_WINDOW).find(|h| quantized_rate_sigma(*h, quantum_rad, dt_s) <= limit).unwrap_or(MAX_HALF_WINDOW)
}

/// The centred rate as a filter on the `2h` interval means around the boundary:
/// `w(t_k) = sum_i c_i m_{k+i}`, `i = -h+1 .. h`, `c_i = sum_{j >= max(1 - i, i)} a_j`.
#[derive(Clone, Debug, PartialEq)]
pub struct CentredRate {
    /// `c_i` for the means oldest first (`i = -h+1 .. h`).
    coefficients: Vec<f64>,
}

impl CentredRate {
    /// The estimator for half window `half` (>= 1).
    pub fn new(half: usize) -> Self {
        let a = derivative_weights(half);
        let h = half as i64;
        let coefficients = (-h + 1..=h).map(|i| a.iter().enumerate().filter(|(j, _)| (*j as i64 + 1) >= (1 - i).max(i)).map(|(_, a)| a).sum()).collect();
        CentredRate { coefficients }
    }

    /// Interval means it needs: `h` before the boundary (the sample ending there included) and `h` after.
    pub fn len(&self) -> usize {
        self.coefficients.len()
    }

    /// Never empty (kept for the `len` convention).
    pub fn is_empty(&self) -> bool {
        self.coefficients.is_empty()
    }

    /// The rate at the boundary in the middle of `means` (oldest first, [`Self::len`] of them).
    pub fn at_middle<'a>(&self, means: impl Iterator<Item = &'a Vector3<f64>>) -> Vector3<f64> {
        means.zip(&self.coefficients).map(|(m, c)| m * *c).sum()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Exact for a cubic rate at any window; h = 2 is the five-point stencil.
    #[test]
    fn the_centred_rate_is_exact_for_a_cubic_rate() {
        let integral = |t: f64| Vector3::new(0.1 * t + 0.15 * t * t - 0.7 / 3.0 * t.powi(3) + 0.2 * t.powi(4), -0.2 / 3.0 * t.powi(3), 0.05 * t);
        let rate = |t: f64| Vector3::new(0.1 + 0.3 * t - 0.7 * t * t + 0.8 * t.powi(3), -0.2 * t * t, 0.05);
        let (dt, t_k) = (0.01, 0.37);
        for half in [2, 5, 12] {
            let estimator = CentredRate::new(half);
            let means: Vec<Vector3<f64>> =
                (-(half as i64) + 1..=half as i64).map(|i| (integral(t_k + i as f64 * dt) - integral(t_k + (i - 1) as f64 * dt)) / dt).collect();
            let error = (estimator.at_middle(means.iter()) - rate(t_k)).amax();
            assert!(error < 1e-11, "half {half}: {error:e}");
        }
        let five = CentredRate::new(2).coefficients;
        let expected = [-1.0 / 12.0, 7.0 / 12.0, 7.0 / 12.0, -1.0 / 12.0];
        assert!(five.iter().zip(expected).all(|(c, e)| (c - e).abs() < 1e-15), "{five:?}");
    }

    /// The realistic case's pulses (0.466 arcsec, 100 Hz, 1e-5 m/s): per-sample
    /// differencing is far beyond the limit, the chosen window within it.
    #[test]
    fn the_window_grows_with_the_quantum() {
        let quantum = 0.466 / 206_264.806;
        assert_eq!(half_window_for_quantum(0.0, 0.01, 1e-5), MIN_HALF_WINDOW);
        let half = half_window_for_quantum(quantum, 0.01, 1e-5);
        assert!(half > MIN_HALF_WINDOW && half < MAX_HALF_WINDOW, "{half}");
        assert!(quantized_rate_sigma(half, quantum, 0.01) * REFERENCE_LEVER_M <= 1e-6);
        assert!(quantized_rate_sigma(half - 1, quantum, 0.01) * REFERENCE_LEVER_M > 1e-6);
    }
}
