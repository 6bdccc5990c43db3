//! Sensor noise from a long still recording: the overlapping Allan deviation of each of the
//! six sensors, and the noise terms read from it (IEEE Std 952 / 1554 conventions).
//!
//! All in SI here: a gyro's rate in rad/s, an accelerometer's specific force in m/s^2. With
//! `theta_k` the cumulative sum of the increments (`theta_0 = 0`, `n` samples of step `dt`),
//! the overlapping Allan variance at `tau = m dt` is
//!
//! ```text
//! AVAR(tau) = sum_{k=0}^{n-2m} (theta_{k+2m} - 2 theta_{k+m} + theta_k)^2 / (2 tau^2 (n - 2m + 1))
//! ```
//!
//! A constant rate (Earth rate, a bias, gravity) cancels in the second difference, so the
//! curve shows the noise alone. Its terms, each with its own slope on log-log axes:
//!
//! | term | AVAR | ADEV slope |
//! |---|---|---|
//! | quantization Q | `3 Q^2 / tau^2` | -1 |
//! | white rate noise N (ARW / VRW) | `N^2 / tau` | -1/2 |
//! | first-order Gauss-Markov bias, sigma, correlation time T | `sigma^2 T^2/tau^2 (2 tau/T - 3 + 4 e^{-tau/T} - e^{-2 tau/T})` | +1/2 to a hump (0.618 sigma at 1.89 T), then -1/2 |
//! | rate random walk K | `K^2 tau / 3` | +1/2 |
//!
//! The four are fitted to the curve (least squares in relative error, coefficients kept
//! non-negative, the correlation time searched on a grid); the bias instability is read off
//! the curve itself, as IEEE 952 does: the flicker floor `B = min ADEV / sqrt(2 ln 2 / pi)`
//! (`= min / 0.664`) at the curve's lowest point, with the averaging time there; when that
//! point is the last one the curve still falls and B is only an upper bound ("not reached").
//!
//! A record is *disturbed* when some of its 1 s mean rates stand far out of the rest (a
//! vehicle parked with people moving, a bench knocked): [`disturbance`] says which and how
//! much, since such bursts lift the curve where they last and are no sensor noise.

use nalgebra::{DMatrix, DVector};
use thiserror::Error;

use crate::stages::messages::ImuSample;

/// `sqrt(2 ln 2 / pi)`: the Allan deviation of flicker noise of bias instability B is 0.664 B.
pub const FLICKER_FLOOR_FACTOR: f64 = 0.664_282_518_1;
/// Fewest samples the analysis accepts: 1,000 (10 s at 100 Hz) give a curve of two decades.
pub const MIN_NOISE_SAMPLES: usize = 1_000;
/// Averaging times per decade of the curve.
pub const POINTS_PER_DECADE: usize = 10;
/// Independent clusters (`n / m`) at the longest averaging time: fewer leave its deviation
/// more than ~25 % uncertain.
pub const MIN_CLUSTERS: usize = 9;
/// Largest departure of a sample's interval from the first one's, relative.
pub const MAX_STEP_DEVIATION: f64 = 1e-3;
/// A still recording's mean rotation rate over [`STILL_CHECK_S`] stays below this, rad/s
/// (2 deg/s: far above the Earth rate and any usable gyro bias, below a turntable's motion).
pub const MAX_STILL_RATE_RAD_S: f64 = 2.0 * std::f64::consts::PI / 180.0;
/// A still recording's mean specific force over [`STILL_CHECK_S`] stays within this of its
/// overall mean, m/s^2 (0.05 g).
pub const MAX_STILL_FORCE_CHANGE_M_S2: f64 = 0.05 * 9.80665;
/// The averaging length of the stillness check, s.
pub const STILL_CHECK_S: f64 = 1.0;
/// A fitted term is reported only where it carries at least this share of the fitted
/// Allan variance at some averaging time of the curve (else it is not seen in the data).
const SIGNIFICANT_SHARE: f64 = 0.25;
/// Slopes within this of -1/2 count as white noise.
const WHITE_SLOPE_TOLERANCE: f64 = 0.1;
/// A Gauss-Markov hump (1.89 T) must lie at least this many times the shortest averaging
/// time into the curve to be told from white noise.
const MIN_HUMP_FACTOR: f64 = 30.0;
/// The Allan deviation of a Gauss-Markov bias peaks at this many correlation times...
pub const GAUSS_MARKOV_PEAK_TAU: f64 = 1.89;
/// ... at this fraction of its sigma.
pub const GAUSS_MARKOV_PEAK_ADEV: f64 = 0.6179;

