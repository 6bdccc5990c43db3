//! The estimator stage: navigation samples in, and at the end of a pass the estimated
//! residual sensor errors with their 1-sigma. It never sees the simulator's truth:
//! only what the navigator publishes.
//!
//! Per navigating sample: form the mid-interval attitude
//! `q_b^n(mid) = q(-zeta/2) q_b^n(k-1) q(dtheta_k/2)`, where the interval's error
//! increments are centred (on the paper's swing case the end-of-interval attitude gives
//! the same accuracy, 8.4e-5 % against 8.5e-5 %: the difference is second order at
//! 10 deg/s and 100 Hz), add the sample to the filter's block, and every
//! `measurement_interval_samples` propagate the filter and update it with the velocity.
//!
//! A run that diverges stops with an [`EstimatorError`] naming the pass, the data time and
//! the likely cause, never a result. After every update the estimator checks:
//! - the state and covariance are finite (no NaN, no infinity);
//! - no parameter estimate is beyond [`EXPLODED_ESTIMATE_SIGMAS`] of its initial 1-sigma,
//!   and no parameter variance has grown (it can only shrink: there is no process noise
//!   on the parameters) beyond [`GROWN_SIGMA_FACTOR`] of its initial 1-sigma;
//! - the time-averaged normalised innovation squared (Bar-Shalom's consistency test),
//!   `mean NIS = (1/W) sum_{k in window} nu_k^T S_k^-1 nu_k` over consecutive windows of
//!   [`NIS_WINDOW_MEASUREMENTS`] updates, is not above [`NIS_DIVERGENCE_LIMIT`] in
//!   [`NIS_DIVERGED_WINDOWS`] windows in a row. For a consistent filter `W mean NIS` is
//!   chi-square with `3 W` degrees of freedom (mean 3); the limit is far beyond any chance
//!   value, and one outlier, however large, spoils only one window: only innovations far
//!   beyond their covariance for a sustained stretch trip it.

use nalgebra::{UnitQuaternion, Vector3};

use crate::attitude::quaternion_from_rotation_vector;
use crate::earth::Earth;
use crate::errors::{SensorErrors, ERROR_STATE_COUNT};
use crate::filter::{parameter_state_name, CalibrationFilter, FilterError, FilterTuning, ParameterCovariance, NAV_STATE_COUNT};
use crate::messages::NavSample;
use crate::navigator::quaternion_from_array;

/// How the estimator runs.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct EstimatorSettings {
    pub earth: Earth,
    pub tuning: FilterTuning,
    /// Samples per propagation block and velocity measurement.
    pub measurement_interval_samples: u32,
    /// Measure during rotations too (the true velocity is zero throughout, so this holds).
    pub measure_while_rotating: bool,
    /// With `measure_while_rotating` off, a block whose rate exceeds this is not measured, rad/s.
    pub rotation_threshold_rad_per_s: f64,
}

/// Velocity updates per window of the time-averaged NIS test (10 s at the default
/// 10 Hz measurement rate).
pub const NIS_WINDOW_MEASUREMENTS: u32 = 100;
/// Mean NIS over one window beyond which the filter has diverged: innovations 10 times
/// their predicted sigma (rms per axis) for a whole window. A consistent filter averages 3;
/// the shipped configs peak at 11.9 (`static.toml`, pass 1, where the first-order error
/// model meets the full preset errors; later passes below 1e-5) and `realistic.toml` at
/// 3.3 in every pass (`PassEstimate::worst_mean_nis`).
pub const NIS_DIVERGENCE_LIMIT: f64 = 300.0;
/// Consecutive windows above [`NIS_DIVERGENCE_LIMIT`] that make a divergence (30 s at the
/// default rate).
pub const NIS_DIVERGED_WINDOWS: u32 = 3;
/// A parameter estimate this many initial 1-sigmas from zero has exploded.
pub const EXPLODED_ESTIMATE_SIGMAS: f64 = 1e3;
/// A parameter 1-sigma this many times its initial value has grown, which a filter
/// without process noise on the parameters cannot do: the covariance broke down.
pub const GROWN_SIGMA_FACTOR: f64 = 2.0;

