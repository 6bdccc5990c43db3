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

use nalgebra::{UnitQuaternion, Vector3};

use crate::attitude::quaternion_from_rotation_vector;
use crate::earth::Earth;
use crate::errors::{SensorErrors, ERROR_STATE_COUNT};
use crate::filter::{CalibrationFilter, FilterTuning, ParameterCovariance};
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
}

impl Estimator {
    /// An estimator at the start of a pass (parameter states at zero).
    pub fn new(settings: EstimatorSettings) -> Self {
        Estimator {
            filter: CalibrationFilter::new(settings.earth, &settings.tuning),
            settings,
            previous: None,
            samples_in_block: 0,
            block_is_rotating: false,
            samples: 0,
            measurements: 0,
        }
    }

    /// The filter, for inspection.
    pub fn filter(&self) -> &CalibrationFilter {
        &self.filter
    }

    /// Process one navigation sample.
    pub fn process(&mut self, nav: &NavSample) {
        if nav.navigating == 0 {
            return;
        }
        let q_bn = quaternion_from_array(&nav.q_bn);
        let v_n = Vector3::from(nav.v_n_m_per_s);
        let Some((q_previous, v_previous)) = self.previous.replace((q_bn, v_n)) else {
            return; // the first navigating sample is the starting point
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
                self.filter.update(&v_n);
                self.measurements += 1;
            }
            self.samples_in_block = 0;
            self.block_is_rotating = false;
        }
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
        }
    }
}