/// Why a recording gives no noise figures.
#[derive(Debug, Error, PartialEq)]
pub enum AllanError {
    #[error("{samples} samples: too short for an Allan deviation (at least {min}; an hour or more of still data for the bias instability)")]
    TooShort { samples: usize, min: usize },
    #[error("sample {index} (t = {time_s} s): interval {dt_s} s, not the recording's {nominal_s} s (the Allan deviation needs evenly spaced samples)")]
    IrregularStep { index: usize, time_s: f64, dt_s: f64, nominal_s: f64 },
    #[error("sample {index} (t = {time_s} s): not a finite number")]
    NotFinite { index: usize, time_s: f64 },
    #[error("not a still recording: over the {STILL_CHECK_S} s to t = {time_s:.1} s {what} (the noise needs the IMU still; cut the still stretch out first)")]
    NotStill { time_s: f64, what: String },
}

/// One point of an Allan deviation curve.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize)]
pub struct AllanPoint {
    /// Averaging time, s.
    pub tau_s: f64,
    /// Overlapping Allan deviation, the sensor's SI unit (rad/s or m/s^2).
    pub adev: f64,
    /// Independent clusters `n / m` behind it.
    pub clusters: usize,
}

/// The noise terms of one sensor, SI.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize)]
pub struct NoiseTerms {
    /// White rate noise density N (rad/sqrt(s) for a gyro: ARW; (m/s)/sqrt(s) for an
    /// accelerometer: VRW).
    pub white: f64,
    /// Bias instability B = floor / [`FLICKER_FLOOR_FACTOR`], rad/s or m/s^2.
    pub bias_instability: f64,
    /// Averaging time of the floor, s.
    pub floor_tau_s: f64,
    /// False when the curve still falls at its last point: the floor lies beyond the record,
    /// and `bias_instability` is an upper bound.
    pub floor_reached: bool,
    /// A Gauss-Markov bias seen in the curve: its correlation time, s ...
    pub correlation_time_s: Option<f64>,
    /// ... and its sigma, rad/s or m/s^2.
    pub gauss_markov_sigma: Option<f64>,
    /// Rate random walk K, rad/s/sqrt(s) or (m/s^2)/sqrt(s), when seen.
    pub rate_random_walk: Option<f64>,
    /// Quantization Q (rad or m/s), when seen.
    pub quantization: Option<f64>,
}

/// One sensor's curve and terms.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct SensorNoise {
    /// `gyro_x` ... `accel_z`.
    pub sensor: &'static str,
    pub curve: Vec<AllanPoint>,
    pub terms: NoiseTerms,
}

/// The six sensors, gyros x y z then accelerometers x y z.
pub const SENSORS: [&str; 6] = ["gyro_x", "gyro_y", "gyro_z", "accel_x", "accel_y", "accel_z"];

/// The averaging factors `m` of the curve: about [`POINTS_PER_DECADE`] a decade from 1 to
/// `n / MIN_CLUSTERS`.
pub fn averaging_factors(samples: usize) -> Vec<usize> {
    let max = samples / MIN_CLUSTERS;
    let mut factors: Vec<usize> = Vec::new();
    let mut k = 0;
    loop {
        let m = 10f64.powf(k as f64 / POINTS_PER_DECADE as f64).round() as usize;
        if m > max {
            break;
        }
        if factors.last() != Some(&m) {
            factors.push(m);
        }
        k += 1;
    }
    factors
}