/// How the filter diverged.
#[derive(Clone, Copy, Debug, PartialEq, thiserror::Error)]
pub enum Divergence {
    #[error("{0}")]
    Update(#[from] FilterError),
    #[error("the filter state or covariance is not finite (NaN or infinity)")]
    NotFinite,
    #[error("the velocity innovations averaged {mean_nis:.3e} times their variance over the last {NIS_WINDOW_MEASUREMENTS} updates, {NIS_DIVERGED_WINDOWS} such windows in a row (normalised innovation squared; consistent: 3, limit {NIS_DIVERGENCE_LIMIT})")]
    Innovations { mean_nis: f64 },
    #[error("parameter {} estimated at {estimate:.3e} (SI), {sigmas:.1e} times its initial 1-sigma (limit {EXPLODED_ESTIMATE_SIGMAS:e})", parameter_state_name(*state))]
    /// `state` in the 27-entry parameter order.
    ExplodedEstimate { state: usize, estimate: f64, sigmas: f64 },
    #[error("the 1-sigma of parameter {} grew to {factor:.3} times its initial value (limit {GROWN_SIGMA_FACTOR}): the covariance broke down", parameter_state_name(*state))]
    GrownSigma { state: usize, factor: f64 },
}

/// The likely cause of a divergence, for the user.
const LIKELY_CAUSE: &str =
    "the sensor errors are far beyond what the filter allows ([filter.initial_sigma] in the config; e.g. a MEMS-grade gyro bias on an RLG preset), \
or the data's units or axes are not what was declared (a recording: --accel-units, --gyro-units, --axes), \
or effects the 33-state model leaves out (accelerometers centimetres off the turntable's axis, inner lever arms: \
the paper's model cannot calibrate such an IMU)";

/// The estimator stopped: the filter diverged.
#[derive(Clone, Copy, Debug, PartialEq, thiserror::Error)]
#[error("the filter diverged in pass {pass_number} at data time {time_s:.2} s: {divergence}; likely cause: {LIKELY_CAUSE}", pass_number = pass + 1)]
pub struct EstimatorError {
    /// Pass, from 0.
    pub pass: u32,
    /// Data time of the navigation sample that showed it, s.
    pub time_s: f64,
    pub divergence: Divergence,
}

/// What one pass of the estimator concludes.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PassEstimate {
    /// Estimated residual errors of the data as compensated in this pass.
    pub residual: SensorErrors,
    /// 1-sigma of the 27 parameter states (Bg, Ba, dKg, dKa, Da), SI.
    pub sigma_state: [f64; ERROR_STATE_COUNT],
    /// Their full covariance, SI (the parameters are correlated: Ba with Da at about -0.98).
    pub covariance_state: ParameterCovariance,
    /// Navigation samples the filter used.
    pub samples: u64,
    /// Velocity measurements applied.
    pub measurements: u64,
    /// The largest time-averaged NIS of any full window (0 if none completed).
    pub worst_mean_nis: f64,
}

/// The time-averaged NIS over consecutive windows of [`NIS_WINDOW_MEASUREMENTS`].
#[derive(Clone, Copy, Debug, Default)]
struct NisWindow {
    sum: f64,
    count: u32,
    /// Full windows in a row whose mean was above the limit.
    windows_over: u32,
    worst_mean: f64,
}

impl NisWindow {
    /// Add one update's NIS; an error when it completes the last of
    /// [`NIS_DIVERGED_WINDOWS`] windows in a row above the limit.
    fn add(&mut self, nis: f64) -> Result<(), Divergence> {
        self.sum += nis;
        self.count += 1;
        if self.count < NIS_WINDOW_MEASUREMENTS {
            return Ok(());
        }
        let mean_nis = self.sum / f64::from(self.count);
        let over = mean_nis.is_nan() || mean_nis > NIS_DIVERGENCE_LIMIT;
        *self = NisWindow { windows_over: if over { self.windows_over + 1 } else { 0 }, worst_mean: self.worst_mean.max(mean_nis), ..NisWindow::default() };
        match self.windows_over >= NIS_DIVERGED_WINDOWS {
            true => Err(Divergence::Innovations { mean_nis }),
            false => Ok(()),
        }
    }
}

/// The Kalman estimator host.
#[derive(Clone, Debug)]
pub struct Estimator {
    settings: EstimatorSettings,
    filter: CalibrationFilter,
    previous: Option<(UnitQuaternion<f64>, Vector3<f64>)>,
    samples_in_block: u32,
    block_is_rotating: bool,
    samples: u64,
    measurements: u64,
    pass: u32,
    nis: NisWindow,
    /// 1-sigma of every state at the start, for the explosion checks.
    initial_sigma: crate::filter::StateVector,
}

impl Estimator {
    /// An estimator at the start of a pass (parameter states at zero).
    pub fn new(settings: EstimatorSettings) -> Self {
        let filter = CalibrationFilter::new(settings.earth, &settings.tuning);
        Estimator {
            initial_sigma: filter.sigma(),
            filter,
            settings,
            previous: None,
            samples_in_block: 0,
            block_is_rotating: false,
            samples: 0,
            measurements: 0,
            pass: 0,
            nis: NisWindow::default(),
        }
    }

    /// The same estimator, for pass `pass` (from 0; named in its errors).
    pub fn for_pass(self, pass: u32) -> Self {
        Estimator { pass, ..self }
    }

    /// The same estimator with its parameter states starting from `mean` with covariance
    /// `covariance` (SI, the 27 states) instead of zero and the tuning's diagonal: the
    /// original prior carried into the coordinates of a later pass (see
    /// [`crate::calibration`]). The divergence checks measure against this prior.
    pub fn with_parameter_prior(mut self, mean: &[f64; ERROR_STATE_COUNT], covariance: &ParameterCovariance) -> Self {
        let filter = &mut self.filter;
        filter.x.fixed_rows_mut::<ERROR_STATE_COUNT>(NAV_STATE_COUNT).copy_from_slice(mean);
        filter.p.fixed_view_mut::<ERROR_STATE_COUNT, ERROR_STATE_COUNT>(NAV_STATE_COUNT, NAV_STATE_COUNT).copy_from(covariance);
        self.initial_sigma = filter.sigma();
        self
    }

