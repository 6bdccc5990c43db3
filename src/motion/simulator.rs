//! The IMU source stage for simulated runs: exact increments of the true motion,
//! corrupted by the sensor error model and noise (docs/src/design.md, "The sensor error model").
//!
//! Per sample `k` over `(t_{k-1}, t_k]`:
//! 1. true increments `dtheta = int w_ib^b dt`, `dvel = int f^b dt`, by 4-node
//!    Gauss-Legendre quadrature on each smooth piece of the timeline the interval
//!    overlaps (the truncation error is far below f64 resolution at 100 Hz); with an
//!    [`ImuGeometry`], accelerometer `i` at `r_i` from the rotation centre senses
//!    `e_i . (f^b + dw/dt x r_i + w x (w x r_i))`, `w = w_ib^b`, and its increments cover
//!    `(t_{k-1} - tau, t_k - tau]` for an accelerometer delay `tau`;
//! 2. the error model applied to the mean rate and mean specific force;
//! 3. white noise (ARW, VRW), optional Gauss-Markov bias instability and an optional
//!    turn-on transient ([`TurnOnTransient`], its exact interval mean) on the means; with a
//!    warm-up ([`WarmUp`]) the sample carries its mean temperature and step 2 uses the
//!    errors at that temperature ([`ThermalModel`]);
//! 4. back to increments, then optional quantization with the remainder carried,
//!    as a pulse-counting RLG does.
//!
//! The random stream is ChaCha8 from a seed, so a run is reproducible bit for bit.

use nalgebra::Vector3;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};

use crate::model::errors::SensorErrors;
use crate::model::geometry::ImuGeometry;
use crate::model::thermal::ThermalModel;
use crate::motion::scheme::Piece;
use crate::motion::temperature::WarmUp;
use crate::motion::trajectory::{Sensed, SwingNear, Trajectory, TrajectoryTrig};
use crate::motion::transient::TurnOnTransient;
use crate::stages::messages::{ImuSample, NO_TEMPERATURE_C};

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