/// The overlapping Allan deviation of the increments `increments` (one sensor axis) of
/// step `dt_s` (see the module docs); the constant part cancels, so increments may carry
/// the Earth rate or gravity.
pub fn overlapping_adev(increments: &[f64], dt_s: f64) -> Vec<AllanPoint> {
    let n = increments.len();
    // The cumulative sum less its straight line (the mean rate): the second differences are
    // unchanged, and the sums stay small so no precision is lost to a large constant.
    let mean = increments.iter().sum::<f64>() / n.max(1) as f64;
    let mut theta = Vec::with_capacity(n + 1);
    theta.push(0.0);
    let mut sum = 0.0;
    for x in increments {
        sum += x - mean;
        theta.push(sum);
    }
    averaging_factors(n)
        .into_iter()
        .map(|m| {
            let tau_s = m as f64 * dt_s;
            let terms = n + 1 - 2 * m;
            let total: f64 = (0..terms).map(|k| (theta[k + 2 * m] - 2.0 * theta[k + m] + theta[k]).powi(2)).sum();
            let avar = total / (2.0 * tau_s * tau_s * terms as f64);
            AllanPoint { tau_s, adev: avar.sqrt(), clusters: n / m }
        })
        .collect()
}

/// Allan variance of a first-order Gauss-Markov rate of unit variance and correlation time
/// `t` at averaging time `tau`: `T^2/tau^2 (2 tau/T - 3 + 4 e^{-tau/T} - e^{-2 tau/T})`.
pub fn gauss_markov_avar(tau: f64, t: f64) -> f64 {
    let x = tau / t;
    if x < 1e-3 {
        // The bracket cancels to (2/3) x^3 - (1/2) x^4: keep the leading terms.
        return (2.0 / 3.0) * x - 0.5 * x * x;
    }
    (2.0 * x - 3.0 + 4.0 * (-x).exp() - (-2.0 * x).exp()) / (x * x)
}

/// The basis functions of the fit at `tau` (quantization, white, Gauss-Markov of
/// correlation time `t`, rate random walk), each times its coefficient `Q^2, N^2, sigma^2, K^2`.
fn basis(tau: f64, t: f64) -> [f64; 4] {
    [3.0 / (tau * tau), 1.0 / tau, gauss_markov_avar(tau, t), tau / 3.0]
}

/// Least squares in relative error of `curve`'s Allan variance on the basis terms in
/// `active` (a bit mask), correlation time `t`: the coefficients and the cost, `None` when
/// a coefficient comes out negative or the system is singular.
fn fit_subset(curve: &[AllanPoint], t: f64, active: u32) -> Option<([f64; 4], f64)> {
    let index: Vec<usize> = (0..4).filter(|i| active & (1 << i) != 0).collect();
    let k = index.len();
    let mut a = DMatrix::<f64>::zeros(k, k);
    let mut b = DVector::<f64>::zeros(k);
    for point in curve {
        let avar = point.adev * point.adev;
        if avar <= 0.0 {
            continue;
        }
        let row = basis(point.tau_s, t);
        // Relative error: each row divided by the measured variance.
        let r = DVector::from_iterator(k, index.iter().map(|&i| row[i] / avar));
        a += &r * r.transpose();
        b += r;
    }
    let x = a.lu().solve(&b)?;
    if x.iter().any(|v| *v < 0.0 || !v.is_finite()) {
        return None;
    }
    let mut coefficients = [0.0; 4];
    for (slot, value) in index.iter().zip(&x) {
        coefficients[*slot] = *value;
    }
    let cost = curve
        .iter()
        .filter(|p| p.adev > 0.0)
        .map(|p| {
            let model: f64 = basis(p.tau_s, t).iter().zip(&coefficients).map(|(f, c)| f * c).sum();
            (model / (p.adev * p.adev) - 1.0).powi(2)
        })
        .sum();
    Some((coefficients, cost))
}