    /// The divergence checks after an update with normalised innovation squared `nis`.
    fn check(&mut self, nis: f64) -> Result<(), Divergence> {
        let filter = &self.filter;
        if !(filter.x.iter().all(|v| v.is_finite()) && filter.p.diagonal().iter().all(|v| v.is_finite())) {
            return Err(Divergence::NotFinite);
        }
        let sigma = filter.sigma();
        for state in NAV_STATE_COUNT..sigma.len() {
            let initial = self.initial_sigma[state];
            if initial == 0.0 {
                continue; // a pinned state
            }
            let sigmas = filter.x[state].abs() / initial;
            if sigmas > EXPLODED_ESTIMATE_SIGMAS {
                return Err(Divergence::ExplodedEstimate { state: state - NAV_STATE_COUNT, estimate: filter.x[state], sigmas });
            }
            let factor = sigma[state] / initial;
            if factor > GROWN_SIGMA_FACTOR {
                return Err(Divergence::GrownSigma { state: state - NAV_STATE_COUNT, factor });
            }
        }
        self.nis.add(nis)
    }

    /// The filter, for inspection.
    pub fn filter(&self) -> &CalibrationFilter {
        &self.filter
    }

    /// Process one navigation sample; an error when the filter has diverged.
    pub fn process(&mut self, nav: &NavSample) -> Result<(), EstimatorError> {
        if nav.navigating == 0 {
            return Ok(());
        }
        let q_bn = quaternion_from_array(&nav.q_bn);
        let v_n = Vector3::from(nav.v_n_m_per_s);
        let Some((q_previous, v_previous)) = self.previous.replace((q_bn, v_n)) else {
            return Ok(()); // the first navigating sample is the starting point
        };
        let dt = nav.dt_s;
        let dtheta = Vector3::from(nav.dtheta_rad);
        let w_ib_b = dtheta / dt;
        let f_b = Vector3::from(nav.dvel_m_per_s) / dt;
        let zeta = (self.settings.earth.w_ie_n + self.settings.earth.w_en_n(&v_previous)) * dt;
        let q_mid = quaternion_from_rotation_vector(&(-0.5 * zeta)) * q_previous * quaternion_from_rotation_vector(&(0.5 * dtheta));
        self.filter.accumulate(&q_mid.to_rotation_matrix().into_inner(), &w_ib_b, &f_b, dt);
        self.samples += 1;
        self.samples_in_block += 1;
        self.block_is_rotating |= w_ib_b.norm() > self.settings.rotation_threshold_rad_per_s;
        if self.samples_in_block >= self.settings.measurement_interval_samples {
            self.filter.propagate(&v_n);
            if self.settings.measure_while_rotating || !self.block_is_rotating {
                let checked = self.filter.update(&v_n).map_err(Divergence::from).and_then(|nis| self.check(nis));
                checked.map_err(|divergence| EstimatorError { pass: self.pass, time_s: nav.time_s, divergence })?;
                self.measurements += 1;
            }
            self.samples_in_block = 0;
            self.block_is_rotating = false;
        }
        Ok(())
    }

    /// End the pass: the residual estimate and its 1-sigma.
    pub fn finish(mut self) -> PassEstimate {
        if let Some((_, v_n)) = self.previous {
            self.filter.propagate(&v_n);
        }
        PassEstimate {
            residual: SensorErrors::from_state(&self.filter.parameter_estimate()),
            sigma_state: self.filter.parameter_sigma(),
            covariance_state: self.filter.parameter_covariance(),
            samples: self.samples,
            measurements: self.measurements,
            worst_mean_nis: self.nis.worst_mean,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// One outlier, however large, spoils one window and is forgotten; innovations far
    /// beyond their covariance for three windows in a row are a divergence.
    #[test]
    fn nis_test_trips_on_sustained_innovations_not_on_one_outlier() {
        let mut window = NisWindow::default();
        let consistent = 3.0;
        for k in 0..10 * NIS_WINDOW_MEASUREMENTS {
            let nis = if k % (2 * NIS_WINDOW_MEASUREMENTS) == 7 { 1e12 } else { consistent };
            assert_eq!(window.add(nis), Ok(()), "update {k}");
        }
        let sustained = 2.0 * NIS_DIVERGENCE_LIMIT;
        let trips = (0..NIS_DIVERGED_WINDOWS * NIS_WINDOW_MEASUREMENTS).map(|_| window.add(sustained)).position(|r| r.is_err());
        assert_eq!(trips, Some((NIS_DIVERGED_WINDOWS * NIS_WINDOW_MEASUREMENTS - 1) as usize));
        assert!(window.worst_mean > 1e9);
    }
}
