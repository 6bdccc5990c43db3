//! The IMU source stage for simulated runs: exact increments of the true motion,
//! corrupted by the sensor error model and noise (SPEC section 2).
//!
//! Per sample `k` over `(t_{k-1}, t_k]`:
//! 1. true increments `dtheta = int w_ib^b dt`, `dvel = int f^b dt`, by 4-node
//!    Gauss-Legendre quadrature on each smooth piece of the timeline the interval
//!    overlaps (the truncation error is far below f64 resolution at 100 Hz);
//! 2. the error model applied to the mean rate and mean specific force;
//! 3. white noise (ARW, VRW) and optional Gauss-Markov bias instability on the means;
//! 4. back to increments, then optional quantization with the remainder carried,
//!    as a pulse-counting RLG does.
//!
//! The random stream is ChaCha8 from a seed, so a run is reproducible bit for bit.

use nalgebra::Vector3;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};

use crate::errors::SensorErrors;
use crate::messages::ImuSample;
use crate::trajectory::Trajectory;

/// Gauss-Legendre nodes on [-1, 1] and weights, 4 points (exact for degree 7).
const GAUSS_NODES: [f64; 4] = [-0.861_136_311_594_052_6, -0.339_981_043_584_856_3, 0.339_981_043_584_856_3, 0.861_136_311_594_052_6];
const GAUSS_WEIGHTS: [f64; 4] = [0.347_854_845_137_453_9, 0.652_145_154_862_546_1, 0.652_145_154_862_546_1, 0.347_854_845_137_453_9];
/// Pieces shorter than this inside one sample interval are rounding residue of their bounds.
const NEGLIGIBLE_SPAN_S: f64 = 1e-12;

/// Sensor noise, SI units. All zero: a noise-free IMU.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct NoiseModel {
    /// Angle random walk, rad/sqrt(s).
    pub arw_rad_per_sqrt_s: f64,
    /// Velocity random walk, (m/s)/sqrt(s).
    pub vrw_m_per_s_per_sqrt_s: f64,
    /// Gyro pulse weight (angle quantum), rad; 0 for none.
    pub gyro_quantum_rad: f64,
    /// Accelerometer pulse weight (velocity quantum), m/s; 0 for none.
    pub accel_quantum_m_per_s: f64,
    /// Gyro bias instability (Gauss-Markov 1-sigma), rad/s; 0 for none.
    pub gyro_bias_instability_rad_per_s: f64,
    /// Accelerometer bias instability (Gauss-Markov 1-sigma), m/s^2; 0 for none.
    pub accel_bias_instability_m_per_s2: f64,
    /// Correlation time of the bias instability, s.
    pub bias_correlation_time_s: f64,
}

/// Carries the sub-quantum remainder from sample to sample.
#[derive(Clone, Copy, Debug, Default)]
struct Quantizer {
    remainder: Vector3<f64>,
}

impl Quantizer {
    fn quantize(&mut self, increment: Vector3<f64>, quantum: f64) -> Vector3<f64> {
        if quantum <= 0.0 {
            return increment;
        }
        self.remainder += increment;
        let pulses = (self.remainder / quantum).map(f64::round);
        let output = pulses * quantum;
        self.remainder -= output;
        output
    }
}

/// The simulated IMU: yields the raw samples of a whole scheme.
///
/// ```
/// use sinscal::config::Config;
/// use sinscal::simulator::ImuSimulator;
/// let config = Config::from_file(std::path::Path::new(concat!(env!("CARGO_MANIFEST_DIR"), "/config/static.toml"))).unwrap();
/// let mut imu = config.simulator().unwrap();
/// let first = imu.next_sample().unwrap();
/// assert_eq!(first.seq, 0);
/// assert!((first.dvel_m_per_s[2] - 0.098).abs() < 1e-3); // about g dt, level and still
/// ```
#[derive(Clone, Debug)]
pub struct ImuSimulator {
    trajectory: Trajectory,
    errors: SensorErrors,
    noise: NoiseModel,
    dt_s: f64,
    sample_count: u64,
    next_index: u64,
    piece_cursor: usize,
    rng: ChaCha8Rng,
    gyro_quantizer: Quantizer,
    accel_quantizer: Quantizer,
    gyro_drift_rad_per_s: Vector3<f64>,
    accel_drift_m_per_s2: Vector3<f64>,
}

impl ImuSimulator {
    /// A simulator of `trajectory` sampled at `sample_rate_hz`, with `errors` and `noise`.
    pub fn new(trajectory: Trajectory, errors: SensorErrors, noise: NoiseModel, sample_rate_hz: f64, seed: u64) -> Self {
        let dt_s = 1.0 / sample_rate_hz;
        // Whole samples only; the tolerance absorbs rounding of the scheme's length.
        let sample_count = (trajectory.timeline.duration_s() * sample_rate_hz + 1e-6).floor() as u64;
        ImuSimulator {
            trajectory,
            errors,
            noise,
            dt_s,
            sample_count,
            next_index: 0,
            piece_cursor: 0,
            rng: ChaCha8Rng::seed_from_u64(seed),
            gyro_quantizer: Quantizer::default(),
            accel_quantizer: Quantizer::default(),
            gyro_drift_rad_per_s: Vector3::zeros(),
            accel_drift_m_per_s2: Vector3::zeros(),
        }
    }