/// The fitted coefficients `Q^2, N^2, sigma^2, K^2` and the correlation time: the best
/// non-negative fit over every subset of terms and a grid of correlation times.
fn fit(curve: &[AllanPoint]) -> ([f64; 4], f64) {
    let (first, last) = (curve[0].tau_s, curve[curve.len() - 1].tau_s);
    // Correlation times whose hump (1.89 T) lies within the curve.
    let grid: Vec<f64> = (0..=60).map(|i| first * 2.0 * (last / (first * 2.0)).powf(i as f64 / 60.0) / GAUSS_MARKOV_PEAK_TAU).collect();
    let mut best: Option<([f64; 4], f64, f64)> = None;
    for &t in &grid {
        for active in 1..16u32 {
            if let Some((coefficients, cost)) = fit_subset(curve, t, active) {
                if best.as_ref().is_none_or(|(_, _, c)| cost < *c) {
                    best = Some((coefficients, t, cost));
                }
            }
        }
    }
    best.map_or(([0.0; 4], grid[0]), |(c, t, _)| (c, t))
}

/// Slope of `curve` on log-log axes around point `i` (central where it can be).
fn slope(curve: &[AllanPoint], i: usize) -> f64 {
    let (a, b) = (curve[i.saturating_sub(1)], curve[(i + 1).min(curve.len() - 1)]);
    (b.adev / a.adev).ln() / (b.tau_s / a.tau_s).ln()
}

/// White rate noise density read off the curve: the median of `ADEV sqrt(tau)` over the
/// first decade of points whose slope is -1/2 (within [`WHITE_SLOPE_TOLERANCE`]), where
/// the clusters are many; the fit's value when no point has that slope.
fn white_from_curve(curve: &[AllanPoint]) -> Option<f64> {
    let first = (0..curve.len()).find(|&i| (slope(curve, i) + 0.5).abs() <= WHITE_SLOPE_TOLERANCE)?;
    let mut values: Vec<f64> = (first..curve.len())
        .take_while(|&i| curve[i].tau_s <= 10.0 * curve[first].tau_s)
        .filter(|&i| (slope(curve, i) + 0.5).abs() <= WHITE_SLOPE_TOLERANCE)
        .map(|i| curve[i].adev * curve[i].tau_s.sqrt())
        .collect();
    values.sort_by(f64::total_cmp);
    Some(values[values.len() / 2])
}

/// The noise terms of `curve` (at least three points; see the module docs).
pub fn noise_terms(curve: &[AllanPoint]) -> NoiseTerms {
    let (coefficients, t) = fit(curve);
    let model = |tau: f64| basis(tau, t).iter().zip(&coefficients).map(|(f, c)| f * c).sum::<f64>();
    let seen = |term: usize| curve.iter().any(|p| basis(p.tau_s, t)[term] * coefficients[term] >= SIGNIFICANT_SHARE * model(p.tau_s));
    // The floor: the curve's lowest point. A first local minimum can be a bump of a
    // disturbance or a correlated bias with the curve falling below it later; the lowest
    // point at the end means the curve still falls there (the floor lies beyond the record).
    let lowest = (0..curve.len()).min_by(|&a, &b| curve[a].adev.total_cmp(&curve[b].adev)).unwrap_or(0);
    let floor_point = curve[lowest];
    let floor_reached = lowest + 1 < curve.len();
    // A Gauss-Markov term of short correlation time is white noise on most of the curve
    // (the two trade off in the fit): only a hump well inside the curve counts.
    let gauss_markov = (seen(2) && t * GAUSS_MARKOV_PEAK_TAU >= MIN_HUMP_FACTOR * curve[0].tau_s).then_some((t, coefficients[2].sqrt()));
    NoiseTerms {
        white: white_from_curve(curve).unwrap_or(coefficients[1].sqrt()),
        bias_instability: floor_point.adev / FLICKER_FLOOR_FACTOR,
        floor_tau_s: floor_point.tau_s,
        floor_reached,
        correlation_time_s: gauss_markov.map(|g| g.0),
        gauss_markov_sigma: gauss_markov.map(|g| g.1),
        rate_random_walk: seen(3).then(|| coefficients[3].sqrt()),
        quantization: seen(0).then(|| coefficients[0].sqrt()),
    }
}

