//! The sensor noise found in data: white-noise densities from a still stretch, and the
//! pulse quantization detected in the increments.

use crate::stages::messages::ImuSample;

use crate::recording::{data_error, RecordingError};

/// Order of the differences [`estimate_noise`] takes of the increments.
pub const NOISE_DIFFERENCE_ORDER: usize = 3;
/// `C(2n, n)` for n = [`NOISE_DIFFERENCE_ORDER`]: the variance gain of n-th differences of white noise.
const NOISE_DIFFERENCE_GAIN: f64 = 20.0;
/// Fewest samples [`estimate_noise`] works on.
pub const MIN_NOISE_SAMPLES: usize = 100;

/// White-noise densities estimated from a still stretch of the data.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct NoiseEstimate {
    /// Angle random walk, rad/sqrt(s): the RMS over the three gyros.
    pub arw_rad_per_sqrt_s: f64,
    /// Velocity random walk, (m/s)/sqrt(s): the RMS over the three accelerometers.
    pub vrw_m_per_s_per_sqrt_s: f64,
    /// Per gyro axis, rad/sqrt(s).
    pub arw_axes_rad_per_sqrt_s: [f64; 3],
    /// Per accelerometer axis, (m/s)/sqrt(s).
    pub vrw_axes_m_per_s_per_sqrt_s: [f64; 3],
    /// Samples used.
    pub samples: usize,
    /// How the numbers were obtained.
    pub method: &'static str,
    /// Per gyro axis, the pulse weight (rad) when the increments are whole multiples of
    /// one; its share has been taken out of [`Self::arw_axes_rad_per_sqrt_s`].
    pub gyro_quantum_rad: [Option<f64>; 3],
    /// False when, on some gyro axis, the pulse quantization accounts for more than half of
    /// the differences' variance: the ARW left after taking it out is then too uncertain
    /// to use, and a caller must be told the ARW instead (for example `--arw`).
    pub arw_separable: bool,
}

impl NoiseEstimate {
    /// The estimate raised to floors: a noise-free (simulated) recording gives about 0,
    /// which a filter cannot use as process noise. For example, floor at the config's
    /// [`FILTER_ARW_FLOOR_DEG_PER_SQRT_H`](crate::config::FILTER_ARW_FLOOR_DEG_PER_SQRT_H)
    /// x `DEG_PER_SQRT_H` and
    /// [`FILTER_VRW_FLOOR_UG_PER_SQRT_HZ`](crate::config::FILTER_VRW_FLOOR_UG_PER_SQRT_HZ)
    /// x `MICRO_G_PER_SQRT_HZ`.
    pub fn floored(mut self, arw_floor_rad_per_sqrt_s: f64, vrw_floor_m_per_s_per_sqrt_s: f64) -> Self {
        self.arw_rad_per_sqrt_s = self.arw_rad_per_sqrt_s.max(arw_floor_rad_per_sqrt_s);
        self.vrw_m_per_s_per_sqrt_s = self.vrw_m_per_s_per_sqrt_s.max(vrw_floor_m_per_s_per_sqrt_s);
        self.arw_axes_rad_per_sqrt_s = self.arw_axes_rad_per_sqrt_s.map(|v| v.max(arw_floor_rad_per_sqrt_s));
        self.vrw_axes_m_per_s_per_sqrt_s = self.vrw_axes_m_per_s_per_sqrt_s.map(|v| v.max(vrw_floor_m_per_s_per_sqrt_s));
        self
    }
}

const NOISE_METHOD: &str = "third-order differences of the increments over the still window: increment std = std(d3) / sqrt(20), density = std / sqrt(dt), the share of a detected pulse quantization taken out, RMS over the three axes";