/// Step of the central difference that gives `dw/dt`, s: small enough that the
/// fourth-order truncation error (h^4 / 30 times the fifth derivative of the rate, under
/// 1e-12 rad/s^2 for the 1 s ramps) and the rounding error (about 1e-16 |w| / h) both stay
/// far below what a centimetre lever arm turns into a measurable force.
const RATE_DERIVATIVE_STEP_S: f64 = 1e-3;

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
/// use sinscal::motion::simulator::ImuSimulator;
/// let config = Config::from_file(std::path::Path::new(concat!(env!("CARGO_MANIFEST_DIR"), "/config/static.toml"))).unwrap();
/// let mut imu = config.simulator().unwrap();
/// let first = imu.next_sample().unwrap();
/// assert_eq!(first.seq, 0);
/// assert!((first.dvel_m_per_s[2] - 0.098).abs() < 1e-3); // about g dt, level and still
/// ```
#[derive(Clone, Debug)]
pub struct ImuSimulator {
    trajectory: Trajectory,
    /// The trajectory's [`Trajectory::trig`], computed once.
    trig: TrajectoryTrig,
    errors: SensorErrors,
    noise: NoiseModel,
    geometry: ImuGeometry,
    transient: TurnOnTransient,
    /// The IMU's temperature over the run and how the errors change with it; `None`: no
    /// temperature (the samples carry [`NO_TEMPERATURE_C`]) and constant errors.
    temperature: Option<(WarmUp, Option<ThermalModel>)>,
    /// `geometry`'s [`ImuGeometry::lever_arms_m`], computed once.
    lever_arms_m: Option<[Vector3<f64>; 3]>,
    dt_s: f64,
    sample_count: u64,
    next_index: u64,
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
        let mut simulator = ImuSimulator {
            trig: trajectory.trig(),
            trajectory,
            errors,
            noise,
            geometry: ImuGeometry::default(),
            transient: TurnOnTransient::default(),
            temperature: None,
            lever_arms_m: None,
            dt_s,
            sample_count,
            next_index: 0,
            rng: ChaCha8Rng::seed_from_u64(seed),
            gyro_quantizer: Quantizer::default(),
            accel_quantizer: Quantizer::default(),
            gyro_drift_rad_per_s: Vector3::zeros(),
            accel_drift_m_per_s2: Vector3::zeros(),
        };
        // A bias that has been wandering long before the recording starts: its stationary
        // distribution N(0, sigma^2), not zero.
        simulator.gyro_drift_rad_per_s = simulator.stationary_drift(noise.gyro_bias_instability_rad_per_s);
        simulator.accel_drift_m_per_s2 = simulator.stationary_drift(noise.accel_bias_instability_m_per_s2);
        simulator
    }

    /// The same simulator with the accelerometers placed and timed by `geometry`.
    pub fn with_geometry(mut self, geometry: ImuGeometry) -> Self {
        self.geometry = geometry;
        self.lever_arms_m = geometry.lever_arms_m();
        self
    }

    /// The same simulator with the biases settling after turn-on as `transient` says.
    pub fn with_transient(mut self, transient: TurnOnTransient) -> Self {
        self.transient = transient;
        self
    }

    /// The same simulator with the IMU warming up as `warm_up` says, each sample carrying its
    /// mean temperature, and with `thermal` the errors at that temperature (the preset errors
    /// being those at `thermal.reference_c`).
    pub fn with_temperature(mut self, warm_up: WarmUp, thermal: Option<ThermalModel>) -> Self {
        self.temperature = Some((warm_up, thermal));
        self
    }

    fn stationary_drift(&mut self, sigma: f64) -> Vector3<f64> {
        if self.noise.bias_correlation_time_s <= 0.0 {
            return Vector3::zeros();
        }
        self.white(sigma)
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

    /// `int integrand(piece, t) dt` over `[start_s, end_s]`, piece by piece (each smooth
    /// piece by 4-node Gauss-Legendre). With `extend`, a window that reaches past either end
    /// of the timeline is integrated there too, on the end piece's motion; without it, the
    /// window is clipped to the timeline (which only ever removes rounding residue).
    /// The integrand also gets the swing's phases at the middle of the piece's span
    /// ([`Trajectory::swing_near`]), so that its nodes need no `sin_cos` of their own.
    fn integrate<const N: usize>(
        &self,
        start_s: f64,
        end_s: f64,
        extend: bool,
        mut integrand: impl FnMut(&Piece, f64, &SwingNear) -> [Vector3<f64>; N],
    ) -> [Vector3<f64>; N] {
        let pieces = &self.trajectory.timeline.pieces;
        let first = pieces.partition_point(|p| p.end_s <= start_s).min(pieces.len().saturating_sub(1));
        let mut sums = [Vector3::zeros(); N];
        for piece in &pieces[first..] {
            // Beyond the timeline (a delayed accelerometer's first interval starts before
            // t = 0, an early one's last ends after the end) the end pieces' still motion extends.
            let a = if extend && std::ptr::eq(piece, &pieces[0]) { start_s } else { start_s.max(piece.start_s) };
            let b = if extend && std::ptr::eq(piece, &pieces[pieces.len() - 1]) { end_s } else { end_s.min(piece.end_s) };
            if b - a > NEGLIGIBLE_SPAN_S {
                let half = 0.5 * (b - a);
                let mid = 0.5 * (a + b);
                let near = self.trajectory.swing_near(mid, &self.trig);
                for (node, weight) in GAUSS_NODES.iter().zip(GAUSS_WEIGHTS) {
                    for (sum, value) in sums.iter_mut().zip(integrand(piece, mid + half * node, &near)) {
                        *sum += value * (weight * half);
                    }
                }
            }
            if piece.end_s >= end_s {
                break;
            }
        }
        sums
    }

    /// The specific force the accelerometer triad senses at `t_s` on `piece`: the
    /// reference-point force `f^b` plus, for accelerometer `i` at `r_i` from the rotation
    /// centre, `e_i . (dw/dt x r_i + w x (w x r_i))` (rigid-body kinematics). Left out: the
    /// change of gravitation over `r_i` (the normal gravity gradient: the plumb line turns by
    /// the horizontal displacement over the Earth's radius, `g / R` = 1.5e-6 /s^2, and gravity
    /// weakens by 3.086e-6 /s^2 per metre of height), about 1.5e-7 m/s^2 (0.015 ug) for 10 cm:
    /// below any calibration target but the 1e-4 % floor of a noise-free case.
    fn sensed_specific_force(&self, piece: &Piece, t_s: f64, near: &SwingNear, state: &Sensed) -> Vector3<f64> {
        let Some(positions) = self.lever_arms_m else {
            return state.f_b;
        };
        let h = RATE_DERIVATIVE_STEP_S;
        let rate = |t: f64| self.sensed(piece, t, near).w_ib_b;
        // Fourth-order central difference of the piece's own smooth motion.
        let w_dot = (rate(t_s - 2.0 * h) - rate(t_s + 2.0 * h) + 8.0 * (rate(t_s + h) - rate(t_s - h))) / (12.0 * h);
        let w = state.w_ib_b;
        Vector3::from_fn(|axis, _| state.f_b[axis] + (w_dot.cross(&positions[axis]) + w.cross(&w.cross(&positions[axis])))[axis])
    }

    /// What the perfect IMU reads at `t_s` on `piece`, near the phases `near`.
    fn sensed(&self, piece: &Piece, t_s: f64, near: &SwingNear) -> Sensed {
        self.trajectory.sensed_in(piece, t_s, &self.trig, near)
    }

    /// True increments of sample `(start_s, end_s]`: the gyros' over that interval, the
    /// accelerometers' over the same interval shifted by their delay.
    fn true_increments(&self, start_s: f64, end_s: f64) -> (Vector3<f64>, Vector3<f64>) {
        let delay = self.geometry.accel_delay_s;
        if delay == 0.0 {
            let [dtheta, dvel] = self.integrate(start_s, end_s, false, |piece, t, near| {
                let state = self.sensed(piece, t, near);
                [state.w_ib_b, self.sensed_specific_force(piece, t, near, &state)]
            });
            return (dtheta, dvel);
        }
        let [dtheta] = self.integrate(start_s, end_s, false, |piece, t, near| [self.sensed(piece, t, near).w_ib_b]);
        let [dvel] = self.integrate(start_s - delay, end_s - delay, true, |piece, t, near| [self.sensed_specific_force(piece, t, near, &self.sensed(piece, t, near))]);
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
        let (gyro_transient, accel_transient) = self.transient.mean_over(start_s, end_s);
        let (temperature_c, errors) = match &self.temperature {
            None => (NO_TEMPERATURE_C, self.errors),
            Some((warm_up, thermal)) => {
                let temperature_c = warm_up.mean_over(start_s, end_s);
                (temperature_c, thermal.as_ref().map_or(self.errors, |t| t.errors_at(&self.errors, temperature_c)))
            }
        };
        let w_measured = errors.corrupt_rate(&w_mean) + gyro_white + self.gyro_drift_rad_per_s + gyro_transient;
        let f_measured = errors.corrupt_specific_force(&f_mean) + accel_white + self.accel_drift_m_per_s2 + accel_transient;

        let dtheta = self.gyro_quantizer.quantize(w_measured * dt, self.noise.gyro_quantum_rad);
        let dvel = self.accel_quantizer.quantize(f_measured * dt, self.noise.accel_quantum_m_per_s);
        Some(ImuSample { seq, time_s: end_s, dt_s: dt, dtheta_rad: dtheta.into(), dvel_m_per_s: dvel.into(), temperature_c })
    }
}

impl Iterator for ImuSimulator {
    type Item = ImuSample;

    fn next(&mut self) -> Option<ImuSample> {
        self.next_sample()
    }
}