/// A 1 s mean rate further than this many robust sigmas (1.4826 x the median absolute
/// deviation over the record's 1 s windows) from the record's median marks the record as
/// disturbed: Gaussian noise over a day of windows reaches about 5.
pub const DISTURBANCE_SIGMAS: f64 = 10.0;

/// Bursts of rotation in a still record (see [`disturbance`]).
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize)]
pub struct Disturbance {
    /// 1 s windows with a gyro's mean rate beyond [`DISTURBANCE_SIGMAS`].
    pub windows: usize,
    /// All 1 s windows of the record.
    pub of_windows: usize,
    /// The largest departure of a 1 s mean rate from the median, rad/s ...
    pub largest_rad_per_s: f64,
    /// ... on this gyro (`gyro_x` ...) ...
    pub sensor: &'static str,
    /// ... in the window ending at this time, s.
    pub time_s: f64,
}

/// Whether a still record is disturbed: its gyros' 1 s mean rates against their median, in
/// robust sigmas. `None` when no window stands out (or a gyro's rates are too coarse to
/// judge: every window the same count). The samples are those [`analyse`] accepted.
pub fn disturbance(samples: &[ImuSample]) -> Option<Disturbance> {
    let dt_s = samples.first()?.dt_s;
    let means: Vec<([f64; 3], f64)> = window_means(samples, dt_s).map(|(rate, _, time_s)| (rate, time_s)).collect();
    let median = |mut values: Vec<f64>| {
        values.sort_by(f64::total_cmp);
        values[values.len() / 2]
    };
    let mut outliers = vec![false; means.len()];
    let mut largest: Option<(f64, usize, f64)> = None;
    for axis in 0..3 {
        let centre = median(means.iter().map(|m| m.0[axis]).collect());
        let sigma = 1.4826 * median(means.iter().map(|m| (m.0[axis] - centre).abs()).collect());
        if sigma <= 0.0 {
            continue;
        }
        for (flag, (rate, time_s)) in outliers.iter_mut().zip(&means) {
            let departure = (rate[axis] - centre).abs();
            if departure > DISTURBANCE_SIGMAS * sigma {
                *flag = true;
                if largest.is_none_or(|l| departure > l.0) {
                    largest = Some((departure, axis, *time_s));
                }
            }
        }
    }
    let (largest_rad_per_s, axis, time_s) = largest?;
    Some(Disturbance { windows: outliers.iter().filter(|&&o| o).count(), of_windows: means.len(), largest_rad_per_s, sensor: SENSORS[axis], time_s })
}

/// The mean rate and mean specific force over each whole [`STILL_CHECK_S`] window of
/// samples of step `dt_s`, with the time the window ends (a partial last window is left out).
fn window_means(samples: &[ImuSample], dt_s: f64) -> impl Iterator<Item = ([f64; 3], [f64; 3], f64)> + '_ {
    let window = ((STILL_CHECK_S / dt_s).round() as usize).max(1);
    samples.chunks_exact(window).map(|chunk| {
        let span: f64 = chunk.iter().map(|s| s.dt_s).sum();
        let sum = |f: &dyn Fn(&ImuSample) -> [f64; 3]| chunk.iter().fold([0.0; 3], |acc, s| std::array::from_fn(|i| acc[i] + f(s)[i]));
        (sum(&|s| s.dtheta_rad).map(|v| v / span), sum(&|s| s.dvel_m_per_s).map(|v| v / span), chunk[chunk.len() - 1].time_s)
    })
}