/// Estimate the angle and velocity random walk from the first `window_s` seconds of the
/// data (a still stretch, e.g. from [`detect_alignment_window`]).
///
/// Per axis, with `x_k` the increments, the third differences
/// `d_k = x_{k+3} - 3 x_{k+2} + 3 x_{k+1} - x_k` of white increments of standard deviation
/// `s` have variance `C(6,3) s^2 = 20 s^2`, so `s = std(d) / sqrt(20)`, and the density
/// is `N = s / sqrt(dt)` (white rate noise of density N gives increments of std
/// `N sqrt(dt)`). Third rather than first differences (`std / sqrt(2)`): differences
/// remove a slowly varying signal, but the n-th difference of a smooth signal still
/// leaves about `x^(n) dt^n`; on the swing base at 100 Hz the first difference of the
/// swing's angle increments (about 2e-6 rad) is far above the ARW's (about 3e-8 rad),
/// while the third difference leaves about 1e-10 rad. A constant rate (Earth rate,
/// bias, gravity) vanishes in any difference.
///
/// Quantization shows in the differences too: pulse counting with the remainder carried
/// adds `r_{k-1} - r_k` to each increment (`r` about uniform, variance `q^2/12`), whose
/// third difference has variance `C(8,4) q^2/12 = 70 q^2/12`. The estimate is then
/// about `sqrt(N^2 + 3.5 q^2 / (12 dt))`: for q = 0.466 arcsec at 100 Hz that is about
/// 1.2e-5 rad/sqrt(s) (0.04 deg/sqrt(h)), tens of times a navigation-grade ARW, so on
/// pulse data the raw figure is dominated by the pulse weight. So the pulse weight is
/// detected ([`detect_quantum`]) and its share taken out; when it is more than half of
/// the total the remainder is too uncertain and [`NoiseEstimate::arw_separable`] is false
/// (the ARW itself then needs a long-tau Allan variance on a static base, or the
/// maker's figure).
///
/// On a noise-free recording the result is about 0: rounding on a static base (below
/// 1e-11); on the paper's swing base at 100 Hz what the third differences leave of the
/// swing, about 2e-10 rad/sqrt(s) and 2e-9 m/s/sqrt(s) (below 1e-3 of a
/// navigation-grade IMU's noise). Floor it with [`NoiseEstimate::floored`] before using
/// it as filter process noise.
pub fn estimate_noise(samples: &[ImuSample], window_s: f64) -> Result<NoiseEstimate, RecordingError> {
    if !(window_s.is_finite() && window_s > 0.0) {
        return Err(data_error(format!("noise estimate: window {window_s} s must be a finite number > 0")));
    }
    let first = samples.first().ok_or_else(|| data_error("noise estimate: no samples".into()))?;
    let end_s = first.time_s - first.dt_s + window_s;
    let count = samples.iter().take_while(|s| s.time_s <= end_s + 1e-9 * end_s.abs().max(1.0)).count();
    if count < MIN_NOISE_SAMPLES {
        return Err(data_error(format!("noise estimate: {count} samples in the {window_s} s window; at least {MIN_NOISE_SAMPLES} are needed")));
    }
    let window = &samples[..count];
    let dt = window.iter().map(|s| s.dt_s).sum::<f64>() / count as f64;
    let density = |value: &dyn Fn(&ImuSample) -> f64| {
        let x: Vec<f64> = window.iter().map(value).collect();
        let d: Vec<f64> = x.windows(NOISE_DIFFERENCE_ORDER + 1).map(|w| w[3] - 3.0 * w[2] + 3.0 * w[1] - w[0]).collect();
        let mean = d.iter().sum::<f64>() / d.len() as f64;
        let variance = d.iter().map(|v| (v - mean) * (v - mean)).sum::<f64>() / (d.len() - 1) as f64;
        (variance / NOISE_DIFFERENCE_GAIN / dt).sqrt()
    };
    let gyro_quantum_rad: [Option<f64>; 3] = std::array::from_fn(|axis| detect_quantum(window.iter().map(|s| s.dtheta_rad[axis])));
    let mut arw_separable = true;
    let arw: [f64; 3] = std::array::from_fn(|axis| {
        let total = density(&|s: &ImuSample| s.dtheta_rad[axis]);
        let Some(q) = gyro_quantum_rad[axis] else { return total };
        // The quantization's share of the squared density, 3.5 q^2 / (12 dt) (see above).
        let quantization = QUANTIZATION_DIFFERENCE_SHARE * q * q / (12.0 * dt);
        let remainder = total * total - quantization;
        arw_separable &= remainder > quantization;
        remainder.max(0.0).sqrt()
    });
    let vrw: [f64; 3] = std::array::from_fn(|axis| density(&|s: &ImuSample| s.dvel_m_per_s[axis]));
    let rms = |v: [f64; 3]| ((v[0] * v[0] + v[1] * v[1] + v[2] * v[2]) / 3.0).sqrt();
    Ok(NoiseEstimate {
        arw_rad_per_sqrt_s: rms(arw),
        vrw_m_per_s_per_sqrt_s: rms(vrw),
        arw_axes_rad_per_sqrt_s: arw,
        vrw_axes_m_per_s_per_sqrt_s: vrw,
        samples: count,
        method: NOISE_METHOD,
        gyro_quantum_rad,
        arw_separable,
    })
}

/// Variance of the third difference of carried-remainder quantization noise relative to
/// that of white increments: `C(8,4) / C(6,3) = 70 / 20`.
const QUANTIZATION_DIFFERENCE_SHARE: f64 = 3.5;
/// Quantized data take few distinct values: at most this fraction of the samples.
const MAX_DISTINCT_FRACTION_QUANTIZED: f64 = 0.1;
/// How close to a whole number of pulses every value must be.
const PULSE_COUNT_TOLERANCE: f64 = 1e-6;
/// More pulses than this in one sample means the "quantum" is rounding, not a pulse weight.
const MAX_PULSES_PER_SAMPLE: f64 = 1e6;

/// The pulse weight of quantized increments: the smallest gap between distinct values,
/// if every value is a whole multiple of it and the values are few; `None` otherwise.
pub fn detect_quantum(values: impl Iterator<Item = f64>) -> Option<f64> {
    let mut sorted: Vec<f64> = values.collect();
    let count = sorted.len();
    sorted.sort_by(f64::total_cmp);
    sorted.dedup();
    if count == 0 || sorted.len() as f64 > MAX_DISTINCT_FRACTION_QUANTIZED * count as f64 {
        return None;
    }
    let quantum = sorted.windows(2).map(|w| w[1] - w[0]).fold(f64::INFINITY, f64::min);
    if !(quantum.is_finite() && quantum > 0.0) {
        return None;
    }
    sorted
        .iter()
        .all(|v| {
            let pulses = v / quantum;
            pulses.abs() <= MAX_PULSES_PER_SAMPLE && (pulses - pulses.round()).abs() < PULSE_COUNT_TOLERANCE
        })
        .then_some(quantum)
}