    /// Samples in the whole scheme.
    pub fn sample_count(&self) -> u64 {
        self.sample_count
    }

    /// The sample interval, s.
    pub fn dt_s(&self) -> f64 {
        self.dt_s
    }

    /// The motion being simulated (for tests and reports; never for the estimator).
    pub fn trajectory(&self) -> &Trajectory {
        &self.trajectory
    }

    /// True increments over `[start_s, end_s]`, piece by piece.
    fn true_increments(&mut self, start_s: f64, end_s: f64) -> (Vector3<f64>, Vector3<f64>) {
        let pieces = &self.trajectory.timeline.pieces;
        while self.piece_cursor + 1 < pieces.len() && pieces[self.piece_cursor].end_s <= start_s {
            self.piece_cursor += 1;
        }
        let mut dtheta = Vector3::zeros();
        let mut dvel = Vector3::zeros();
        for piece in &pieces[self.piece_cursor..] {
            let a = start_s.max(piece.start_s);
            let b = end_s.min(piece.end_s);
            if b - a > NEGLIGIBLE_SPAN_S {
                let half = 0.5 * (b - a);
                let mid = 0.5 * (a + b);
                for (node, weight) in GAUSS_NODES.iter().zip(GAUSS_WEIGHTS) {
                    let state = self.trajectory.state_in(piece, mid + half * node);
                    dtheta += state.w_ib_b * (weight * half);
                    dvel += state.f_b * (weight * half);
                }
            }
            if piece.end_s >= end_s {
                break;
            }
        }
        (dtheta, dvel)
    }

    fn gauss_markov_step(&mut self, sigma: f64, state: Vector3<f64>) -> Vector3<f64> {
        if sigma <= 0.0 || self.noise.bias_correlation_time_s <= 0.0 {
            return Vector3::zeros();
        }
        let decay = (-self.dt_s / self.noise.bias_correlation_time_s).exp();
        let drive = sigma * (1.0 - decay * decay).sqrt();
        state * decay + self.white(drive)
    }

    fn white(&mut self, sigma: f64) -> Vector3<f64> {
        if sigma <= 0.0 {
            return Vector3::zeros();
        }
        Vector3::from_fn(|_, _| {
            let unit: f64 = StandardNormal.sample(&mut self.rng);
            sigma * unit
        })
    }

    /// The next raw sample, or `None` at the end of the scheme.
    pub fn next_sample(&mut self) -> Option<ImuSample> {
        if self.next_index >= self.sample_count {
            return None;
        }
        let seq = self.next_index;
        let dt = self.dt_s;
        let start_s = seq as f64 * dt;
        let end_s = (seq + 1) as f64 * dt;
        self.next_index += 1;

        let (dtheta_true, dvel_true) = self.true_increments(start_s, end_s);
        let w_mean = dtheta_true / dt;
        let f_mean = dvel_true / dt;

        self.gyro_drift_rad_per_s = self.gauss_markov_step(self.noise.gyro_bias_instability_rad_per_s, self.gyro_drift_rad_per_s);
        self.accel_drift_m_per_s2 = self.gauss_markov_step(self.noise.accel_bias_instability_m_per_s2, self.accel_drift_m_per_s2);
        // White noise of density N on a mean over dt has standard deviation N / sqrt(dt).
        let sqrt_dt = dt.sqrt();
        let gyro_white = self.white(self.noise.arw_rad_per_sqrt_s / sqrt_dt);
        let accel_white = self.white(self.noise.vrw_m_per_s_per_sqrt_s / sqrt_dt);
        let w_measured = self.errors.corrupt_rate(&w_mean) + gyro_white + self.gyro_drift_rad_per_s;
        let f_measured = self.errors.corrupt_specific_force(&f_mean) + accel_white + self.accel_drift_m_per_s2;

        let dtheta = self.gyro_quantizer.quantize(w_measured * dt, self.noise.gyro_quantum_rad);
        let dvel = self.accel_quantizer.quantize(f_measured * dt, self.noise.accel_quantum_m_per_s);
        Some(ImuSample { seq, time_s: end_s, dt_s: dt, dtheta_rad: dtheta.into(), dvel_m_per_s: dvel.into() })
    }
}

impl Iterator for ImuSimulator {
    type Item = ImuSample;

    fn next(&mut self) -> Option<ImuSample> {
        self.next_sample()
    }
}