/// Checks that `samples` are evenly spaced, finite and still (see the constants).
fn check(samples: &[ImuSample]) -> Result<f64, AllanError> {
    if samples.len() < MIN_NOISE_SAMPLES {
        return Err(AllanError::TooShort { samples: samples.len(), min: MIN_NOISE_SAMPLES });
    }
    let nominal_s = samples[0].dt_s;
    let mut force_sum = [0.0; 3];
    for (index, s) in samples.iter().enumerate() {
        if !(s.dt_s.is_finite() && s.time_s.is_finite() && s.dtheta_rad.iter().chain(&s.dvel_m_per_s).all(|v| v.is_finite())) {
            return Err(AllanError::NotFinite { index, time_s: s.time_s });
        }
        if !(nominal_s > 0.0 && ((s.dt_s - nominal_s) / nominal_s).abs() <= MAX_STEP_DEVIATION) {
            return Err(AllanError::IrregularStep { index, time_s: s.time_s, dt_s: s.dt_s, nominal_s });
        }
        for (sum, v) in force_sum.iter_mut().zip(s.dvel_m_per_s) {
            *sum += v;
        }
    }
    let duration: f64 = samples.iter().map(|s| s.dt_s).sum();
    let mean_force = force_sum.map(|v| v / duration);
    for (rate, force, time_s) in window_means(samples, nominal_s) {
        let rate_norm = rate.iter().map(|v| v * v).sum::<f64>().sqrt();
        if rate_norm > MAX_STILL_RATE_RAD_S {
            return Err(AllanError::NotStill {
                time_s,
                what: format!("the mean rotation rate is {:.2} deg/s (at most {:.1} when still)", rate_norm.to_degrees(), MAX_STILL_RATE_RAD_S.to_degrees()),
            });
        }
        let change = force.iter().zip(&mean_force).map(|(a, b)| (a - b).powi(2)).sum::<f64>().sqrt();
        if change > MAX_STILL_FORCE_CHANGE_M_S2 {
            return Err(AllanError::NotStill {
                time_s,
                what: format!("the mean specific force is {change:.3} m/s^2 from the recording's mean (at most {MAX_STILL_FORCE_CHANGE_M_S2:.3} when still)"),
            });
        }
    }
    Ok(nominal_s)
}

/// The Allan deviation and noise terms of each of the six sensors of a still recording.
pub fn analyse(samples: &[ImuSample]) -> Result<Vec<SensorNoise>, AllanError> {
    let dt_s = check(samples)?;
    let mut out = Vec::with_capacity(SENSORS.len());
    for (axis, sensor) in SENSORS.iter().enumerate() {
        let increments: Vec<f64> = samples.iter().map(|s| if axis < 3 { s.dtheta_rad[axis] } else { s.dvel_m_per_s[axis - 3] }).collect();
        let curve = overlapping_adev(&increments, dt_s);
        let terms = noise_terms(&curve);
        out.push(SensorNoise { sensor, curve, terms });
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_gauss_markov_allan_deviation_peaks_where_the_constants_say() {
        let (peak_tau, peak) = (1..4000).map(|i| i as f64 * 0.001).map(|x| (x, gauss_markov_avar(x, 1.0).sqrt())).fold((0.0, 0.0), |a, b| if b.1 > a.1 { b } else { a });
        assert!((peak_tau - GAUSS_MARKOV_PEAK_TAU).abs() < 0.02, "{peak_tau}");
        assert!((peak - GAUSS_MARKOV_PEAK_ADEV).abs() < 1e-3, "{peak}");
        // Continuity of the short-tau series with the closed form.
        assert!((gauss_markov_avar(0.999e-3, 1.0) / gauss_markov_avar(1.001e-3, 1.0) - 1.0).abs() < 1e-2);
    }

    #[test]
    fn averaging_factors_span_the_record() {
        let m = averaging_factors(90_000);
        assert_eq!(m[0], 1);
        assert!(*m.last().unwrap() <= 10_000 && *m.last().unwrap() >= 7_000, "{m:?}");
        assert!(m.windows(2).all(|w| w[1] > w[0]));
    }
}
